"""``loadcam control`` as a real process: MSP over a real pty to the simulated flight
controller, pose and commands over real Zenoh on loopback; the RC frames the FC received
must respond as the sign conventions say. Also: SIGINT sends a disarmed frame, SIGKILL
leaves a black box that still parses, and a lost FC link resumes in position hold (and
follows the FC's own failsafe disarm)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from conftest import free_port

from loadcam.bus.session import Bus, open_session
from loadcam.config import BusConfig
from loadcam.control.blackbox import read_log
from loadcam.sim.fc import SimFlightController
from loadcam.types import Attitude

VID = "ctltest"
HERE = [0.0, 0.0, -1.5]
# Timing margins for a busy 2-core host, where the controller's loop and the simulated FC's
# thread (in this process) can each stall for a few hundred ms: the FC flags RX loss (and
# refuses to arm, latching the switch) after RX_LOSS_S without a frame (Betaflight: 0.15 s),
# the controller calls the link lost after 3 requests of 3 tries of MSP_TIMEOUT_S (0.1 s).
RX_LOSS_S = 0.5
MSP_TIMEOUT_S = 0.3
# The controller fails safe on a pose older than this (default 0.2 s); the test's pose
# thread publishes at 50 Hz but can stall past 0.2 s on such a host.
POSE_TIMEOUT_S = 1.0


def write_config(tmp: Path, port: int, **control) -> Path:
    cfg = {
        "vehicle": {"id": VID},
        "bus": {"listen": [f"tcp/127.0.0.1:{port}"], "connect": []},
        "control": {"manual_source": "bus", "pose_timeout_s": POSE_TIMEOUT_S, **control},
        "blackbox": {"dir": str(tmp / "bb"), "flush_s": 0.1},
        "fc": {"timeout_s": MSP_TIMEOUT_S},
    }
    path = tmp / "vehicle.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def start(cfg: Path, fc_url: str, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "loadcam", "control", "--config", str(cfg), "--fc", fc_url, *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        env=env,
    )


class Ground:
    """The test's side of the bus: a pose source and a ground station."""

    def __init__(self, port: int) -> None:
        session = open_session(BusConfig(), listen=[], connect=[f"tcp/127.0.0.1:{port}"])
        self.bus = Bus(session, VID)
        self.state = self.bus.latest("control/state")
        self.status = self.bus.latest("status")
        self.attitude = self.bus.latest("vehicle/attitude")
        self.states = self.bus.queue("control/state", maxsize=4096)
        self.pose = list(HERE)
        self.pose_on = True
        self.sticks: dict | None = None
        self._stop = False
        self._thread = threading.Thread(target=self._pose_loop, daemon=True)
        self._thread.start()

    def _pose_loop(self) -> None:
        while not self._stop:
            if self.pose_on:
                self.bus.publish("vehicle/pose", {"pos_ned_m": self.pose, "yaw_rad": 0.0})
            if self.sticks is not None:  # a ground joystick
                self.bus.publish("control/manual", {"rc_us": self.sticks})
            time.sleep(0.02)

    def put(self, topic: str, fields: dict) -> None:
        self.bus.publish(topic, fields)

    def wait(self, cond, timeout_s: float, what):
        """Poll ``cond`` until it is truthy (returned); ``what`` (a string or a callable
        giving one, evaluated on timeout) says what was awaited."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            got = cond()
            if got:
                return got
            time.sleep(0.02)
        raise AssertionError(f"timed out waiting for {what() if callable(what) else what}")

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2)
        self.bus.close()


def fresh_pose(state: dict) -> bool:
    """The controller has a pose it can use (an arm command is refused without one)."""
    return bool(state.pose_ned_m) and "pose_stale" not in state.flags


def stop(proc: subprocess.Popen, sig=signal.SIGINT) -> str:
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, _ = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out.decode(errors="replace")


@pytest.mark.slow
def test_controller_process_over_pty_and_zenoh(tmp_path):
    """Signs, attitude republished, rejections counted, failsafe and back, joystick
    override, then SIGTERM: a disarmed frame last."""
    fc = SimFlightController(rx_loss_s=RX_LOSS_S)
    pty = fc.serve_pty()
    port = free_port()
    proc = start(write_config(tmp_path, port), f"serial://{pty}")
    ground = Ground(port)
    try:
        ground.wait(
            lambda: (s := ground.state.get()) and fresh_pose(s), 20, "control/state with a pose"
        )  # arming is refused (and counted) without a pose
        assert not fc.armed
        ground.put("control/mode", {"mode": "position_hold"})
        ground.put("control/arm", {"arm": True})
        ground.wait(lambda: fc.armed, 15, lambda: f"the simulated FC to arm ({fc.state()})")
        ground.wait(lambda: (s := ground.status.get()) and s.fc_armed, 5, "fc_armed in status")

        def rc_after(setpoint, axis, pred, what):
            ground.put("control/setpoint", {"pos_ned_m": setpoint})
            return ground.wait(
                lambda: (rc := fc.last_rc()) is not None and pred(getattr(rc, axis)) and rc,
                5,
                what,
            )

        # the vehicle is north of the setpoint: pitch stick back (nose up, low µs)
        rc = rc_after([-0.5, 0.0, -1.5], "pitch", lambda v: v < 1450, "pitch stick back")
        assert abs(rc.roll - 1500) <= 2
        # east of it... the setpoint is east: roll right (high µs)
        rc_after([0.0, 0.5, -1.5], "roll", lambda v: v > 1550, "roll stick right")
        # south of it: pitch forward (nose down, high µs)
        rc_after([0.5, 0.0, -1.5], "pitch", lambda v: v > 1550, "pitch stick forward")
        # above it: throttle up
        rc_after([0.0, 0.0, -2.5], "throttle", lambda v: v > 1400, "throttle up")

        # the attitude read over MSP is republished in loadcam's convention (pitch nose up +)
        fc.set_vehicle_state(attitude=Attitude(0.1, 0.2, 0.3))
        att = ground.wait(
            lambda: (a := ground.attitude.get()) and abs(a.pitch_rad - 0.2) < 0.002 and a,
            5,
            "vehicle/attitude",
        )
        assert att.roll_rad == pytest.approx(0.1, abs=0.002)

        # bad input is rejected with a counted reason; the loop keeps running. The bus
        # drops what is malformed as a message (bad_type); the controller what it cannot use.
        bad_pose = {"schema": 1, "t_ns": 1, "pos_ned_m": [0, 0], "yaw_rad": 0}
        ground.bus.put_raw("vehicle/pose", json.dumps(bad_pose).encode())
        # (publish checks what it sends, so a bad mode goes out as raw bytes)
        bad_mode = {"schema": 1, "t_ns": 1, "mode": "hover"}
        ground.bus.put_raw("control/mode", json.dumps(bad_mode).encode())
        load_above = {
            "seq": 1,
            "t_capture_ns": 1,
            "valid": True,
            "pixel": [1, 1],
            "area_px": 50,
            "load_ned_m": [0.0, 0.0, -1.0],
            "swing_rad": [0.0, 0.0],
            "latency_ms": 30,
        }
        ground.put("load", load_above)
        ground.pose = [3.0, 0.0, -1.5]  # a mocap body swap: not followed
        time.sleep(0.1)
        ground.pose = list(HERE)
        status = ground.wait(
            lambda: (
                (s := ground.status.get())
                and s.counters["bus"]["dropped"].get("bad_type", 0) >= 2
                and s.counters.get("bad_load", 0) >= 1
                and s.counters.get("pose_jump", 0) >= 1
                and s
            ),
            5,
            f"rejection counters in status: {ground.status.get()}",
        )
        assert status.process == "control" and status.link_state == "up"
        assert status.counters["msp"]["frames_tx"] > 0
        assert fc.armed

        # pose lost: failsafe, level and hover, reason published
        ground.pose_on = False
        st = ground.wait(
            lambda: (s := ground.state.get()) and s.mode == "failsafe" and s,
            5,
            "failsafe on a stale pose",
        )
        assert "pose_stale" in st.flags
        causes = [e["cause"] for item in ground.states.drain() for e in (item.msg.events or [])]
        assert "pose_stale" in causes
        ground.wait(lambda: fc.last_rc().pitch == 1500 and fc.last_rc().roll == 1500, 5, "level")

        # the pose back: position hold where the vehicle is
        ground.pose_on = True
        ground.wait(
            lambda: (s := ground.state.get()) and s.mode == "position_hold", 5, "pose_restored"
        )
        # a ground joystick: centred sticks change nothing, a roll deflection takes over
        ground.sticks = {"roll": 1500, "pitch": 1500, "yaw": 1500, "throttle": 1400}
        time.sleep(0.3)
        assert ground.state.get().mode == "position_hold"
        ground.sticks = {"roll": 1700, "pitch": 1500, "yaw": 1500, "throttle": 1400}
        ground.wait(lambda: fc.last_rc().roll == 1700, 5, "the pilot's roll passed through")
        ground.wait(lambda: ground.state.get().mode == "manual", 5, "manual in control/state")
        # One black-box row per control loop: on a busy host the loop runs slower than its
        # rate, so the rows checked below are counted in loops, not in seconds.
        ground.wait(
            lambda: (s := ground.status.get()) and s.counters["loops"] > 150,
            30,
            "150 control loops",
        )
    finally:
        out = stop(proc, signal.SIGTERM)
        ground.close()
    assert proc.returncode == 0, out
    rc = fc.last_rc()
    assert rc.aux[0] == 1000 and rc.throttle == 1000, rc  # the disarmed frame came last
    assert not fc.armed
    assert "mode position_hold -> failsafe (pose_stale)" in out
    assert "mode failsafe -> position_hold (pose_restored)" in out
    assert "mode position_hold -> manual (stick_override)" in out
    fc.close()
    logs = sorted((tmp_path / "bb").glob("*.csv"))
    log = read_log(logs[-1])
    assert log.torn_lines == 0 and len(log.rows) > 100
    modes = {r["mode"] for r in log.rows}
    assert {"position_hold", "failsafe"} <= modes


@pytest.mark.slow
def test_black_box_survives_sigkill(tmp_path):
    port = free_port()
    proc = start(write_config(tmp_path, port), "sim", "--quiet")
    try:
        deadline = time.monotonic() + 20
        rows = 0
        while time.monotonic() < deadline and rows < 150:
            time.sleep(0.2)
            logs = sorted((tmp_path / "bb").glob("*.csv"))
            rows = len(read_log(logs[-1]).rows) if logs else 0
    finally:
        stop(proc, signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    log = read_log(sorted((tmp_path / "bb").glob("*.csv"))[-1])
    assert len(log.rows) >= 150 and log.torn_lines <= 1
    t = [int(r["t_ns"]) for r in log.rows]
    assert t == sorted(t)


@pytest.mark.slow
def test_lost_fc_link_is_retried_and_resumes_in_position_hold(tmp_path):
    fc = SimFlightController(rx_loss_s=RX_LOSS_S)
    link = str(tmp_path / "fc-tty")
    fc.serve_pty(link)
    port = free_port()
    proc = start(write_config(tmp_path, port), f"serial://{link}")
    ground = Ground(port)
    try:
        ground.wait(lambda: (s := ground.state.get()) and fresh_pose(s), 20, "a pose")
        ground.put("control/arm", {"arm": True})
        ground.wait(lambda: fc.armed, 15, lambda: f"arming ({fc.state()})")
        ground.wait(lambda: (s := ground.status.get()) and s.fc_armed, 5, "fc_armed in status")
        ground.put(
            "control/trajectory",
            {
                "kind": "circle",
                "center_ned_m": [-1.0, 0, -1.5],
                "size_m": 1.0,
                "period_s": 8.0,
                "swing_free": True,
            },
        )
        ground.put("control/mode", {"mode": "swing_free_trajectory"})
        ground.wait(
            lambda: (s := ground.state.get()) and s.mode == "swing_free_trajectory",
            5,
            "trajectory",
        )
        fc.close_pty()  # the USB cable is pulled
        ground.wait(
            lambda: (s := ground.status.get()) and s.link_state != "up",
            15,
            "link down in status",
        )
        ground.wait(lambda: not fc.armed, 5, "the FC's own failsafe to disarm it")
        fc.serve_pty(link)  # and plugged back in
        ground.wait(lambda: (s := ground.state.get()) and s.mode == "position_hold", 10, "resume")
        # the FC dropped out of the sky meanwhile: loadcam follows it and will not re-arm
        ground.wait(lambda: not ground.state.get().armed, 5, "loadcam to follow the disarm")
        causes = [e["cause"] for item in ground.states.drain() for e in (item.msg.events or [])]
        assert "link_restored" in causes and "fc_disarmed" in causes
        time.sleep(0.5)
        assert not fc.armed and fc.last_rc().aux[0] == 1000
    finally:
        out = stop(proc)
        ground.close()
        fc.close()
    assert proc.returncode == 0, out
    assert "FC link lost" in out


@pytest.mark.slow
def test_loop_paces_to_the_fc_serial_task(tmp_path):
    # An FC whose serial task answers 40 commands/s (Betaflight answers one MSP command per
    # run): each loop cycle needs two (SET_RAW_RC, ATTITUDE), so 100 Hz cannot be had. The
    # loop must say it is paced by the link in its status, not silently overrun.
    port = free_port()
    fc = SimFlightController(rx_loss_s=RX_LOSS_S, failsafe_delay_s=5.0, msp_rate_hz=40.0)
    fc_port = fc.serve_tcp("127.0.0.1", free_port())
    proc = start(write_config(tmp_path, port, rate_hz=100.0), f"tcp://127.0.0.1:{fc_port}")
    ground = Ground(port)
    try:
        status = ground.wait(
            lambda: (s := ground.status.get()) and s.paced_by_link and s,
            30.0,
            lambda: f"a paced status; last {ground.status.get()}",
        )
        assert status.rate_hz_configured == 100.0
        assert status.rate_hz < 25.0  # <= 20 cycles/s delivered, with a margin
        assert "paced to" in status.paced_by_link
    finally:
        ground.close()
        out = stop(proc)
        fc.close()
    assert "loop paced to" in out
