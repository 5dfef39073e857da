"""Fault handling of the on-board processes, as real processes on real links.

``loadcam control`` runs against the simulated flight controller over MSP on TCP loopback,
with a pose source and a ground station on a real Zenoh session (this test); ``loadcam
track`` (when it publishes on the bus) runs on the synthetic ``sim`` camera. Faults:

* the tracker killed mid-flight (SIGKILL) → the controller marks the load stream stale and
  drops the swing term within 3 frame periods of the last load (plus two control periods
  and 10 ms transport: ``OFF_ALLOWANCE_S``), keeps the mode, the arm state and the setpoint
  (holds position), and uses the load again when the tracker restarts;
* the FC link lost (the simulated FC resets the TCP connection) → the controller reports
  it, reconnects and resumes only in position hold (not in the automatic mode it was in);
* a flood of malformed and valid-but-hostile ``control/mode`` messages → every one is
  rejected and counted by reason, the loop keeps running and nothing changes.

Timings are read from the controller's own black box and messages (CLOCK_MONOTONIC stamps of
its loop), not from how long the test took.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml
import zenoh
from conftest import free_port

from loadcam.bus.session import Bus, open_session
from loadcam.config import BusConfig, ControlConfig
from loadcam.schema import to_dict
from loadcam.sim.fc import SimFlightController

VID = "faults"
HERE = [0.0, 0.0, -1.5]
FPS = 30.0
pytestmark = pytest.mark.slow


def _spawn(argv: list[str], log: Path) -> subprocess.Popen[bytes]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    with log.open("ab") as out:
        return subprocess.Popen(
            [sys.executable, "-m", "loadcam", *argv],
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
        )


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def _wait(cond: Callable[[], Any], timeout_s: float, what: str) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = cond()
        if got:
            return got
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


@dataclass
class Flight:
    tmp: Path
    cfg: Path
    fc: SimFlightController
    control: subprocess.Popen[bytes]
    bus: Bus
    port: int

    statuses: dict[str, dict[str, Any]]
    state_slot: Any

    def state(self) -> dict[str, Any]:
        m = self.state_slot.get()
        return {} if m is None else to_dict(m)

    def status_of(self, process: str) -> dict[str, Any]:
        return self.statuses.get(process) or {}

    def log(self, name: str) -> str:
        p = self.tmp / f"{name}.log"
        return p.read_text(errors="replace") if p.exists() else ""


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flight]:
    tmp = tmp_path_factory.mktemp("faults")
    port = free_port()
    # Margins for a busy 2-core host (see test_control_process): an RX gap of 0.15 s at the
    # arm frame would refuse the arm and latch the switch; 3 x 3 MSP timeouts of 0.1 s would
    # call the link lost (and resume in position hold) in the middle of another test.
    fc = SimFlightController(rx_loss_s=0.5)
    fc_port = fc.serve_tcp("127.0.0.1", 0)
    cfg = tmp / "vehicle.yaml"
    cfg.write_text(
        yaml.safe_dump(
            {
                "vehicle": {"id": VID},
                "camera": {"fps": FPS},
                "bus": {"listen": [f"tcp/127.0.0.1:{port}"], "connect": [], "status_hz": 10.0},
                # A pose older than 0.2 s (the default) fails the controller safe; on a
                # busy 2-core host the pose stream can stall that long with nothing wrong.
                "control": {"manual_source": "bus", "pose_timeout_s": 1.0},
                "blackbox": {"dir": str(tmp / "bb"), "flush_s": 0.1},
                "fc": {"timeout_s": 0.3},
                # the vision path alone: no camera-free fallback (loadcam.estimate), so a
                # dead tracker turns the swing term off at once (tests/test_estimate_*.py
                # cover the fallback)
                "estimate": {"physics": False},
            }
        )
    )
    control = _spawn(
        ["control", "--config", str(cfg), "--fc", f"tcp://127.0.0.1:{fc_port}"], tmp / "control.log"
    )
    bus = Bus(open_session(BusConfig(), listen=[], connect=[f"tcp/127.0.0.1:{port}"]), VID)
    statuses: dict[str, dict[str, Any]] = {}
    status_q = bus.queue("status", maxsize=1024)
    stop = threading.Event()

    def background() -> None:
        next_pose = time.monotonic()
        while not stop.is_set():
            for item in status_q.drain():
                if item.msg is not None:
                    statuses[item.msg.process] = to_dict(item.msg)
            if time.monotonic() >= next_pose:
                bus.publish(
                    "vehicle/pose", {"pos_ned_m": HERE, "vel_ned_m_s": [0, 0, 0], "yaw_rad": 0.0}
                )
                next_pose += 0.02
            time.sleep(0.005)

    thread = threading.Thread(target=background, daemon=True)
    thread.start()
    f = Flight(tmp, cfg, fc, control, bus, port, statuses, bus.latest("control/state"))
    try:
        # a state with the pose the test publishes: the route to the controller is up (an arm
        # sent before it is lost, or refused without a pose, and never sent again)
        _wait(
            lambda: (
                (s := f.state()) and s.get("pose_ned_m") and "pose_stale" not in s.get("flags", ())
            ),
            30,
            f"control/state with a pose ({f.log('control')[-300:]})",
        )
        bus.publish("control/mode", {"mode": "position_hold"})
        bus.publish("control/arm", {"arm": True})
        _wait(lambda: fc.armed, 10, "the simulated FC to arm")
        bus.publish("control/mode", {"mode": "swing_free_loiter"})
        _wait(lambda: f.state().get("mode") == "swing_free_loiter", 5, "swing_free_loiter")
        yield f
    finally:
        stop.set()
        thread.join(timeout=2)
        _stop(control)
        bus.close()
        fc.close()


def _blackbox_rows(flight: Flight) -> list[dict[str, str]]:
    from loadcam.control.blackbox import read_log

    logs = sorted((flight.tmp / "bb").glob("*.csv"))
    assert logs, "no black box written"
    return list(read_log(logs[-1]).rows)


# --------------------------------------------------------------------------- flood


MALFORMED: list[bytes] = [
    b"",
    b"{",
    b"not json",
    b"[1, 2, 3]",
    b'"a string"',
    b"null",
    b'{"schema": 2, "t_ns": 1, "mode": "manual"}',
    b'{"schema": 1, "mode": "manual"}',
    b'{"schema": 1, "t_ns": "soon", "mode": "manual"}',
    b'{"schema": 1, "t_ns": 1}',
    b'{"schema": 1, "t_ns": 1, "mode": NaN}',
    b"\xff\xfe\x00garbage",
    b"{" * 5000,
]
HOSTILE: list[dict[str, Any]] = [
    {"mode": "takeoff"},
    {"mode": "failsafe"},
    {"mode": 42},
    {"mode": None},
    {"mode": ["manual"]},
    {"mode": "MANUAL"},
    {"mode": "x" * 10_000},
]


def _flood_counts(status: dict[str, Any]) -> tuple[int, int, int]:
    """(decode rejections, queue_full, unknown_mode) from a controller status message."""
    counters = status.get("counters", {})
    dropped = dict(counters.get("bus", {}).get("dropped", {}))
    queue_full = int(dropped.pop("queue_full", 0))
    return sum(int(v) for v in dropped.values()), queue_full, int(counters.get("unknown_mode", 0))


def test_flood_of_bad_mode_messages_is_counted_and_changes_nothing(flight: Flight) -> None:
    status0 = _wait(lambda: flight.status_of("control"), 10, "controller status")
    time.sleep(0.3)
    status0 = flight.status_of("control")
    decode0, full0, mode0 = _flood_counts(status0)
    loops0 = status0["counters"]["loops"]
    key = f"loadcam/{VID}/control/mode"
    pub = flight.bus.session.declare_publisher(
        key, congestion_control=zenoh.CongestionControl.BLOCK
    )
    n_bad = n_hostile = 0
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end and n_bad + n_hostile < 10_000:
        for payload in MALFORMED:
            pub.put(payload)
            n_bad += 1
        for fields in HOSTILE:
            pub.put(json.dumps({"schema": 1, "t_ns": time.monotonic_ns(), **fields}))
            n_hostile += 1
    pub.undeclare()

    def settled() -> tuple[int, int, int] | None:
        d, f, m = _flood_counts(flight.status_of("control"))
        return (d, f, m) if (d - decode0) + (f - full0) + (m - mode0) >= n_bad + n_hostile else None

    deadline = time.monotonic() + 20
    while settled() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    decode1, full1, mode1 = _flood_counts(flight.status_of("control"))
    counters = flight.status_of("control").get("counters", {})
    why = f"sent {n_bad} malformed + {n_hostile} hostile; controller counters {counters}"
    # Every message is rejected exactly once, at decode (malformed, wrong field kinds) or by
    # the controller's mode parser (an unknown mode name) or, when its queue is full, there.
    assert (decode1 - decode0) + (full1 - full0) + (mode1 - mode0) == n_bad + n_hostile, why
    assert decode1 - decode0 >= n_bad, why
    status1 = flight.status_of("control")
    assert status1["counters"]["loops"] > loops0
    assert flight.control.poll() is None
    state = flight.state()
    assert state["mode"] == "swing_free_loiter" and state["armed"] is True
    assert flight.fc.armed


# --------------------------------------------------------------------------- tracker killed


def _held_point(state: dict[str, Any]) -> list[float]:
    """The position held: the published setpoint minus the swing-damping offset."""
    sp, off = state["setpoint_ned_m"], state["swing_offset_m"]
    return [sp[0] - off[0], sp[1] - off[1], sp[2]]


def _tracker(flight: Flight) -> subprocess.Popen[bytes]:
    return _spawn(
        ["track", "--config", str(flight.cfg), "--source", "sim"],
        flight.tmp / "track.log",
    )


# The swing term must be off by the first control loop after 3 frame periods of the last
# load message (issue 7). Allowance on top, on the controller's own clock: one control
# period because the black-box row that shows a new load is stamped by the loop that took
# it (up to a period after it arrived), one because the decision is made by the first loop
# after the deadline (up to a period late), and 10 ms of loopback transport for when the
# reference is the tracker's own publish stamp (the last message may repeat the previous
# load vector, so its row shows no change). A stalled loop is no excuse: the first loop at
# or after the deadline must already carry the flags.
CONTROL_PERIOD_S = 1.0 / ControlConfig().rate_hz
OFF_ALLOWANCE_S = 2 * CONTROL_PERIOD_S + 0.010


def test_tracker_killed_drops_swing_term_and_holds_position(flight: Flight) -> None:
    loads = flight.bus.latest("load")
    load_q = flight.bus.queue("load", maxsize=4096)
    track = _tracker(flight)
    try:
        _wait(loads.get, 20, "a load message from loadcam track")
        try:
            # A fresh load and the swing estimate from it (the filter needs a few loads
            # after the first before it gives one).
            before = _wait(
                lambda: (
                    (s := flight.state())
                    and "load_stale" not in s.get("flags", ["load_stale"])
                    and s.get("swing") is not None
                    and s
                ),
                20,
                "a fresh load and a swing estimate",
            )
        except AssertionError as exc:
            raise AssertionError(
                f"{exc}; controller flags {flight.state().get('flags')}, last load "
                f"{loads.get()!r:.300}, track log: {flight.log('track')[-400:]}"
            ) from None
        held = _held_point(before)
        assert before["swing"] is not None
        load_q.drain()
        track.send_signal(signal.SIGKILL)
        track.wait(timeout=5)
        t_kill = time.monotonic_ns()
        # A state stamped well after the kill (the latest one may still be from before it,
        # when a passing estimator gap can show swing_off with the stream alive); the
        # deadline itself is checked on the black box below.
        settled_ns = t_kill + int(1e9)
        after = _wait(
            lambda: (
                (s := flight.state())
                and int(s.get("t_ns", 0)) >= settled_ns
                and "swing_off" in s.get("flags", [])
                and s
            ),
            15,
            "swing_off",
        )
        assert after["mode"] == "swing_free_loiter" and after["armed"] is True
        assert _held_point(after) == pytest.approx(held, abs=1e-9)  # the point held is unchanged
        assert after["swing"] is None and after["swing_offset_m"] is not None
        assert "load_stream_stale" in after["flags"]  # its own reason: the tracker is gone
        assert flight.fc.armed and not flight.fc.failsafe
        last_sent = max(
            (int(m.t_ns) for m in (i.msg for i in load_q.drain()) if m is not None),
            default=0,
        )
        # From the black box (one row per control loop): the last row with a new load.
        time.sleep(0.5)
        rows = [r for r in _blackbox_rows(flight) if int(r["t_ns"]) <= t_kill + int(2e9)]
        last_new = None
        prev = None
        for r in rows:
            if int(r["t_ns"]) > t_kill:
                break
            load = (r.get("load_n"), r.get("load_e"), r.get("load_d"))
            if load != prev:
                last_new = int(r["t_ns"])
            prev = load
        assert last_new is not None
        ref = max(last_new, last_sent)
        stale = next(
            int(r["t_ns"]) for r in rows if int(r["t_ns"]) > ref and "load_stale" in r["flags"]
        )
        off = next(
            int(r["t_ns"]) for r in rows if int(r["t_ns"]) > ref and "swing_off" in r["flags"]
        )
        print(
            f"load_stale {(stale - ref) * 1e-6:.1f} ms, swing_off {(off - ref) * 1e-6:.1f} ms "
            f"after the last load (3 frames = {3e3 / FPS:.0f} ms, allowed "
            f"{(3 / FPS + OFF_ALLOWANCE_S) * 1e3:.0f} ms; reference "
            f"{'black-box row' if ref == last_new else 'tracker stamp'})"
        )

        def first_row_after(deadline_ns: int) -> dict[str, str]:
            return next(r for r in rows if int(r["t_ns"]) >= deadline_ns)

        # Just after the last load the estimate is still in use (the term is not cut early).
        early = [r for r in rows if ref < int(r["t_ns"]) < ref + int(1 / FPS * 1e9)]
        assert early and all("swing_off" not in r["flags"] for r in early)
        # The swing term goes at once once the stream is stale: no bridging of a dead tracker.
        row = first_row_after(ref + int((3 / FPS + OFF_ALLOWANCE_S) * 1e9))
        assert {"load_stale", "load_stream_stale", "swing_off"} <= set(row["flags"].split("|")), (
            (off - ref) / 1e9,
            row["flags"],
        )
        # The tracker restarts: the controller uses its load again, with no manual step.
        track = _tracker(flight)
        _wait(
            lambda: (
                (s := flight.state()) and "load_stale" not in s["flags"] and s["swing"] is not None
            ),
            20,
            "the swing estimate back after the tracker restart",
        )
        back = flight.state()
        assert back["mode"] == "swing_free_loiter" and back["armed"] is True
        assert "load_stream_stale" not in back["flags"]
        assert _held_point(back) == pytest.approx(held, abs=1e-9)
    finally:
        _stop(track)


# --------------------------------------------------------------------------- FC link lost


def test_fc_link_lost_is_reported_and_resumes_in_position_hold(flight: Flight) -> None:
    flight.bus.publish("control/mode", {"mode": "swing_free_loiter"})
    _wait(lambda: flight.state().get("mode") == "swing_free_loiter", 5, "swing_free_loiter")
    states = flight.bus.queue("control/state", maxsize=4096)
    # Every status from here on, not only the latest (a stalled poll would miss the one that
    # said so); and the link kept down until one did: a single drop can be over (reconnected
    # after the 0.1 s backoff) before the next status is due, on a slow loop in particular.
    status_q = flight.bus.queue("status", maxsize=4096)
    statuses: list[dict[str, Any]] = []

    def down_status() -> dict[str, Any] | None:
        statuses.extend(to_dict(i.msg) for i in status_q.drain() if i.msg is not None)
        return next(
            (
                m
                for m in statuses
                if m.get("process") == "control" and m.get("state") == "fc_link_down"
            ),
            None,
        )

    deadline = time.monotonic() + 10
    down = None
    while down is None and time.monotonic() < deadline:
        flight.fc.drop_clients()  # the link is cut (again, if the controller got back in)
        time.sleep(0.02)
        down = down_status()
    assert down is not None, (
        "timed out after 10 s waiting for the controller to report the FC link down"
    )
    assert down["last_error"].startswith("MSP")
    restored = _wait(
        lambda: (s := flight.state()) and s.get("last_event", "").endswith("(link_restored)") and s,
        10,
        "the link restored",
    )
    assert restored["mode"] == "position_hold"  # not straight back into swing_free_loiter
    seen = [to_dict(item.msg) for item in states.drain() if item.msg is not None]
    assert any("link_down" in m["flags"] for m in seen)
    _wait(lambda: flight.status_of("control").get("state") == "running", 5, "status running again")
    assert flight.control.poll() is None


# --------------------------------------------------------------------------- tracker flood


# For config/detect an empty section ({"schema": 1, "t_ns": 1}) is a valid no-op update.
DETECT_MALFORMED = [m for m in MALFORMED if m != b'{"schema": 1, "t_ns": 1}']
DETECT_HOSTILE: list[dict[str, Any]] = [
    {"hsv_lo": [0, 300, 0]},
    {"hsv_hi": [179, 255]},
    {"min_area_px": -1},
    {"min_area_px": 10**12},
    {"kernel_px": 1_000_000},
    {"evil_key": True},
    {"roi_scale": "big"},
    {"hsv_lo": "0,0,0"},
    {"min_circularity": 7.5},
    {"max_area_px": 5, "min_area_px": 50},
]


def _track_counts(status: dict[str, Any]) -> tuple[int, int, int, int]:
    """(bus drops incl. queue_full, config_rejected, config_applied, frames)."""
    c = status.get("counters", {})
    dropped = sum(int(v) for v in c.get("bus", {}).get("dropped", {}).values())
    return (
        dropped,
        int(c.get("config_rejected", 0)),
        int(c.get("config_applied", 0)),
        int(c.get("frames", 0)),
    )


def test_flood_of_bad_detect_config_is_counted_and_tracker_keeps_going(flight: Flight) -> None:
    loads = flight.bus.latest("load")
    track = _tracker(flight)
    try:
        _wait(loads.get, 20, "a load message from loadcam track")
        _wait(lambda: flight.status_of("track").get("counters"), 10, "tracker status")
        before_cfg = [
            json.loads(r.ok.payload.to_string())
            for r in flight.bus.session.get(f"loadcam/{VID}/config/detect", timeout=3)
            if r.ok
        ]
        assert before_cfg, "the tracker's config/detect queryable did not answer"
        time.sleep(0.3)
        drop0, rej0, app0, frames0 = _track_counts(flight.status_of("track"))
        key = f"loadcam/{VID}/config/detect"
        pub = flight.bus.session.declare_publisher(
            key, congestion_control=zenoh.CongestionControl.BLOCK
        )
        n = 0
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end and n < 10_000:
            for payload in DETECT_MALFORMED:
                pub.put(payload)
                n += 1
            for fields in DETECT_HOSTILE:
                pub.put(json.dumps({"schema": 1, "t_ns": time.monotonic_ns(), **fields}))
                n += 1
        pub.undeclare()
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            drop1, rej1, app1, frames1 = _track_counts(flight.status_of("track"))
            if (drop1 - drop0) + (rej1 - rej0) >= n:
                break
            time.sleep(0.05)
        status = flight.status_of("track")
        why = f"sent {n}; tracker counters {status.get('counters')}"
        assert (drop1 - drop0) + (rej1 - rej0) == n, why
        assert app1 == app0, why  # nothing hostile was applied
        # The tracker kept processing frames through the flood and after it.
        _wait(
            lambda: _track_counts(flight.status_of("track"))[3] > frames1 + 10,
            10,
            "frames after the flood",
        )
        assert frames1 > frames0 and track.poll() is None
        after_cfg = [
            json.loads(r.ok.payload.to_string())
            for r in flight.bus.session.get(key, timeout=3)
            if r.ok
        ]
        strip = lambda m: {k: v for k, v in m.items() if k != "t_ns"}  # noqa: E731
        assert [strip(m) for m in after_cfg] == [strip(m) for m in before_cfg]
    finally:
        _stop(track)


# --------------------------------------------------------------------------- ground link lost

GROUND_CLIENT = """
import json, sys, time, zenoh
from loadcam.bus import security
conf = security.zenoh_config(json.loads(sys.argv[1]))
s = zenoh.open(conf)
got = []
sub = s.declare_subscriber(sys.argv[2], lambda x: got.append(1))
while True:
    print(len(got), flush=True)
    time.sleep(0.1)
