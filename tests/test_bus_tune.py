"""``loadcam tune``: HSV proposals, the YAML edit, offline on a recording, online round trip."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from conftest import free_port
from hypothesis import given, settings
from hypothesis import strategies as st

from loadcam.bus.session import Bus, open_session
from loadcam.config import BusConfig, ConfigError, DetectConfig, load_config
from loadcam.detect import threshold
from loadcam.detect.tuning import propose_hsv
from loadcam.tune import save_hsv

ROOT = Path(__file__).resolve().parents[1]
SWING = ROOT / "recorded_frames" / "swing"
rng = np.random.default_rng(4)


def hsv_cluster(h: float, s: float, v: float, n: int = 400, spread=(3, 12, 12)) -> np.ndarray:
    px = np.stack(
        [
            (h + rng.normal(0, spread[0], n)) % 180,
            np.clip(s + rng.normal(0, spread[1], n), 0, 255),
            np.clip(v + rng.normal(0, spread[2], n), 0, 255),
        ],
        axis=1,
    )
    return px.round().astype(np.uint8)


def covered(px: np.ndarray, lo, hi) -> float:
    """Share of the sample inside the bounds, by the detector's own threshold()."""
    img = cv2.cvtColor(px.reshape(1, -1, 3), cv2.COLOR_HSV2BGR)
    params = DetectConfig(hsv_lo=lo, hsv_hi=hi)
    mask = threshold(img, params)
    return float((mask > 0).mean())


def test_black_load_leaves_hue_and_saturation_open():
    px = np.concatenate([hsv_cluster(h, 60, 25, 50, (40, 60, 8)) for h in range(0, 180, 20)])
    lo, hi = propose_hsv(px)
    assert lo[0] == 0 and hi[0] == 179 and lo[1] == 0 and hi[1] == 255
    assert lo[2] == 0 and 40 < hi[2] < 100
    assert covered(px, lo, hi) > 0.97


def test_red_load_wraps_the_hue():
    px = np.concatenate([hsv_cluster(178, 200, 180, 300), hsv_cluster(2, 200, 180, 300)])
    lo, hi = propose_hsv(px)
    assert lo[0] > hi[0]  # wraps through 0
    assert 160 < lo[0] < 179 and 0 < hi[0] < 20
    assert covered(px, lo, hi) > 0.95
    # ...and a green background is outside.
    assert covered(hsv_cluster(60, 200, 180), lo, hi) == 0.0


def test_green_load_is_narrow():
    px = hsv_cluster(60, 180, 150)
    lo, hi = propose_hsv(px)
    assert lo[0] < 60 < hi[0] and hi[0] - lo[0] < 40
    assert covered(px, lo, hi) > 0.95
    assert covered(hsv_cluster(120, 180, 150), lo, hi) == 0.0


def test_empty_sample_is_an_error():
    with pytest.raises(ValueError, match="no pixels"):
        propose_hsv(np.zeros((0, 3), np.uint8))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 179), st.integers(60, 255), st.integers(60, 255), st.integers(1, 8))
def test_proposal_covers_its_sample(h, s, v, spread):
    px = hsv_cluster(h, s, v, 300, (spread, 10, 10))
    lo, hi = propose_hsv(px)
    DetectConfig(hsv_lo=lo, hsv_hi=hi)  # always a valid config
    assert covered(px, lo, hi) > 0.95


# --------------------------------------------------------------------------- --save

VEHICLE_YAML = """\
# drone 7, tuned in the hangar
vehicle: {id: d7}   # the id
detect:
  # thresholds for the black ball
  hsv_lo: [0, 0, 0]     # lower
  hsv_hi: [179, 255, 60]
  min_area_px: 40
load:
  cable_length_m: 1.5  # measured
"""


def test_save_edits_only_the_hsv_lines(tmp_path):
    p = tmp_path / "v.yaml"
    p.write_text(VEHICLE_YAML)
    save_hsv(p, [5, 10, 20], [170, 250, 90])
    text = p.read_text()
    old, new = VEHICLE_YAML.splitlines(), text.splitlines()
    changed = [(a, b) for a, b in zip(old, new) if a != b]
    assert len(old) == len(new) and len(changed) == 2
    assert changed[0][1] == "  hsv_lo: [5, 10, 20]     # lower"
    assert changed[1][1] == "  hsv_hi: [170, 250, 90]"
    cfg = load_config(p)
    assert cfg.detect.hsv_lo == [5, 10, 20] and cfg.load.cable_length_m == 1.5


