"""``loadcam track`` as a real process on real Zenoh (loopback, free ports)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import zenoh
from conftest import free_port

from loadcam.bus import topics
from loadcam.bus.session import Bus, open_session
from loadcam.config import BusConfig

ROOT = Path(__file__).resolve().parents[1]
SWING = ROOT / "recorded_frames" / "swing"
FRAME_KEY = "loadcam/t1/camera/frame"


def ep(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def track(*args: str) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "loadcam", "track", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )


def finish(proc: subprocess.Popen[bytes], timeout_s: float = 30.0) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"tracker did not exit: {err.decode()[-2000:]}")
    return proc.returncode, out.decode(), err.decode()


def wait_for(q, pred, timeout_s: float = 10.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        item = q.get(0.1)
        if item is not None and pred(item):
            return item
    return None


def jpeg(image: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".jpg", image)
    assert ok
    return buf.tobytes()


def recorded(n: int) -> list[tuple[dict, bytes]]:
    lines = (SWING / "meta.jsonl").read_text().splitlines()[:n]
    out = []
    for line in lines:
        meta = json.loads(line)
        out.append((meta, (SWING / meta["file"]).read_bytes()))
    return out


@pytest.mark.slow
@pytest.mark.realtime  # an unpaced burst: what arrives depends on the host's load
def test_recording_to_a_subscriber_in_another_process(tmp_path):
    """Every frame's load message arrives, in order, identical to --jsonl but for t_ns."""
    port = free_port()
    ground = Bus(open_session(BusConfig(listen=[ep(port)])), "sim1")
    try:
        loads = ground.queue("load", maxsize=1000)
        status = ground.queue("status", maxsize=100)
        jsonl = tmp_path / "load.jsonl"
        proc = track(
            "--source", f"frames:{SWING}", "--max-frames", "120", "--jsonl", str(jsonl),
            "--listen", "none", "--connect", ep(port),
        )  # fmt: skip
        rc, _, err = finish(proc)
        assert rc == 0, err
        final = wait_for(status, lambda it: it.msg.state == "ended")
        assert final is not None, err
        time.sleep(0.3)  # the last status may overtake the last loads (other key)
        got = [it.msg for it in loads.drain() if it.msg is not None]
        seqs = [m.seq for m in got]
        # An unpaced recording is a burst (~300 frames/s); streams drop under congestion
        # rather than stall the tracker, so on a loaded machine a few may be missing, but
        # never reordered or duplicated. (bench bus checks 200 frames/s with none lost.)
        assert seqs == sorted(set(seqs)) and set(seqs) <= set(range(120))
        assert len(seqs) >= 110, f"{120 - len(seqs)} of 120 load messages lost"
        offline = [json.loads(line) for line in jsonl.read_text().splitlines()]
        assert [m["seq"] for m in offline] == list(range(120))
        for bus_msg in got:  # the bus carries what --jsonl wrote, field for field
            wire = topics.wire_dict("load", bus_msg)
            assert {**wire, "t_ns": 0} == {**offline[bus_msg.seq], "t_ns": 0}
        assert sum(m["valid"] for m in offline) > 100  # the recording is mostly detectable
        s = final.msg
        assert s.process == "track" and s.counters["frames"] == 120
        assert 0.8 < s.detection_rate <= 1.0
        assert s.latency_ms["p50"] is not None and s.latency_ms["p99"] >= s.latency_ms["p50"]
    finally:
        ground.close()


def _zenoh_tracker(port: int, extra: tuple[str, ...] = ()) -> subprocess.Popen[bytes]:
    cfg = SWING / "config.yaml"
    return track(
        "--config", str(cfg), "--vehicle", "t1", "--source", f"zenoh:{FRAME_KEY}",
        "--listen", ep(port), *extra,
    )  # fmt: skip


def _connect(port: int) -> Bus:
    return Bus(open_session(BusConfig(listen=[], connect=[ep(port)])), "t1")


def _first_status(ground: Bus, proc: subprocess.Popen[bytes]):
    status = ground.latest("status")
    got = status.wait(15.0)
    if got is None:
        proc.kill()
        pytest.fail(f"no status from the tracker: {proc.communicate()[1].decode()[-2000:]}")
    return status


