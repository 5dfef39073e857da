"""Frame sources: recording folders (good and bad input), videos, the camera's reconnect
path, spec parsing, and ``loadcam record``."""

from __future__ import annotations

import dataclasses
import itertools
import json
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from loadcam.capture import SourceError, open_source
from loadcam.capture.files import FolderSource
from loadcam.config import Config


def _image(i: int) -> np.ndarray:
    img = np.full((48, 64, 3), 200, np.uint8)
    cv2.circle(img, (10 + 4 * i, 20), 6, (10, 10, 10), -1)
    return img


def _recording(folder: Path, n: int = 4, **extra: object) -> list[dict]:
    folder.mkdir(parents=True, exist_ok=True)
    lines = []
    for i in range(n):
        name = f"{i:06d}.png"
        cv2.imwrite(str(folder / name), _image(i))
        lines.append(
            {
                "file": name,
                "seq": 100 + i,
                "t_capture_ns": 1_000_000 * i + 5,
                "attitude_rad": [0.01 * i, -0.02, 0.5],
                "gimbal_rad": [0.0, 0.1],
                "truth": {"pixel": [10 + 4 * i, 20], "visible": True},
                **extra,
            }
        )
    (folder / "meta.jsonl").write_text("".join(json.dumps(m) + "\n" for m in lines))
    return lines


def test_folder_source_reads_every_field(tmp_path: Path) -> None:
    lines = _recording(tmp_path / "rec")
    errors: list[str] = []
    with open_source(f"frames:{tmp_path / 'rec'}", Config(), on_error=errors.append) as src:
        frames = list(src)
        assert src.state == "ended"
        assert not src.live
    assert [f.seq for f in frames] == [m["seq"] for m in lines]
    assert [f.t_capture_ns for f in frames] == [m["t_capture_ns"] for m in lines]
    assert frames[2].attitude is not None and frames[2].attitude.roll == pytest.approx(0.02)
    assert frames[1].gimbal_rad == (0.0, 0.1)
    assert frames[3].truth == {"pixel": [22, 20], "visible": True}
    assert np.array_equal(frames[0].image, _image(0))
    assert errors == [] and src.counters == {"frames": 4, "errors": {}}


BAD_LINES = [
    ("not_json", "this is not json", "bad_meta", "line 2: not JSON"),
    ("not_object", "[1, 2]", "bad_meta", "line 2: expected a JSON object"),
    ("no_file", '{"seq": 1, "t_capture_ns": 5}', "bad_meta", "'file'"),
    ("bad_seq", '{"file": "000000.png", "seq": -1, "t_capture_ns": 5}', "bad_meta", "'seq'"),
    ("escape", '{"file": "../x.png", "seq": 1, "t_capture_ns": 5}', "bad_meta", "'file'"),
    (
        "bad_attitude",
        '{"file": "000000.png", "seq": 1, "t_capture_ns": 5, "attitude_rad": [1, 2]}',
        "bad_meta",
        "'attitude_rad'",
    ),
    (
        "missing_image",
        '{"file": "gone.png", "seq": 1, "t_capture_ns": 5}',
        "missing_image",
        "gone.png",
    ),
    (
        "corrupt_image",
        '{"file": "junk.png", "seq": 1, "t_capture_ns": 5}',
        "corrupt_image",
        "junk.png",
    ),
]


@pytest.mark.parametrize(
    ("name", "line", "reason", "says"), BAD_LINES, ids=[b[0] for b in BAD_LINES]
)
def test_folder_source_skips_bad_input_with_a_reason(
    tmp_path: Path, name: str, line: str, reason: str, says: str
) -> None:
    good = _recording(tmp_path, 2)
    (tmp_path / "junk.png").write_bytes(b"\x89PNG this is not an image")
    meta = (tmp_path / "meta.jsonl").read_text().splitlines()
    (tmp_path / "meta.jsonl").write_text("\n".join([meta[0], line, meta[1]]) + "\n")
    errors: list[str] = []
    src = FolderSource(tmp_path, on_error=errors.append)
    frames = list(src)
    assert [f.seq for f in frames] == [good[0]["seq"], good[1]["seq"]]  # the loop went on
    assert src.errors == {reason: 1}
    assert len(errors) == 1 and "\n" not in errors[0] and says in errors[0]
    assert says in src.last_error


def test_folder_without_meta_reads_images_in_name_order(tmp_path: Path) -> None:
    for i in (2, 0, 1):
        cv2.imwrite(str(tmp_path / f"img{i}.png"), _image(i))
    frames = list(open_source(f"frames:{tmp_path}", Config()))
    assert [f.seq for f in frames] == [0, 1, 2]
    assert np.array_equal(frames[2].image, _image(2))
    assert frames[1].t_capture_ns > frames[0].t_capture_ns


