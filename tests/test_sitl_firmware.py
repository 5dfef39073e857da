"""Against the real Betaflight firmware: its SITL build, started in a scratch folder with
loadcam's generated configuration (loadcam/sim/sitl.py).

Run when ``LOADCAM_BETAFLIGHT_SITL`` names a ``betaflight_SITL.elf`` you built; skipped
otherwise (CI has no firmware; the simulated FC's tests cover the same rules there). The
SITL's ports are fixed (TCP 5761, UDP 9002-9004): these tests run one at a time, never
in parallel with another SITL on the host.

    LOADCAM_BETAFLIGHT_SITL=/path/to/betaflight_SITL.elf pytest -m sitl -v -s

Timings are printed (``-s``) for the record, never asserted (the host is shared).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import free_port

from loadcam.config import load_config
from loadcam.msp import MspClient, RcCommand
from loadcam.msp.firmware import arming_flag_table
from loadcam.sim import physics as ph
from loadcam.sim import sitl
from loadcam.sim.bridge import start_bridge
from loadcam.sim.quadx import QuadX, _rotation, r_from_euler
from loadcam.sim.world import params_from_config

BINARY = os.environ.get(sitl.ENV_VAR, "")
pytestmark = [
    pytest.mark.sitl,
    pytest.mark.skipif(
        not (BINARY and os.access(BINARY, os.X_OK)),
        reason=f"{sitl.ENV_VAR} does not name a Betaflight SITL binary (build it yourself)",
    ),
]
URL = f"tcp://127.0.0.1:{sitl.MSP_PORT}"
# Flags expected on the way to arming, each with its cause (docs/fc-setup.md).
EXPLAINED = {
    "RXLOSS": "no valid RC yet",
    "ANGLE": "no FDM yet: accelerometer never updated",
    "BOOTGRACE": "pwr_on_arm_grace after boot",
    "NOT_DISARMED": "arm switch already high when RC appeared",
    "ARM_SWITCH": "arm switch on while arming was blocked",
}


@pytest.fixture
def firmware(tmp_path: Path) -> Iterator[sitl.BetaflightSitl]:
    cfg = load_config(None)
    fc = sitl.BetaflightSitl(Path(BINARY), cfg, tmp_path / "sitl")
    fc.start()
    yield fc
    fc.close()


@pytest.fixture
def flying(firmware: sitl.BetaflightSitl) -> Iterator[sitl.BetaflightSitl]:
    """The firmware with its bridge process flying the rigid body (standing landed, the
    load on the ground) in real time: FDM at sim.physics_hz, motor outputs read back."""
    bridge = start_bridge(firmware)
    bridge.go(time.monotonic_ns())
    yield firmware
    stats = bridge.stop()
    print(
        "bridge:",
        {k: stats.get(k) for k in ("scheduling", "fdm_hz", "fdm_hz_min_1s", "max_fdm_gap_s")},
    )


def _ready(c: MspClient, timeout_s: float = 30.0) -> list[str]:
    """Stream disarmed RC until nothing blocks arming; the flags seen on the way."""
    seen: set[str] = set()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        c.set_raw_rc(RcCommand(throttle=1000, aux=(1000,)))
        names = c.status().arming_disable_names or []
        seen |= set(names)
        if not names:
            return sorted(seen)
        time.sleep(0.02)
    raise AssertionError(f"still blocked after {timeout_s} s: {names}")


def test_fc_info_reads_the_firmware(flying: sitl.BetaflightSitl) -> None:
    time.sleep(0.5)
    for extra in ([], ["--json"]):
        out = subprocess.run(
            [sys.executable, "-m", "loadcam", "fc-info", "--fc", URL, "--timeout", "3", *extra],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert out.returncode == 0, out.stderr
        assert "Traceback" not in out.stderr
    info = json.loads(out.stdout)
    assert info["variant"] == "BTFL" and info["api_version"] == "1.49"
    table = arming_flag_table((1, 49), 30)
    assert all(n in table for n in info["arming_disable_flags"]), info  # no BIT<n>
    assert info["problems"] == []
    print("fc-info:", info["fc_version"], info["arming_disable_flags"])


def test_doctor_passes_the_generated_configuration(flying: sitl.BetaflightSitl) -> None:
    from loadcam.doctor import check_fc

    with MspClient(URL, timeout_s=0.3) as c:
        _ready(c)
    checks = {ch.name: ch for ch in check_fc(URL, flying.cfg, timeout_s=1.0)}
    for name in ("receiver mode", "angle mode", "angle_limit", "rates", "msp rate"):
        assert checks[name].level == "OK", checks[name].line()


def test_arming_through_loadcam_control(flying: sitl.BetaflightSitl, tmp_path: Path) -> None:
    from loadcam.bus.session import Bus, open_session
    from loadcam.config import BusConfig

    port = free_port()
    cfg_path = tmp_path / "vehicle.yaml"
    cfg_path.write_text(
        yaml.safe_dump(
            {
                "vehicle": {"id": "sitltest"},
                "bus": {"listen": [f"tcp/127.0.0.1:{port}"], "connect": []},
                "control": {"manual_source": "bus", "pose_timeout_s": 1.0},
                "blackbox": {"dir": str(tmp_path / "bb")},
            }
        )
    )
    with MspClient(URL, timeout_s=0.3) as c:  # wait out BOOTGRACE before control takes the port
        while "BOOTGRACE" in (c.status().arming_disable_names or []):
            time.sleep(0.1)
    proc = subprocess.Popen(
        [sys.executable, "-m", "loadcam", "control", "--config", str(cfg_path), "--fc", URL],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )
    bus = Bus(open_session(BusConfig(), listen=[], connect=[f"tcp/127.0.0.1:{port}"]), "sitltest")
    status = bus.latest("status")
    try:
        deadline = time.monotonic() + 30
        flags: set[str] = set()
        while time.monotonic() < deadline:
            bus.publish("vehicle/pose", {"pos_ned_m": [0.0, 0.0, -0.15], "yaw_rad": 0.0})
            s = status.get()
            if s is not None and getattr(s, "process", "") == "control" and s.fc_arming_disabled:
                flags |= set(s.fc_arming_disabled)
            if s is not None and getattr(s, "process", "") == "control" and s.link_state == "up":
                break
            time.sleep(0.05)
        t_arm = time.monotonic()
        armed_at = None
        while time.monotonic() < t_arm + 10:
            bus.publish("vehicle/pose", {"pos_ned_m": [0.0, 0.0, -0.15], "yaw_rad": 0.0})
            bus.publish("control/arm", {"arm": True})
            if flying.state().armed:  # the firmware's own motor outputs went to idle
                armed_at = time.monotonic()
                break
            s = status.get()
            if s is not None and getattr(s, "process", "") == "control" and s.fc_arming_disabled:
                flags |= set(s.fc_arming_disabled)
            time.sleep(0.02)
        assert armed_at is not None, f"not armed; flags {flags}"
        assert flags <= set(EXPLAINED), f"unexplained flags {flags - set(EXPLAINED)}"
        print(f"armed {armed_at - t_arm:.2f} s after control/arm; flags on the way {sorted(flags)}")
        bus.publish("control/arm", {"arm": False})
        time.sleep(0.3)
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=15)
        bus.close()
    assert "Traceback" not in out.decode(errors="replace")


def test_rx_loss_failsafe_stages(flying: sitl.BetaflightSitl) -> None:
    fc = flying
    with MspClient(URL, timeout_s=0.3) as c:
        _ready(c)
        t0 = time.monotonic()
        while not fc.state().armed and time.monotonic() - t0 < 5:
            c.set_raw_rc(RcCommand(throttle=1000, aux=(2000,)))
            time.sleep(0.02)
        assert fc.state().armed
        for _ in range(25):  # armed, throttle up a little: motors above idle
            c.set_raw_rc(RcCommand(throttle=1300, aux=(2000,)))
            time.sleep(0.02)
        busy = max(fc.bridge.motors)
        t_last = time.monotonic()  # the last RC frame: from now on only reads
        events: dict[str, float] = {}
        while time.monotonic() - t_last < 4.0 and "disarmed" not in events:
            names = c.status().arming_disable_names or []
            now = time.monotonic() - t_last
            if "RXLOSS" in names:
                events.setdefault("RXLOSS", now)
            if max(fc.bridge.motors) < busy - 0.05 and fc.state().armed:
                events.setdefault("stage 1 (motors to idle)", now)
            if not fc.state().armed:
                events.setdefault("disarmed", now)
            time.sleep(0.01)
    print("after the last RC frame:", {k: round(v, 3) for k, v in events.items()})
    assert list(events) == ["RXLOSS", "stage 1 (motors to idle)", "disarmed"], events


def _feed(
    link: sitl.FdmLink, quad: QuadX, rates: tuple[float, float, float], seconds: float
) -> None:
    """Feed FDM of a rigid body at rest turning at ``rates`` (body FRD rad/s) for
    ``seconds``: gyro and accelerometer consistent, rotated by the real time between
    packets (the firmware integrates the gyro over its own clock, which is the host's)."""
    state = ph.landed_state(params_from_config(load_config(None)), (0.0, 0.0))
    w = np.asarray(rates, dtype=float)
    t_end = time.monotonic() + seconds
    last = time.monotonic()
    while last < t_end:
        time.sleep(0.002)
        now = time.monotonic()
        quad.w = w
        quad.r = quad.r @ _rotation(w, now - last)
        last = now
        quad.specific_force_body = quad.r.T @ np.array([0.0, 0.0, -9.80665])
        link.read_motors()
        link.send_fdm(quad, state)


def _agree(c: MspClient, quad: object) -> tuple[float, float, float]:
    """MSP_ATTITUDE in loadcam's convention minus the fed attitude, degrees."""
    got = c.attitude_loadcam()
    r, p, y = quad.attitude  # type: ignore[attr-defined]
    dyaw = math.remainder(got.yaw - y, 2 * math.pi)
    return (math.degrees(got.roll - r), math.degrees(got.pitch - p), math.degrees(dyaw))


def test_attitude_signs_for_fed_states(firmware: sitl.BetaflightSitl) -> None:
    d = math.radians
    q = QuadX(sitl.quad_params(firmware.cfg))
    q.r = r_from_euler(0.0, 0.0, 0.0)
    link = sitl.FdmLink()
    with MspClient(URL, timeout_s=0.3) as c, contextlib.closing(link):
        _feed(link, q, (0.0, 0.0, 0.0), 1.0)
        _feed(link, q, (0.0, -d(20.0), 0.0), 0.5)  # nose down ~10°
        _feed(link, q, (0.0, 0.0, 0.0), 0.3)
        msg = c.attitude()
        print("nose down:", msg, "fed", [round(math.degrees(a), 1) for a in q.attitude])
        assert msg.pitch_decideg > 50  # MSP: nose down is positive
        assert max(abs(e) for e in _agree(c, q)) < 3.0  # loadcam: nose up positive
        _feed(link, q, (d(20.0), 0.0, 0.0), 0.5)  # roll right ~10°
        _feed(link, q, (0.0, 0.0, 0.0), 0.3)
        msg = c.attitude()
        print("then roll right:", msg, "fed", [round(math.degrees(a), 1) for a in q.attitude])
        assert msg.roll_decideg > 50 and max(abs(e) for e in _agree(c, q)) < 3.0
        _feed(link, q, (0.0, 0.0, d(45.0)), 1.0)  # yaw right (FRD r +) ~45°
        _feed(link, q, (0.0, 0.0, 0.0), 0.3)
        msg = c.attitude()
        print("then yaw right:", msg, "fed", [round(math.degrees(a), 1) for a in q.attitude])
        assert 20 < msg.heading_deg < 90 and max(abs(e) for e in _agree(c, q)) < 3.0


def test_closed_loop_step_flight(tmp_path: Path) -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "loadcam",
            "sim",
            "--fc",
            f"betaflight-sitl:{BINARY}",
            "--scenario",
            "step",
            "--no-plots",
            "--out",
            str(tmp_path / "out"),
            "--report-json",
            str(tmp_path / "report.json"),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    print(out.stdout)
    assert out.returncode == 0, out.stderr[-2000:]
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["fc"].startswith("betaflight-sitl: BTFL")
    meta = json.loads((tmp_path / "out" / "step" / "scenario.json").read_text())
    assert meta["fc"]["kind"] == "betaflight-sitl" and meta["sitl"]["motor_packets"] > 1000
    bridge = meta["sitl"]  # the bridge process: one FDM packet per physics step, none torn
    assert bridge["fdm_sent"] == bridge["steps"] and bridge["ring_torn"] == 0
    assert meta["counters"]["source_states"] > 0
    truth = np.genfromtxt(tmp_path / "out" / "step" / "truth.csv", delimiter=",", names=True)
    assert float(np.max(-truth["qd"])) > 1.0  # took off on the firmware's motor outputs
    assert np.any(truth["armed"] == 1)
    status = meta.get("control_status") or {}
    print(
        "controller:",
        {k: status.get(k) for k in ("fps", "rate_hz", "paced_by_link", "overruns")},
        "max RC gap ms:",
        (status.get("counters") or {}).get("max_rc_gap_ms"),
        "RC gaps > 100 ms:",
        (status.get("counters") or {}).get("rc_gaps_over_100ms", 0),
    )


def test_angle_mode_step_response_of_the_generated_profile(tmp_path: Path) -> None:
    """The quad450 profile flies the default airframe well damped (loadcam/sim/sitl.py has
    the measured figures): a 10° roll step and back, the vehicle on a stand."""
    from loadcam.sim import attitude

    cfg = load_config(None)
    plan = [attitude.StepSegment("roll", 10.0), attitude.StepSegment("roll", 0.0)]
    fits, info = attitude.run_firmware(cfg, Path(BINARY), tmp_path / "sitl", plan)
    print(attitude.table({"betaflight-sitl": fits}))
    assert len(fits) == 2
    for f in fits:
        assert f.gain is not None and abs(f.gain - 1.0) < 0.05  # full stick = angle_limit
        assert f.overshoot is not None and f.overshoot < 0.15
        assert f.fit_zeta > 0.5
    assert info["bridge"]["fdm_sent"] == info["bridge"]["steps"]


def test_a_restarted_firmware_flies_on_with_the_same_bridge(flying: sitl.BetaflightSitl) -> None:
    """The preflight's way out of a stuck boot grace flag (docs/fc-setup.md §8): the
    firmware process starts again, the bridge learns its pid and keeps feeding it."""
    old = flying.proc.pid if flying.proc else 0
    flying.restart("test")
    assert flying.proc is not None and flying.proc.pid != old
    assert flying.bridge.firmware_pid == flying.proc.pid
    info = flying.preflight(flying.cfg, timeout_s=30.0)
    assert info["restarts"] == ["test"] and set(info["flags_while_booting"]) <= set(EXPLAINED)
    with MspClient(URL, timeout_s=0.3) as c:
        assert _ready(c) is not None  # RC in, nothing blocks arming
