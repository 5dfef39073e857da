"""``calibrate --out`` and ``tune --save`` edit a vehicle YAML in place: the keys they set
change, every other line (comments included) stays as it was."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from loadcam.config import ConfigError, load_config, to_dict
from loadcam.yamledit import set_keys, write_config_keys

ROOT = Path(__file__).resolve().parents[1]
SECTION = {
    "model": "pinhole",
    "image_size": [800, 600],
    "camera_matrix": [[700.5, 0.0, 401.2], [0.0, 699.8, 300.1], [0.0, 0.0, 1.0]],
    "dist_coeffs": [-0.2, 0.09, 0.0007, -0.0009, -0.017],
}


def test_example_config_keeps_its_comments(tmp_path: Path) -> None:
    path = tmp_path / "drone.yaml"
    shutil.copy(ROOT / "config" / "example.yaml", path)
    before_text = path.read_text()
    before = load_config(path)
    write_config_keys(path, "camera", SECTION)
    after_text = path.read_text()
    cfg = load_config(path)
    assert cfg.camera.camera_matrix == SECTION["camera_matrix"]
    assert cfg.camera.image_size == [800, 600] and cfg.camera.dist_coeffs == SECTION["dist_coeffs"]
    # everything but the camera's calibrated keys is as before
    assert {k: v for k, v in to_dict(cfg).items() if k != "camera"} == {
        k: v for k, v in to_dict(before).items() if k != "camera"
    }
    assert cfg.camera.fps == before.camera.fps and cfg.camera.fourcc == before.camera.fourcc
    kept = [ln for ln in before_text.splitlines() if "#" in ln and "camera_matrix" not in ln]
    assert all(ln in after_text.splitlines() for ln in kept)
    assert len(after_text.splitlines()) == len(before_text.splitlines()) - 3  # matrix folded


def test_inline_missing_and_new() -> None:
    text = "vehicle: {id: q}\ncamera: {fps: 60.0}  # fast camera\nload: {cable_length_m: 1.5}\n"
    out = set_keys(text, "camera", {"image_size": [320, 240]})
    assert out.splitlines()[1:4] == [
        "camera:  # fast camera",
        "  image_size: [320, 240]",
        "  fps: 60.0",
    ]
    assert set_keys("vehicle: {id: q}", "detect", {"hsv_lo": [1, 2, 3]}).endswith(
        "detect:\n  hsv_lo: [1, 2, 3]\n"
    )


def test_an_edit_that_would_not_load_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "v.yaml"
    path.write_text("camera:\n  fps: 30\n")
    with pytest.raises(ConfigError, match="image_size"):
        write_config_keys(path, "camera", {"image_size": [1, 2, 3]})
    assert path.read_text() == "camera:\n  fps: 30\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.yaml"]  # no temporary left


def test_example_config_cites_the_simulated_calibration() -> None:
    import yaml

    cited = yaml.safe_load((ROOT / "calib" / "sim_camera.yaml").read_text())["camera"]
    cam = load_config(ROOT / "config" / "example.yaml").camera
    assert {k: getattr(cam, k) for k in cited} == cited