@pytest.mark.parametrize(
    ("spec", "says"),
    [
        ("frames:/nonexistent/folder", "no such folder"),
        ("video:/nonexistent.avi", "no such file"),
        ("webcam:0", "valid forms: camera:N"),
        ("", "valid forms"),
        ("camera:abc", "camera:N"),
        ("sim?frames=x", "integers"),
        ("sim?colour=red", "unknown option 'colour'"),
    ],
)
def test_bad_specs_are_refused_with_a_reason(spec: str, says: str) -> None:
    with pytest.raises(SourceError, match=says):
        open_source(spec, Config())


def test_empty_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match=r"no meta\.jsonl and no images"):
        open_source(f"frames:{tmp_path}", Config())


def test_video_source_reads_every_frame(tmp_path: Path) -> None:
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 10.0, (64, 48))
    assert writer.isOpened()
    for i in range(5):
        writer.write(_image(i))
    writer.release()
    frames = list(open_source(f"video:{path}", Config()))
    assert [f.seq for f in frames] == [0, 1, 2, 3, 4]
    assert frames[0].image.shape == (48, 64, 3)
    assert all(b.t_capture_ns > a.t_capture_ns for a, b in itertools.pairwise(frames))


def test_camera_that_is_not_there_reconnects_without_crashing() -> None:
    cfg = Config()
    errors: list[str] = []
    src = open_source("camera:/dev/video_loadcam_absent", cfg, on_error=errors.append)
    try:
        deadline = time.monotonic() + 5.0
        while src.errors["open_failed"] < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert src.state == "reconnecting"
        assert src.errors["open_failed"] >= 2
        assert src.live
        assert "retry in" in errors[0]
    finally:
        src.close()
    assert src.state == "closed"
    assert list(src) == []


def test_record_writes_a_recording_that_reads_back(tmp_path: Path) -> None:
    _recording(tmp_path / "in", 3)
    out = tmp_path / "out"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "loadcam",
            "record",
            "--source",
            f"frames:{tmp_path / 'in'}",
            "--out",
            str(out),
            "--frames",  # the old spelling of --max-frames, kept for one release
            "2",
            "--format",
            "png",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert "wrote 2 frames" in proc.stderr
    assert (out / "config.yaml").is_file()
    src = open_source(f"frames:{out}", Config())
    assert src.config_path == out / "config.yaml"
    frames = list(src)
    assert [f.seq for f in frames] == [100, 101]
    assert frames[1].attitude is not None and frames[1].truth is not None
    assert np.array_equal(frames[1].image, _image(1))  # PNG: lossless


def test_record_refuses_bad_arguments(tmp_path: Path) -> None:
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "loadcam",
            "record",
            "--source",
            "nope:1",
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "unknown source" in proc.stderr


def test_sim_source_renders_a_swinging_load() -> None:
    src = open_source("sim?frames=4&fast=1&seed=3", Config())
    frames = list(src)
    assert src.live and src.state == "ended" and len(frames) == 4
    assert frames[0].image.shape == (480, 640, 3)
    assert all(f.attitude is not None and f.gimbal_rad is not None and f.truth for f in frames)
    loads = [f.truth["load_ned_m"] for f in frames if f.truth]
    assert all(abs(np.linalg.norm(x) - Config().load.cable_length_m) < 1e-9 for x in loads)
    assert loads[0] != loads[3]  # it swings
    assert all(b.t_capture_ns > a.t_capture_ns for a, b in itertools.pairwise(frames))


def test_camera_grabber_keeps_the_newest_frame_and_reopens_a_lost_device(tmp_path: Path) -> None:
    """The grabber thread on a real capture device that ends (a video file opened as a
    camera): frames are stamped at grab on this host's clock, and when the device stops
    delivering it is reopened with backoff, and frames flow again."""
    from loadcam.capture.camera import CameraSource

    path = tmp_path / "cam.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 30.0, (64, 48))
    for i in range(10):
        writer.write(_image(i % 8))
    writer.release()
    base = Config()
    cfg = dataclasses.replace(
        base, capture=dataclasses.replace(base.capture, reconnect_min_s=0.02, reconnect_max_s=0.05)
    )
    errors: list[str] = []
    # Taken before the source exists: its grabber thread starts grabbing at construction.
    before = time.monotonic_ns()
    src = CameraSource(str(path), cfg, on_error=errors.append, backend=cv2.CAP_ANY)
    try:
        frames = []
        deadline = time.monotonic() + 10.0
        while (src.reconnects < 2 or len(frames) < 3) and time.monotonic() < deadline:
            frames.append(next(src))
        assert src.reconnects >= 2 and src.errors["device_lost"] >= 2
        assert "reopening" in errors[0]
        assert all(f.t_capture_ns >= before for f in frames) and src.live
        assert [f.seq for f in frames] == list(range(len(frames)))
        assert src.state in ("running", "reconnecting")
    finally:
        src.close()
    assert src.state == "closed"
