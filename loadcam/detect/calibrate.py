"""Pinhole intrinsics and distortion from chessboard images, with OpenCV (the maths of
``loadcam calibrate``; the command, its flags and the YAML it writes are in
:mod:`loadcam.calibrate`).

Image frame: pixel ``(u, v)``, u right, v down, origin at the centre of the top-left pixel
(OpenCV's convention, docs/design.md §2). The board frame is the chessboard plane: x along the
columns of inner corners, y along the rows, z = 0 on the board, in metres.

The board is given as ``COLSxROWS`` **inner corners** (what ``cv2.findChessboardCorners``
calls the pattern size: a board of 10 x 7 squares has 9 x 6 inner corners). Corners are
refined with ``cv2.cornerSubPix`` and the camera solved with ``cv2.calibrateCamera``
(OpenCV's model: k1 k2 p1 p2 k3). The result is written as the ``camera`` section of a
vehicle config (docs/design.md §5): ``model: pinhole``, ``image_size``, ``camera_matrix``,
``dist_coeffs``.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from loadcam.config import Config, replace_section

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
MIN_IMAGES_DEFAULT = 5
_BOARD_RE = re.compile(r"^\s*(\d+)\s*[xX]\s*(\d+)\s*$")
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)


class CalibrationError(ValueError):
    """Calibration cannot proceed; the message says why (too few boards, mixed sizes...)."""


@dataclass(frozen=True)
class Board:
    """A chessboard: inner corners ``cols x rows`` and the square side in metres."""

    cols: int
    rows: int
    square_m: float

    def __post_init__(self) -> None:
        if self.cols < 3 or self.rows < 3:
            raise CalibrationError(
                f"board must have at least 3x3 inner corners, got {self.cols}x{self.rows}"
            )
        if not (self.square_m > 0 and np.isfinite(self.square_m)):
            raise CalibrationError(f"square size must be > 0 m, got {self.square_m}")

    @property
    def pattern_size(self) -> tuple[int, int]:
        return (self.cols, self.rows)

    def object_points(self) -> np.ndarray:
        """The inner corners in the board frame (N x 3, metres), in OpenCV's corner order
        (row by row, columns fastest)."""
        grid = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2)
        pts = np.zeros((self.cols * self.rows, 3), np.float32)
        pts[:, :2] = grid * self.square_m
        return pts


def parse_board(text: str) -> tuple[int, int]:
    """``"9x6"`` -> (9, 6); raises CalibrationError naming the expected form."""
    m = _BOARD_RE.match(text)
    if not m:
        raise CalibrationError(f"--board must be COLSxROWS inner corners (e.g. 9x6), got {text!r}")
    return int(m.group(1)), int(m.group(2))


@dataclass(frozen=True)
class ImageResult:
    """What happened to one image: corners found (and its reprojection error) or why not."""

    name: str
    found: bool
    reason: str = ""
    rms_px: float | None = None


@dataclass(frozen=True)
class Calibration:
    image_size: tuple[int, int]  # (width, height)
    camera_matrix: np.ndarray  # 3x3
    dist_coeffs: np.ndarray  # k1 k2 p1 p2 k3
    rms_px: float  # OpenCV's overall RMS reprojection error
    images: tuple[ImageResult, ...]

    @property
    def used(self) -> int:
        return sum(1 for r in self.images if r.found)

    def camera_section(self) -> dict[str, Any]:
        """The ``camera`` keys this calibration fixes, as plain config data."""
        k = self.camera_matrix
        return {
            "model": "pinhole",
            "image_size": [int(self.image_size[0]), int(self.image_size[1])],
            "camera_matrix": [[round(float(v), 4) for v in row] for row in k.tolist()],
            "dist_coeffs": [round(float(v), 6) for v in self.dist_coeffs.ravel().tolist()],
        }


def find_corners(gray: np.ndarray, board: Board) -> np.ndarray | None:
    """Sub-pixel inner-corner positions (N x 1 x 2 float32) or None when the board is not
    found in the grey image."""
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    found, corners = cv2.findChessboardCorners(gray, board.pattern_size, flags=flags)
    if not found or corners is None:
        return None
    return cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), _SUBPIX_CRITERIA)


def calibrate_images(
    images: Iterable[tuple[str, np.ndarray | None]],
    board: Board,
    *,
    min_images: int = MIN_IMAGES_DEFAULT,
    progress: Callable[[ImageResult], None] | None = None,
) -> Calibration:
    """Calibrate from ``(name, image)`` pairs (BGR or grey; None = unreadable). Images where
    the board is not found, or whose size differs from the first good image, are skipped
    with a reason. Raises CalibrationError when fewer than ``min_images`` remain."""
    obj = board.object_points()
    obj_pts: list[np.ndarray] = []
    img_pts: list[np.ndarray] = []
    names: list[str] = []
    results: list[ImageResult] = []
    size: tuple[int, int] | None = None

    def note(r: ImageResult) -> None:
        if not r.found:
            results.append(r)
        if progress is not None:
            progress(r)

    for name, image in images:
        if image is None:
            note(ImageResult(name, False, "cannot read the image file"))
            continue
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        this_size = (int(gray.shape[1]), int(gray.shape[0]))
        if size is not None and this_size != size:
            note(
                ImageResult(
                    name,
                    False,
                    f"size {this_size[0]}x{this_size[1]} differs from {size[0]}x{size[1]}",
                )
            )
            continue
        corners = find_corners(gray, board)
        if corners is None:
            note(ImageResult(name, False, f"no {board.cols}x{board.rows} chessboard found"))
            continue
        size = this_size
        obj_pts.append(obj)
        img_pts.append(corners)
        names.append(name)
        if progress is not None:
            progress(ImageResult(name, True))

    if len(obj_pts) < min_images:
        raise CalibrationError(
            f"the board was found in {len(obj_pts)} image(s), at least {min_images} are needed "
            f"(check --board COLSxROWS counts inner corners; take more views)"
        )
    assert size is not None
    rms, k, dist, rvecs, tvecs = cv2.calibrateCamera(obj_pts, img_pts, size, None, None)
    per_image: list[ImageResult] = []
    for name, o, i, r, t in zip(names, obj_pts, img_pts, rvecs, tvecs):
        proj, _ = cv2.projectPoints(o, r, t, k, dist)
        err = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - i.reshape(-1, 2)) ** 2, axis=1))))
        per_image.append(ImageResult(name, True, rms_px=err))
    return Calibration(
        image_size=size,
        camera_matrix=np.asarray(k, np.float64),
        dist_coeffs=np.asarray(dist, np.float64).ravel()[:5],
        rms_px=float(rms),
        images=tuple(per_image + results),
    )


def image_files(folder: Path) -> list[Path]:
    """The image files of a folder, sorted by name."""
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())


def read_images(paths: Sequence[Path]) -> Iterable[tuple[str, np.ndarray | None]]:
    for p in paths:
        yield p.name, cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)


def config_with_camera(base: Config, calib: Calibration) -> Config:
    """``base`` with its camera section replaced by the calibration (validated)."""
    return replace_section(base, "camera", calib.camera_section())