@pytest.mark.slow
def test_frames_over_zenoh_in_load_out(tmp_path):
    """The tracker listens; the test connects, publishes JPEG frames and bad ones, and
    receives load messages; bad frames are counted in status and skipped."""
    port = free_port()
    proc = _zenoh_tracker(port, ("--jsonl", str(tmp_path / "l.jsonl")))
    ground = _connect(port)
    try:
        status = _first_status(ground, proc)
        loads = ground.queue("load", maxsize=1000)
        time.sleep(0.3)
        frames = recorded(20)
        for meta, data in frames:
            att = {k: meta[k] for k in ("seq", "t_capture_ns", "attitude_rad", "gimbal_rad")}
            ground.put_raw("camera/frame", data, json.dumps(att).encode())
            got = loads.get(5.0)
            assert got is not None and got.msg.seq == meta["seq"]
            assert got.msg.attitude_stale is False
        bad = [
            (b"not an image", b'{"seq": 99, "t_capture_ns": 5}'),
            (frames[0][1], b"not json"),
            (frames[0][1], b'{"seq": -1, "t_capture_ns": 5}'),
            (frames[0][1], None),
        ]
        for i, (payload, attachment) in enumerate(bad):
            ground.put_raw("camera/frame", payload, attachment)
            time.sleep(0.05)
            # A good frame after each bad one: the tracker goes on.
            ok_meta = json.dumps({"seq": 100 + i, "t_capture_ns": 1_000 + i}).encode()
            ground.put_raw("camera/frame", frames[0][1], ok_meta)
            got = wait_for(loads, lambda it, i=i: it.msg.seq == 100 + i)
            assert got is not None and got.msg.attitude_stale is True  # no attitude at all
        deadline = time.monotonic() + 5
        drops: dict = {}

        def counted(d: dict) -> int:
            # A bad frame is either decoded and counted, or replaced by the next one first.
            names = ("source_bad_attachment", "source_bad_image", "source_superseded")
            return sum(d.get(n, 0) for n in names)

        while time.monotonic() < deadline:
            s = status.get()
            drops = s.drops if s else {}
            if counted(drops) == len(bad):
                break
            time.sleep(0.1)
        assert counted(drops) == len(bad), drops
        assert drops.get("source_bad_attachment", 0) <= 3 and drops.get("source_bad_image", 0) <= 1
        assert proc.poll() is None  # still running
    finally:
        proc.send_signal(signal.SIGTERM)
        rc, _, err = finish(proc, 15)
        ground.close()
    assert rc == 0, err


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_cleanly(sig):
    """SIGINT/SIGTERM while waiting for frames: a last status 'stopped', exit 0, promptly."""
    port = free_port()
    proc = _zenoh_tracker(port)
    ground = _connect(port)
    try:
        status = _first_status(ground, proc)
        q = ground.queue("status", maxsize=100)
        time.sleep(0.2)
        proc.send_signal(sig)
        rc, _, err = finish(proc, 10)
        assert rc == 0, err
        last = wait_for(q, lambda it: it.msg.state == "stopped", timeout_s=5)
        assert last is not None, err
        assert status.get() is not None
        assert "stopping" in err
    finally:
        if proc.poll() is None:
            proc.kill()
        ground.close()


