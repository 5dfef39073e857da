"""``loadcam view``: what reaches the Rerun recording, read back with the SDK, from a black
box, from a ``monitor --record`` folder (with its previews) and live from a real bus."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from conftest import free_port

from loadcam.bus import topics
from loadcam.bus.session import Bus, open_session
from loadcam.config import BusConfig
from loadcam.control.blackbox import COLUMNS, HEADER, format_row

rr = pytest.importorskip("rerun")  # extras view/test: installed by the Makefile and CI
pa = pytest.importorskip("pyarrow")

ROOT = Path(__file__).resolve().parents[1]
S = 1_000_000_000


def read_rrd(path: Path) -> dict[str, dict[str, list[Any]]]:
    """Every entity of a saved recording: column -> values, in log order."""
    from rerun.chunk import RrdReader

    out: dict[str, dict[str, list[Any]]] = defaultdict(lambda: defaultdict(list))
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            col = batch.column(name)
            if "RowId" in name:
                continue
            if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
                col = col.cast(pa.int64())
            out[str(chunk.entity_path).lstrip("/")][name].extend(col.to_pylist())
    return out


def view(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "loadcam", "view", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip


def scalars(ents: dict[str, Any], path: str) -> list[float]:
    return [v[0] for v in ents[path]["Scalars:scalars"]]


def test_a_black_box_log(tmp_path: Path) -> None:
    rows = []
    for k in range(40):
        swing_n = math.radians(10.0) * math.cos(k / 5.0)
        rows.append(
            {c: "" for c in COLUMNS}
            | {
                "t_ns": 5 * S + k * 10_000_000, "mode": "position_hold" if k < 20 else "swing_free_loiter",
                "armed": 1, "pos_n": 0.01 * k, "pos_e": 0.0, "pos_d": -1.8,
                "load_n": 0.0, "load_e": math.sin(swing_n), "load_d": math.cos(swing_n),
                "swing_about_n_rad": swing_n, "swing_about_e_rad": 0.0, "sp_n": 1.0, "sp_e": 0.0, "sp_d": -1.8,
                "flags": "load_stale" if k < 5 else "",
            }
        )  # fmt: skip
    log = tmp_path / "control-x-001.csv"
    log.write_text(HEADER + "".join(format_row(r) for r in rows))
    out = tmp_path / "bb.rrd"
    r = view("--replay", str(log), "--save", str(out))
    assert r.returncode == 0, r.stderr
    assert "40 black-box rows" in r.stderr
    ents = read_rrd(out)
    want = [math.degrees(float(f"{math.radians(10.0) * math.cos(k / 5.0):.6g}")) for k in range(40)]
    assert scalars(ents, "sim1/swing/north_deg") == pytest.approx(want, abs=1e-6)
    assert scalars(ents, "sim1/position/height_m") == pytest.approx([1.8] * 40)
    assert scalars(ents, "sim1/setpoint/north_m") == pytest.approx([1.0] * 40)
    times = ents["sim1/swing/north_deg"]["time"]
    assert times[0] == 0 and times[-1] == 39 * 10_000_000  # ns since the first row
    modes = [t[0] for t in ents["sim1/status/mode"]["TextLog:text"]]
    assert modes == ["position_hold ARMED", "swing_free_loiter ARMED"]
    flags = [t[0] for t in ents["sim1/status/flags"]["TextLog:text"]]
    assert flags == ["load_stale", "-"]
    # 3-D: the cable joins the vehicle and the load hanging 1 m below it
    strip = np.array(ents["sim1/world/cable"]["LineStrips3D:strips"][-1][0])
    assert np.linalg.norm(strip[1] - strip[0]) == pytest.approx(1.0, abs=1e-5)
    assert ents["world"]["ViewCoordinates:xyz"]  # NED: z down


def _line(vid: str, topic: str, t_rx_ns: int, **fields: Any) -> str:
    msg = json.loads(topics.encode(topic, fields, t_ns=t_rx_ns - 1000))
    return json.dumps({"key": topics.key_for(vid, topic), "t_rx_ns": t_rx_ns, "msg": msg})


def _load(seq: int, valid: bool) -> dict[str, Any]:
    if not valid:
        return dict(seq=seq, t_capture_ns=seq, valid=False, pixel=None, area_px=0,
                    load_ned_m=None, swing_rad=None, latency_ms=5.0, reason="too_small")  # fmt: skip
    return dict(seq=seq, t_capture_ns=seq, valid=True, pixel=[320.0, 240.0], area_px=400.0,
                load_ned_m=[0.0, 0.17, 0.98], swing_rad=[0.17, 0.0], latency_ms=12.5)  # fmt: skip


def test_a_monitor_recording_with_its_previews(tmp_path: Path) -> None:
    folder = tmp_path / "rec"
    folder.mkdir()
    image = np.zeros((240, 320, 3), np.uint8)
    cv2.circle(image, (160, 120), 10, (10, 10, 10), -1)  # dark: inside the default HSV range
    ok, jpeg = cv2.imencode(".jpg", image)
    assert ok
    (folder / "d1-000000.jpg").write_bytes(jpeg.tobytes())
    lines = [
        json.dumps({"key": "loadcam/d1/preview", "t_rx_ns": 1 * S, "msg": None, "bytes": len(jpeg)}),
        _line("d1", "load", 2 * S, **_load(1, True)),
        _line("d1", "vehicle/pose", 2 * S + 1, pos_ned_m=[1.0, 2.0, -1.8], yaw_rad=0.0),
        _line("d1", "control/state", 3 * S, mode="swing_free_loiter", armed=True,
              setpoint_ned_m=[1.0, 2.0, -1.8], rc_us={"roll": 1500}, flags=["load_stale"]),
        _line("d1", "load", 4 * S, **_load(2, False)),
    ]  # fmt: skip
    (folder / "monitor-20260101-000000.jsonl").write_text("\n".join(lines) + "\n")
    out = tmp_path / "rec.rrd"
    r = view("--replay", str(folder), "--save", str(out), "--mask")
    assert r.returncode == 0, r.stderr
    ents = read_rrd(out)
    blob = ents["d1/camera/image"]["EncodedImage:blob"][0]
    assert bytes(blob[0] if isinstance(blob[0], list) else blob) == jpeg.tobytes()
    # the 640x480 frame's pixel, scaled to the 320-px preview; outline a circle of the area
    assert ents["d1/camera/detection/centre"]["Points2D:positions"][0] == [[160.0, 120.0]]
    outline = np.array(ents["d1/camera/detection/outline"]["LineStrips2D:strips"][0][0])
    r_px = np.linalg.norm(outline - [160.0, 120.0], axis=1)
    assert r_px == pytest.approx(math.sqrt(400.0 / math.pi) / 2, rel=1e-4)
    assert "d1/camera/roi" in ents
    assert [t[0] for t in ents["d1/camera/reason"]["TextLog:text"]] == ["miss: too_small"]
    assert scalars(ents, "d1/swing/north_deg") == pytest.approx([math.degrees(0.17)])
    assert scalars(ents, "d1/position/east_m") == [2.0]
    assert [t[0] for t in ents["d1/status/mode"]["TextLog:text"]] == ["swing_free_loiter ARMED"]
    # the load in 3-D hangs from the vehicle: vehicle position + load vector
    load = ents["d1/world/load"]["Points3D:positions"][-1][0]
    assert load == pytest.approx([1.0, 2.17, -0.82], abs=1e-6)
    # --mask: the HSV mask of the preview (the dark disc and the black background pass)
    assert "d1/camera/mask" in ents


@pytest.mark.slow
def test_live_on_the_bus(tmp_path: Path) -> None:
    port = free_port()
    vehicle = Bus(open_session(BusConfig(listen=[f"tcp/127.0.0.1:{port}"])), "d1")
    out = tmp_path / "live.rrd"
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "loadcam", "view", "--listen", "none", "--vehicle", "d1",
             "--connect", f"tcp/127.0.0.1:{port}", "--duration", "6", "--save", str(out)],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        flag = vehicle.matching("load")
        assert flag.wait(20.0)
        for seq in range(5):
            vehicle.publish("load", _load(seq, True))
        vehicle.publish("vehicle/pose", {"pos_ned_m": [0.5, 0.0, -1.5], "yaw_rad": 0.0})
        _, err = proc.communicate(timeout=60)
    finally:
        vehicle.close()
    assert proc.returncode == 0, err
    ents = read_rrd(out)
    assert len(scalars(ents, "d1/swing/north_deg")) == 5
    assert scalars(ents, "d1/position/height_m") == [1.5]