def test_save_turns_a_block_list_into_one_line(tmp_path):
    p = tmp_path / "v.yaml"
    p.write_text(
        "detect:\n  hsv_lo:\n  - 0\n  - 0\n  - 0\n"
        "  hsv_hi:  # upper\n    - 179\n    - 255\n    - 60\nload: {}\n"
    )
    save_hsv(p, [1, 2, 3], [4, 5, 6])
    assert p.read_text() == "detect:\n  hsv_lo: [1, 2, 3]\n  hsv_hi: [4, 5, 6]  # upper\nload: {}\n"


def test_save_adds_missing_keys_and_sections(tmp_path):
    p = tmp_path / "v.yaml"
    p.write_text("detect:\n    min_area_px: 50  # keep\n")
    save_hsv(p, [1, 2, 3], [4, 5, 6])
    assert "    min_area_px: 50  # keep" in p.read_text()
    assert load_config(p).detect.hsv_hi == [4, 5, 6]
    q = tmp_path / "w.yaml"
    q.write_text("vehicle:\n  id: d2  # hello\n")
    save_hsv(q, [1, 2, 3], [4, 5, 6])
    assert q.read_text().startswith("vehicle:\n  id: d2  # hello\n")
    assert yaml.safe_load(q.read_text())["detect"]["hsv_lo"] == [1, 2, 3]


@pytest.mark.parametrize(
    "text, needle",
    [
        ("detect:\n  hsv_lo:\n  min_area_px: 4\n", "hsv_lo"),
        # an inline section is now written out as a block (tests/test_config_edit.py)
        ("detect:\n  hsv_lo: [0, 0]\n", "hsv_lo"),  # the file itself is invalid
    ],
)
def test_save_refuses_what_it_cannot_edit_safely(tmp_path, text, needle):
    p = tmp_path / "v.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=needle):
        save_hsv(p, [1, 2, 3], [4, 5, 6])
    assert p.read_text() == text  # untouched
    assert list(tmp_path.iterdir()) == [p]  # no temporary left behind


# --------------------------------------------------------------------------- the command


def tune(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "loadcam", "tune", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip


def test_offline_on_a_recording(tmp_path):
    meta = json.loads((SWING / "meta.jsonl").read_text().splitlines()[0])
    u, v = (round(c) for c in meta["truth"]["pixel"])
    sheet = tmp_path / "sheet.png"
    out = tune(
        "--source", f"frames:{SWING}", "--roi", f"{u - 6},{v - 6},12,12", "--max-frames", "40",
        "--sheet", str(sheet), "--samples", "4",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "proposed from 144 pixels" in out.stdout
    rate = float(out.stdout.split("frames (")[1].split("%")[0])
    assert rate > 85.0
    img = cv2.imread(str(sheet))
    assert img is not None and img.shape == (240, 1280, 3)
    # Explicit bounds that cannot match a dark load give no detections.
    bad = tune("--source", f"frames:{SWING}", "--max-frames", "10",
               "--hsv-lo", "60,200,200", "--hsv-hi", "70,255,255")  # fmt: skip
    assert bad.returncode == 0 and "detected in 0/10 frames" in bad.stdout


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--source", f"frames:{SWING}", "--roi", "9000,9000,5,5", "--max-frames", "2"], "outside"),
        (["--source", f"frames:{SWING}", "--hsv-lo", "0,0,0"], "both --hsv-lo and --hsv-hi"),
        (["--source", f"frames:{SWING}", "--roi", "1,2,3"], "--roi must be 4"),
        (["--source", f"frames:{SWING}", "--hsv-lo", "0,0,0", "--hsv-hi", "200,0,0"], "hsv_hi"),
        (["--source", "/nonexistent.png"], "cannot read the image"),
        (["--source", "camera:0"], "offline"),
        ([], "give --source"),
        (
            [
                "--source",
                f"frames:{SWING}",
                "--pixel",
                "5,5",
                "--frame",
                "999",
                "--max-frames",
                "2",
            ],
            "--frame 999",
        ),
    ],
)
def test_bad_input_exits_2(args, needle):
    out = tune(*args)
    assert out.returncode == 2 and needle in out.stderr.strip().splitlines()[-1], out.stderr