@pytest.mark.slow
def test_online_detect_config_and_a_garbage_flood():
    """Valid puts are applied and acknowledged by the queryable; a flood of garbage on
    config/detect changes nothing, is counted, and the tracker keeps running."""
    port = free_port()
    proc = _zenoh_tracker(port)
    ground = _connect(port)
    try:
        status = _first_status(ground, proc)
        (before,) = ground.get("config/detect", timeout_s=5.0)
        assert isinstance(before["hsv_hi"], list) and before["min_area_px"] != 55
        ground.publish("config/detect", {"hsv_hi": [179, 255, 77], "min_area_px": 55})
        deadline = time.monotonic() + 5
        now = before
        while time.monotonic() < deadline:
            (now,) = ground.get("config/detect", timeout_s=2.0)
            if now["hsv_hi"] == [179, 255, 77]:
                break
            time.sleep(0.05)
        assert now["hsv_hi"] == [179, 255, 77] and now["min_area_px"] == 55
        garbage = [
            b"", b"{", b"[]", b"null", b"\xff" * 100, b'{"schema": 1}',
            b'{"schema": 1, "t_ns": 1, "hsv_lo": [0, 300, 0]}',
            b'{"schema": 1, "t_ns": 1, "hsv_lo": "red"}',
            b'{"schema": 1, "t_ns": 1, "hsv_lo": [0, 0]}',
            b'{"schema": 1, "t_ns": 1, "hsv_lo": [0.5, 0, 0]}',
            b'{"schema": 1, "t_ns": 1, "min_area_px": -4}',
            b'{"schema": 1, "t_ns": 1, "min_area_px": 1e400}',
            b'{"schema": 1, "t_ns": 1, "kernel_px": {"a": 1}}',
            b'{"schema": 1, "t_ns": 1, "no_such_key": 1}',
            b'{"schema": 1, "t_ns": 1, "roi": "yes"}',
            b'{"schema": 1, "t_ns": 1, "hsv_lo": [[0], [0], [0]]}',
            b'{"schema": 1, "t_ns": 1, "max_area_px": 3}',
            json.dumps({"schema": 1, "t_ns": 1, "hsv_hi": [179, 255, 10**30]}).encode(),
            b'{"schema": 1, "t_ns": 1, "hsv_lo": NaN}',
            b'{"schema": 1, "t_ns": 1, ' + b'"a": [' * 5000 + b"]" * 5000 + b"}",
        ]  # fmt: skip
        schema_bad = 9  # rejected by the codec (not JSON objects, no t_ns, NaN, too deep)
        att_key = topics.key_for("t1", "vehicle/attitude")
        for _ in range(10):
            for g in garbage:
                ground.put_raw("config/detect", g)
                # The tracker's other input (a stream: make this test's puts wait, not drop).
                ground.session.put(att_key, g, congestion_control=zenoh.CongestionControl.BLOCK)
        # A query with a bad payload gets an error reply, not a crash.
        assert ground.get("config/detect", payload=garbage[6], timeout_s=2.0) == []
        time.sleep(1.0)
        (after,) = ground.get("config/detect", timeout_s=2.0)
        assert {**after, "t_ns": 0} == {**now, "t_ns": 0}

        def tally(s: dict) -> tuple[int, int, int]:
            bus_drops = s.counters["bus"]["dropped"]
            queue_full = bus_drops.get("queue_full", 0)
            codec = sum(bus_drops.values()) - queue_full - bus_drops.get("rejected", 0)
            return s.counters["config_rejected"], queue_full, codec

        # Every one is counted: by the codec, by the config check, or as a queue overflow
        # (+1 rejected: the query with a bad payload).
        expected_checked = 10 * (len(garbage) - schema_bad) + 1
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            s = status.get()
            assert s is not None
            rejected, queue_full, codec = tally(s)
            # config/detect: schema_bad each round; vehicle/attitude: every one is bad.
            if (
                codec == 10 * (schema_bad + len(garbage))
                and rejected + queue_full == expected_checked
            ):
                break
            time.sleep(0.1)
        assert proc.poll() is None
        assert codec == 10 * (schema_bad + len(garbage))
        assert rejected + queue_full == expected_checked
        assert s.counters["bus"]["dropped"].get("rejected") == 1
        assert "config/detect rejected" in s.last_error
    finally:
        proc.send_signal(signal.SIGTERM)
        rc, _, err = finish(proc, 15)
        ground.close()
    assert rc == 0, err


def test_track_help_and_bad_bus_argument():
    out = subprocess.run(
        [sys.executable, "-m", "loadcam", "track", "--help"], cwd=ROOT, capture_output=True
    )
    assert out.returncode == 0 and b"--connect" in out.stdout and b"--vehicle" in out.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "loadcam", "track", "--source", "sim", "--listen", "7447"],
        cwd=ROOT,
        capture_output=True,
    )
    assert bad.returncode == 2
    assert b"bad Zenoh endpoint '7447'" in bad.stderr.strip().splitlines()[-1]


def test_topics_constant_used():
    assert topics.key_for("t1", "camera/frame") == FRAME_KEY


@pytest.mark.slow
def test_sigterm_while_the_camera_is_reconnecting():
    """A live source stuck reconnecting (no such device) does not keep the tracker alive."""
    port = free_port()
    proc = track("--source", "camera:/dev/video-loadcam-none", "--wait", "0", "--listen", ep(port))
    ground = Bus(open_session(BusConfig(listen=[], connect=[ep(port)])), "sim1")
    try:
        status = ground.latest("status")
        got = status.wait(15.0)
        assert got is not None and got.msg.state in ("reconnecting", "starting", "no_frames")
        proc.send_signal(signal.SIGTERM)
        rc, _, err = finish(proc, 10)
        assert rc == 0, err
    finally:
        if proc.poll() is None:
            proc.kill()
        ground.close()
