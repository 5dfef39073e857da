"""Camera calibration against chessboards rendered through known intrinsics (calib/).

The images in ``calib/images/`` come from ``calib/render_chessboards.py`` (truth in
``calib/truth.yaml``); calibrating them must recover the camera that rendered them.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from loadcam.config import load_config
from loadcam.detect.calibrate import (
    Board,
    CalibrationError,
    calibrate_images,
    find_corners,
    image_files,
    parse_board,
    read_images,
)

ROOT = Path(__file__).resolve().parents[1]
CALIB = ROOT / "calib"
TRUTH = yaml.safe_load((CALIB / "truth.yaml").read_text())
BOARD = Board(*parse_board(TRUTH["board"]), TRUTH["square_m"])
K_TRUE = np.array(TRUTH["camera_matrix"])
D_TRUE = np.array(TRUTH["dist_coeffs"])


@pytest.fixture(scope="module")
def calib():
    return calibrate_images(read_images(image_files(CALIB / "images")), BOARD)


def _image_grid(step: int = 20) -> np.ndarray:
    w, h = TRUTH["image_size"]
    u, v = np.meshgrid(
        np.arange(0, w, step, dtype=np.float64), np.arange(0, h, step, dtype=np.float64)
    )
    return np.stack([u.ravel(), v.ravel()], axis=1)


def test_rendered_corners_are_where_project_points_puts_them() -> None:
    """The renderer is honest: detected corners match cv2.projectPoints of the true pose."""
    pose = TRUTH["poses"][0]
    gray = cv2.imread(str(CALIB / "images" / pose["file"]), cv2.IMREAD_GRAYSCALE)
    corners = find_corners(gray, BOARD)
    assert corners is not None
    proj, _ = cv2.projectPoints(
        BOARD.object_points(), np.array(pose["rvec"]), np.array(pose["tvec"]), K_TRUE, D_TRUE
    )
    diff = proj.reshape(-1, 2) - corners.reshape(-1, 2)
    err = np.linalg.norm(diff, axis=1)
    # Sub-pixel corner noise (JPEG, blur, sensor noise) but no bias.
    assert np.sqrt(np.mean(err**2)) < 0.2 and err.max() < 0.5, err
    assert np.all(np.abs(diff.mean(axis=0)) < 0.05), diff.mean(axis=0)


def test_calibration_recovers_the_known_intrinsics(calib) -> None:
    k = calib.camera_matrix
    assert calib.image_size == tuple(TRUTH["image_size"])
    assert calib.used == len(TRUTH["poses"])
    # Focal lengths within 0.5 %, principal point within 2 px.
    assert abs(k[0, 0] / K_TRUE[0, 0] - 1) < 0.005
    assert abs(k[1, 1] / K_TRUE[1, 1] - 1) < 0.005
    assert abs(k[0, 2] - K_TRUE[0, 2]) < 2.0
    assert abs(k[1, 2] - K_TRUE[1, 2]) < 2.0
    assert abs(calib.dist_coeffs[0] - D_TRUE[0]) < 0.02  # k1
    # k2/k3 trade off against each other; what matters is the projection they give:
    # every pixel's true ray, projected through the estimate, lands within 1 px (0.5 px RMS
    # over the image; the worst pixels are the extreme corners, where boards are sparse).
    grid = _image_grid()
    exact = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    rays = cv2.undistortPoints(grid.reshape(-1, 1, 2), K_TRUE, D_TRUE, None, None, None, exact)
    rays3 = np.concatenate([rays.reshape(-1, 2), np.ones((len(grid), 1))], axis=1)
    back, _ = cv2.projectPoints(rays3, np.zeros(3), np.zeros(3), k, calib.dist_coeffs)
    diff = np.linalg.norm(back.reshape(-1, 2) - grid, axis=1)
    assert diff.max() < 1.0 and np.sqrt(np.mean(diff**2)) < 0.5, (
        diff.max(),
        np.sqrt(np.mean(diff**2)),
    )
    assert calib.rms_px < 0.3


def test_image_without_board_is_reported_and_skipped(calib) -> None:
    skipped = {r.name: r.reason for r in calib.images if not r.found}
    assert skipped == {"no_board.jpg": "no 9x6 chessboard found"}
    per_image = [r.rms_px for r in calib.images if r.found]
    assert all(e is not None and 0 < e < 0.5 for e in per_image)


def test_committed_result_matches_a_fresh_calibration(calib) -> None:
    cam = yaml.safe_load((CALIB / "sim_camera.yaml").read_text())["camera"]
    assert cam["model"] == "pinhole"
    np.testing.assert_allclose(cam["camera_matrix"], calib.camera_matrix, atol=1e-3)
    np.testing.assert_allclose(cam["dist_coeffs"], calib.dist_coeffs, atol=1e-5)


def test_too_few_boards_is_a_calibration_error() -> None:
    images = list(read_images(image_files(CALIB / "images")))[:3]
    with pytest.raises(CalibrationError, match="found in 3 image"):
        calibrate_images(images, BOARD)


def test_mixed_image_sizes_are_skipped_with_a_reason() -> None:
    images = list(read_images(image_files(CALIB / "images")))[:6]
    small = cv2.resize(images[5][1], (320, 240))
    result = calibrate_images([*images[:5], ("small.jpg", small), ("unreadable.jpg", None)], BOARD)
    reasons = {r.name: r.reason for r in result.images if not r.found}
    assert reasons["small.jpg"] == "size 320x240 differs from 640x480"
    assert reasons["unreadable.jpg"] == "cannot read the image file"


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "loadcam", "calibrate", *args],
        capture_output=True,
        text=True,
        timeout=600,  # only a guard against a hang (a loaded 2-core host is slow)
        cwd=ROOT,
    )


def test_cli_writes_a_config_that_loads(tmp_path: Path) -> None:
    base = tmp_path / "base.yaml"
    base.write_text("vehicle: {id: quad7}\ncamera: {fps: 60.0}\nload: {cable_length_m: 1.5}\n")
    out = tmp_path / "calibrated.yaml"
    r = _cli(
        "--images", str(CALIB / "images"), "--board", "9x6", "--square-m", "0.025",
        "--config", str(base), "--out", str(out),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "RMS reprojection error" in r.stdout
    assert "no_board.jpg: skipped (no 9x6 chessboard found)" in r.stdout
    cfg = load_config(out)
    assert cfg.vehicle.id == "quad7" and cfg.load.cable_length_m == 1.5 and cfg.camera.fps == 60.0
    assert abs(cfg.camera.camera_matrix[0][0] / K_TRUE[0, 0] - 1) < 0.005


@pytest.mark.parametrize(
    ("args", "reason"),
    [
        (["--board", "9by6"], "--board must be COLSxROWS"),
        (["--board", "2x6"], "at least 3x3 inner corners"),
        (["--square-m", "0"], "square size must be > 0"),
        (["--images", "/nonexistent/dir"], "is not a folder"),
        (["--every", "0"], "--every must be >= 1"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(args: list[str], reason: str) -> None:
    base = {"--images": str(CALIB / "images"), "--board": "9x6", "--square-m": "0.025"}
    base.update(dict(zip(args[::2], args[1::2])))
    r = _cli(*[x for kv in base.items() for x in kv])
    assert r.returncode == 2
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("loadcam calibrate: ") and reason in last, r.stderr


def test_cli_wrong_board_size_exits_2(tmp_path: Path) -> None:
    """A board given with the wrong inner-corner count is found in no image. Five views
    (the minimum) rather than all 20: searching for a board that is not there is the slow
    path of cv2.findChessboardCorners."""
    for p in [p for p in image_files(CALIB / "images") if p.name.startswith("board")][:5]:
        shutil.copy(p, tmp_path / p.name)
    r = _cli("--images", str(tmp_path), "--board", "7x5", "--square-m", "0.025")
    assert r.returncode == 2
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("loadcam calibrate: the board was found in 0 image(s)"), r.stderr


def test_cli_too_few_images_exits_2(tmp_path: Path) -> None:
    for p in image_files(CALIB / "images")[:2]:
        shutil.copy(p, tmp_path / p.name)
    r = _cli("--images", str(tmp_path), "--board", "9x6", "--square-m", "0.025")
    assert r.returncode == 2
    assert "at least 5 are needed" in r.stderr


def test_cli_every_nth_image(tmp_path: Path) -> None:
    out = tmp_path / "cam.yaml"
    r = _cli(
        "--images",
        str(CALIB / "images"),
        "--every",
        "2",
        "--board",
        "9x6",
        "--square-m",
        "0.025",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    assert "calibrate: 10 images" in r.stdout and "over 10 images" in r.stdout