def test_online_no_tracker_is_a_clear_failure():
    out = tune("--vehicle", "t9", "--connect", f"tcp/127.0.0.1:{free_port()}", "--listen", "none",
               "--hsv-lo", "0,0,0", "--hsv-hi", "179,255,70", "--timeout", "1")  # fmt: skip
    assert out.returncode == 1 and "tracker did not answer" in out.stderr  # a peer, not input


@pytest.mark.slow
def test_online_round_trip(tmp_path):
    """tune puts to a running tracker (a real process), gets the acknowledgement, reports
    the detection rate that follows, and saves to the YAML."""
    port = free_port()
    cfg_file = tmp_path / "v.yaml"
    cfg_file.write_text((SWING / "config.yaml").read_text())
    tracker = subprocess.Popen(
        [sys.executable, "-m", "loadcam", "track", "--config", str(cfg_file), "--vehicle", "t1",
         "--source", "zenoh:loadcam/t1/camera/frame", "--listen", f"tcp/127.0.0.1:{port}"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    camera = Bus(open_session(BusConfig(listen=[], connect=[f"tcp/127.0.0.1:{port}"])), "t1")
    stop = threading.Event()
    metas = [json.loads(x) for x in (SWING / "meta.jsonl").read_text().splitlines()[:60]]
    images = [(SWING / m["file"]).read_bytes() for m in metas]

    def feed() -> None:
        i = 0
        while not stop.is_set():
            m = metas[i % len(metas)]
            att = {"seq": i, "t_capture_ns": time.monotonic_ns(), "attitude_rad": m["attitude_rad"],
                   "gimbal_rad": m["gimbal_rad"]}  # fmt: skip
            camera.put_raw("camera/frame", images[i % len(images)], json.dumps(att).encode())
            i += 1
            stop.wait(1 / 30)

    feeder = threading.Thread(target=feed)
    feeder.start()
    try:
        out = tune("--vehicle", "t1", "--connect", f"tcp/127.0.0.1:{port}", "--listen", "none",
                   "--hsv-lo", "0,0,0", "--hsv-hi", "179,255,71", "--timeout", "15",
                   "--watch", "2", "--save", str(cfg_file))  # fmt: skip
        assert out.returncode == 0, out.stderr + tracker.stderr.read1().decode()  # type: ignore[union-attr]
        assert "t1 acknowledged hsv_lo [0, 0, 0] hsv_hi [179, 255, 71]" in out.stdout
        line = next(x for x in out.stdout.splitlines() if "detection rate after the change" in x)
        rate = float(line.split("change: ")[1].split("%")[0])
        assert rate > 50.0  # offline on these frames: 83 %; live, frames loop and jump
        replies = camera.get("config/detect", timeout_s=2.0)
        assert replies and replies[0]["hsv_hi"] == [179, 255, 71]
        assert load_config(cfg_file).detect.hsv_hi == [179, 255, 71]
        # Bounds that match nothing: the rate that follows drops to zero.
        out = tune("--vehicle", "t1", "--connect", f"tcp/127.0.0.1:{port}", "--listen", "none",
                   "--hsv-lo", "60,200,200", "--hsv-hi", "70,255,255", "--watch", "2")  # fmt: skip
        assert out.returncode == 0, out.stderr
        assert "detection rate after the change: 0.0%" in out.stdout
    finally:
        stop.set()
        feeder.join()
        tracker.send_signal(signal.SIGTERM)
        try:
            tracker.wait(15)
        finally:
            if tracker.poll() is None:
                tracker.kill()
        camera.close()
    assert tracker.returncode == 0


def test_offline_on_an_image_and_a_video(tmp_path):
    meta = json.loads((SWING / "meta.jsonl").read_text().splitlines()[0])
    u, v = (round(c) for c in meta["truth"]["pixel"])
    image = cv2.imread(str(SWING / meta["file"]))
    png = tmp_path / "one.png"
    cv2.imwrite(str(png), image)
    out = tune("--source", str(png), "--pixel", f"{u},{v}", "--radius", "6")
    assert out.returncode == 0, out.stderr
    assert "proposed from" in out.stdout and "detected in 1/1 frames" in out.stdout
    video = tmp_path / "v.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, (640, 480))
    assert writer.isOpened()
    for line in (SWING / "meta.jsonl").read_text().splitlines()[:8]:
        writer.write(cv2.imread(str(SWING / json.loads(line)["file"])))
    writer.release()
    out = tune("--source", f"video:{video}", "--config", str(SWING / "config.yaml"),
               "--pixel", f"{u},{v}", "--radius", "6")  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "detected in 8/8 frames" in out.stdout or "detected in 7/8 frames" in out.stdout


def test_explain_names_the_gate_and_the_margin() -> None:
    """``--explain``: every missed frame of a recording names the soft gate that rejected
    its closest blob, the measure against the key's value, and a tally by gate."""
    out = tune("--source", f"frames:{ROOT / 'recorded_frames' / 'hard_light'}", "--explain")
    assert out.returncode == 0, out.stderr
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("tune: #")]
    assert lines, out.stdout
    assert all("weakest:" in ln and "< min_score" in ln for ln in lines)
    assert any("vs detect." in ln for ln in lines)
    tally = next(ln for ln in out.stdout.splitlines() if ln.startswith("tune: misses by gate:"))
    counted = sum(int(part.split()[-1]) for part in tally.split(":", 2)[2].split(","))
    assert counted == len(lines)


def test_explain_advises_when_the_misses_are_for_want_of_a_cord(tmp_path) -> None:
    """The swing recording was drawn without a cable; told that the camera sees one, the
    detector turns loads away for want of it (cord_absent), and ``--explain`` says so, with
    the rate the recording gives without the cord's evidence. With the recording's own
    config (``cable_visible: false``) there is nothing to advise."""
    source = f"frames:{SWING}"
    wrong = tmp_path / "config.yaml"
    text = (SWING / "config.yaml").read_text()
    assert "cable_visible: false" in text
    wrong.write_text(text.replace("cable_visible: false", "cable_visible: true"))
    out = tune("--source", source, "--config", str(wrong), "--explain")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    advice = next(ln for ln in lines if "misses fell for want of a cord" in ln)
    cord, misses = (int(w) for w in advice.split()[1:5:3])
    assert cord >= 3 and cord >= 0.3 * misses
    assert any("set load.cable_visible: false" in ln for ln in lines)

    def rate(prefix: str) -> float:
        ln = next(x for x in lines if x.startswith(prefix))
        return float(ln.split("detected in ", 1)[1].split("(")[1].split("%")[0])

    assert rate("tune: with load.cable_visible: false:") > rate("tune: detected in")
    out = tune("--source", source, "--explain")
    assert out.returncode == 0, out.stderr
    assert "want of a cord" not in out.stdout


def test_whole_range_proposal_prints_its_margin() -> None:
    """``--whole`` on the red recording (exposure 0.6-1.5, hue across 0/180): bounds from
    the load's pixels in every frame it was found; the worst frame's share in range and the
    V margin are printed, and the new bounds find the load at least as often."""
    out = tune("--source", f"frames:{ROOT / 'recorded_frames' / 'red'}", "--whole")
    assert out.returncode == 0, out.stderr
    text = out.stdout
    line = next(ln for ln in text.splitlines() if ln.startswith("tune: proposed over"))
    assert "(hue wraps)" in line and "worst frame #" in line and "V margin" in line

    def rate(prefix: str) -> float:
        ln = next(x for x in text.splitlines() if x.startswith(prefix))
        return float(ln.split("detected", 2)[2].split("(")[1].split("%")[0])

    assert rate("tune: with them:") >= rate("tune: detected in")


def test_save_writes_an_inline_section_out_as_a_block(tmp_path):
    p = tmp_path / "v.yaml"
    p.write_text("detect: {hsv_lo: [0, 0, 0], min_area_px: 4}  # mine\n")
    save_hsv(p, [1, 2, 3], [170, 255, 90])
    assert p.read_text().splitlines() == [
        "detect:  # mine",
        "  hsv_hi: [170, 255, 90]",
        "  hsv_lo: [1, 2, 3]",
        "  min_area_px: 4",
    ]
