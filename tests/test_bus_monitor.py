"""``loadcam monitor``: the table from a recorded stream, and live against real Zenoh."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import free_port

from loadcam.bus import topics
from loadcam.bus.monitor import Fleet, read_record, render_table
from loadcam.bus.session import Bus, open_session
from loadcam.config import BusConfig

ROOT = Path(__file__).resolve().parents[1]
S = 1_000_000_000


def line(vid: str, topic: str, t_rx_ns: int, **fields) -> str:
    msg = json.loads(topics.encode(topic, fields, t_ns=t_rx_ns - 1000))
    return json.dumps({"key": topics.key_for(vid, topic), "t_rx_ns": t_rx_ns, "msg": msg})


def load_fields(seq: int, swing_deg: tuple[float, float] | None) -> dict:
    if swing_deg is None:
        return dict(seq=seq, t_capture_ns=seq, valid=False, pixel=None, area_px=0,
                    load_ned_m=None, swing_rad=None, latency_ms=5.0, reason="nothing")  # fmt: skip
    sw = [math.radians(a) for a in swing_deg]
    return dict(seq=seq, t_capture_ns=seq, valid=True, pixel=[320.0, 240.0], area_px=900,
                load_ned_m=[0.1, -0.2, 0.97], swing_rad=sw, latency_ms=12.5)  # fmt: skip


@pytest.fixture
def recording(tmp_path: Path) -> Path:
    lines = [
        line(
            "d1",
            "status",
            1 * S,
            process="track",
            state="running",
            fps=29.7,
            counters={},
            last_error="",
            latency_ms={"p50": 11.0, "p99": 31.5},
        ),
        line("d2", "load", 2 * S, **load_fields(7, None)),
        line(
            "d1",
            "control/state",
            3 * S,
            mode="swing_free_loiter",
            armed=True,
            setpoint_ned_m=[0, 0, -1.8],
            rc_us={"roll": 1500, "pitch": 1480, "yaw": 1500, "throttle": 1360},
            flags=["cable_mismatch"],
            pendulum={"length_m": 0.812, "length_sd_m": 0.01, "ready": True},
        ),
        "this line is not JSON",
        json.dumps({"key": "loadcam/Bad Id/load", "t_rx_ns": 1, "msg": {}}),
        json.dumps({"key": "loadcam/d1/load", "t_rx_ns": "soon", "msg": {}}),
        json.dumps({"key": "loadcam/d1/preview", "t_rx_ns": 4 * S, "msg": None, "bytes": 9000}),
        line("d1", "load", 10 * S, **load_fields(300, (12.34, -5.0))),
    ]
    path = tmp_path / "rec.jsonl"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_table_from_a_recorded_stream(recording: Path):
    items = list(read_record(recording))
    bad = [i for i in items if isinstance(i, str)]
    assert len(bad) == 3 and all(str(recording) in b for b in bad)
    fleet = Fleet()
    for it in items:
        if not isinstance(it, str):
            fleet.add(it)
    table = render_table(fleet, 10 * S)
    rows = {r.split()[0]: r for r in table.splitlines()[2:]}
    d1, d2 = rows["d1"], rows["d2"]
    assert "tracked" in d1 and "+12.3 -5.0" in d1 and "+0.10 -0.20 +0.97" in d1
    assert "29.7" in d1 and "11.0/31.5" in d1 and "running" in d1
    assert "swing_free_loiter*" in d1  # armed
    assert "R1500 P1480 Y1500 T1360" in d1
    assert "!0.81" in d1  # the identified cable, off the config (flag cable_mismatch)
    assert "STALE" not in d1 and "0.0s ago" in d1
    # d2 was last heard 8 s before the end of the stream.
    assert "nothing" in d2 and "STALE 8s" in d2
    assert fleet.vehicles["d1"].counts == {"status": 1, "control/state": 1, "preview": 1, "load": 1}


def test_replay_command(recording: Path):
    out = subprocess.run(
        [sys.executable, "-m", "loadcam", "monitor", "--replay", str(recording)],
        cwd=ROOT, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "STALE 8s" in out.stdout and "+12.3 -5.0" in out.stdout
    assert "5 messages replayed" in out.stdout and "3 bad lines skipped" in out.stdout
    assert out.stderr.count("(skipped)") == 3


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--replay", "/nonexistent.jsonl"], "no such file"),
        (["--duration", "-1"], "--duration must be > 0"),
        (["--connect", "localhost"], "bad Zenoh endpoint"),
    ],
)
def test_bad_arguments_exit_2(args, needle):
    out = subprocess.run(
        [sys.executable, "-m", "loadcam", "monitor", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 2 and needle in out.stderr.strip().splitlines()[-1]


@pytest.mark.slow
def test_live_json_record_and_preview(tmp_path: Path):
    port = free_port()
    vehicle = Bus(open_session(BusConfig(listen=[f"tcp/127.0.0.1:{port}"])), "d1")
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "loadcam", "monitor", "--json", "--duration", "4", "--vehicle", "d1",
             "--listen", "none", "--connect", f"tcp/127.0.0.1:{port}",
             "--record", str(tmp_path / "rec"), "--preview", str(tmp_path / "prev")],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        ok, jpeg = cv2.imencode(".jpg", np.zeros((24, 32, 3), np.uint8))
        assert ok
        # Wait for the monitor's subscription, then send a known set.
        flag = vehicle.matching("load")
        assert flag.wait(15.0)
        for seq in range(5):
            vehicle.publish("load", load_fields(seq, (1.0, 2.0)))
            vehicle.publish("load", load_fields(seq, (1.0, 2.0)), vehicle_id="d2")  # filtered
        vehicle.put_raw("preview", jpeg.tobytes())
        vehicle.put_raw("load", b"{broken")
        out, err = proc.communicate(timeout=30)
    finally:
        vehicle.close()
    assert proc.returncode == 0, err
    lines = [json.loads(x) for x in out.splitlines() if x.strip()]
    assert not [x for x in lines if not x["key"].startswith("loadcam/d1/")]
    loads = [x for x in lines if x["key"] == "loadcam/d1/load"]
    assert [x["msg"]["seq"] for x in loads] == list(range(5))
    assert all(isinstance(x["t_rx_ns"], int) for x in lines)
    previews = [x for x in lines if x["key"] == "loadcam/d1/preview"]
    assert len(previews) == 1 and previews[0]["msg"] is None and previews[0]["bytes"] == len(jpeg)
    (rec,) = (tmp_path / "rec").glob("monitor-*.jsonl")
    assert [json.loads(x) for x in rec.read_text().splitlines()] == lines
    saved = sorted((tmp_path / "prev").glob("d1-*.jpg"))
    assert len(saved) == 1 and saved[0].read_bytes() == jpeg.tobytes()