"""


def test_ground_link_lost_changes_nothing_on_the_drone(flight: Flight, tmp_path: Path) -> None:
    from loadcam.bus import security
    from loadcam.config import Config, from_dict
    from loadcam.keys import generate

    keys = generate(tmp_path / "keys", VID)
    tls = free_port()
    gw_cfg = from_dict(
        Config,
        {
            "vehicle": {"id": VID},
            "bus": {"listen": [f"tcp/127.0.0.1:{flight.port}"]},
            "security": {"keys_dir": str(keys.dir), "ground_listen": f"tls/127.0.0.1:{tls}"},
        },
    )
    gateway = security.open_gateway(gw_cfg)
    ground: subprocess.Popen[str] | None = None
    try:
        flight.bus.publish("control/mode", {"mode": "swing_free_loiter"})
        _wait(lambda: flight.state().get("mode") == "swing_free_loiter", 5, "swing_free_loiter")
        data = security.ground_config(keys, connect=f"tls/127.0.0.1:{tls}")
        ground = subprocess.Popen(
            [sys.executable, "-c", GROUND_CLIENT, json.dumps(data), f"loadcam/{VID}/control/state"],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        assert ground.stdout is not None
        deadline = time.monotonic() + 20
        received = 0
        while received < 10 and time.monotonic() < deadline:
            line = ground.stdout.readline()
            received = int(line) if line.strip().isdigit() else received
        assert received >= 10, "the ground client got no control/state through the gateway"
        before = flight.state()
        events_before = before.get("last_event")
        ground.send_signal(signal.SIGKILL)  # the link dies without a goodbye (TCP reset)
        ground.wait(timeout=5)
        time.sleep(2.0)
        after = flight.state()
        assert after["mode"] == "swing_free_loiter" and after["armed"] is True
        assert after.get("last_event") == events_before
        assert _held_point(after) == pytest.approx(_held_point(before), abs=1e-9)
        assert "failsafe" not in after["mode"] and flight.fc.armed and not flight.fc.failsafe
        assert flight.control.poll() is None
    finally:
        if ground is not None and ground.poll() is None:
            ground.kill()
        gateway.close()
