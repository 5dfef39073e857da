"""The SITL bridge process (loadcam/sim/bridge.py) with its real parts and no firmware:
the test plays the firmware on the real UDP ports (it receives the FDM packets on 9003 and
sends motor outputs to 9002), the bridge runs as its own OS process, its states come back
through the shared-memory ring, and a World follows it publishing over real Zenoh.

The firmware's ports are fixed (one SITL per host); these tests point the bridge at free
ports instead, so they never meet a real SITL run on the same host. No wall-clock
assertions: rates are printed, counts compared.
"""

from __future__ import annotations

import dataclasses
import itertools
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from conftest import free_port

from loadcam.bus.session import Bus, open_session
from loadcam.config import Config
from loadcam.sim import bridge as br
from loadcam.sim import physics as ph
from loadcam.sim import sitl
from loadcam.sim.world import World


def _cfg(priority: int = 0) -> Config:
    cfg = Config()
    return dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, sitl_rt_priority=priority))


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def fdm_port() -> Iterator[socket.socket]:
    """Where the firmware would listen for FDM packets: a free UDP port bound here."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(5.0)
    yield s
    s.close()


@pytest.fixture
def stand_in() -> Iterator[subprocess.Popen[bytes]]:
    """A process standing in for the firmware (the bridge must stop it if we die)."""
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    yield p
    if p.poll() is None:
        p.kill()
    p.wait(timeout=10)


MOTOR_ADDR: dict[int, tuple[str, int]] = {}  # per FDM socket: where its bridge reads motors


def _bridge(tmp_path: Path, pid: int, fdm: socket.socket, priority: int = 0) -> br.Bridge:
    motor_port = _free_udp_port()
    b = br.Bridge(
        _cfg(priority),
        tmp_path / "sitl",
        firmware_pid=pid,
        ports=(motor_port, int(fdm.getsockname()[1])),
    )
    b.start()
    MOTOR_ADDR[id(fdm)] = ("127.0.0.1", motor_port)
    return b


def test_ring_keeps_order_skips_overwritten_and_rejects_torn(tmp_path: Path) -> None:
    ring = br.StateRing(tmp_path / "r", create=True, slots=64)
    reader = br.StateRing(tmp_path / "r", create=False, slots=64)
    rec = np.zeros(br.RECORD)
    for i in range(10):
        rec[br.F_T] = i * 0.002
        ring.write(rec)
    got = reader.read_new()
    assert [round(r[br.F_T] / 0.002) for r in got] == list(range(10))
    assert [int(r[br.F_SEQ]) for r in got] == list(range(10))
    assert reader.read_new() == []
    for i in range(10, 200):  # far more than the ring holds
        rec[br.F_T] = i * 0.002
        ring.write(rec)
    got = reader.read_new()
    assert reader.skipped == 200 - 10 - len(got) and len(got) == 64 - 16
    assert int(got[-1][br.F_SEQ]) == 199
    ring.write(rec)
    ring.slots[200 % 64][br.F_SEQ] = -1.0  # as if the writer were inside that slot
    assert reader.read_new() == [] and reader.torn == 1
    assert reader.newest() is None or int(reader.newest()[br.F_SEQ]) == 200  # type: ignore[index]
    with pytest.raises(ValueError, match="not a state ring"):
        br.StateRing(tmp_path / "r", create=False, slots=32)
    reader.close()
    ring.close()


def test_set_realtime_reports_a_refusal_instead_of_raising() -> None:
    assert sitl.set_realtime(0, 0).startswith("normal")
    got = sitl.set_realtime(0, 1000)  # out of range for SCHED_FIFO: refused by the kernel
    assert got.startswith("normal (SCHED_FIFO refused")


def test_bridge_process_flies_on_motor_packets_and_streams_fdm(
    tmp_path: Path, fdm_port: socket.socket, stand_in: subprocess.Popen[bytes]
) -> None:
    b = _bridge(tmp_path, stand_in.pid, fdm_port)
    try:
        assert b.ready["pid"] != stand_in.pid and b.proc is not None
        assert not b._ring_path.exists()  # mapped on both sides, the name already gone
        assert b.proc.pid == b.ready["pid"]
        b.go(time.monotonic_ns())
        packet, _ = fdm_port.recvfrom(256)  # the first FDM packet
        v = struct.unpack("<18d", packet)
        assert len(packet) == 144 and v[0] == sitl.FDM_TIMESTAMP_S
        assert v[4:7] == pytest.approx((0.0, 0.0, -9.80665), abs=1e-6)  # standing level
        motors = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        seen: list[br.SourceState] = []
        t_fdm = [v[0]]
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            packet, _ = fdm_port.recvfrom(256)
            t_fdm.append(struct.unpack("<18d", packet)[0])
            motors.sendto(struct.pack("<4f", 0.6, 0.6, 0.6, 0.6), MOTOR_ADDR[id(fdm_port)])
            motors.sendto(b"short", MOTOR_ADDR[id(fdm_port)])  # counted, not used
            seen += b.states()
            if seen and -seen[-1].state.vehicle_pos[2] > 0.5:
                break
        motors.close()
        assert seen, "no state came back through the ring"
        assert seen[-1].armed and seen[-1].motors == pytest.approx((0.6,) * 4)
        assert -seen[-1].state.vehicle_pos[2] > 0.5, "the motor outputs did not lift it"
        ts = [s.state.t_s for s in seen]
        assert all(b2 > a for a, b2 in itertools.pairwise(ts)), "states out of order"
        assert set(t_fdm) == {sitl.FDM_TIMESTAMP_S}  # the firmware clock stays at 1x
        stats = b.stop()
        print("bridge stats:", stats)
        assert stats["steps"] == stats["fdm_sent"] >= len(seen)
        assert stats["bad_motor_packets"] > 0 and stats["motor_packets"] > 0
        assert stats["scheduling"].startswith("normal") and stats["stopped_by"] == "stop command"
        assert stats["ring_torn"] == 0
    finally:
        b.close()
    assert b.proc is not None and b.proc.poll() == 0
    assert stand_in.poll() is None  # a normal stop leaves the firmware to its owner


def test_bridge_stops_the_firmware_when_the_simulator_goes_away(
    tmp_path: Path, fdm_port: socket.socket, stand_in: subprocess.Popen[bytes]
) -> None:
    b = _bridge(tmp_path, stand_in.pid, fdm_port)
    b.go(time.monotonic_ns())
    fdm_port.recvfrom(256)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    b.stop_with([child.pid])  # as the simulator hands it loadcam track and control
    assert b.proc is not None and b.proc.stdin is not None
    b.proc.stdin.close()  # what the kernel does when the simulator dies
    assert b.proc.wait(timeout=30) == 1
    assert stand_in.wait(timeout=30) is not None  # stopped by the bridge
    assert child.wait(timeout=30) is not None  # and the run's other processes
    b.stats = {}  # nothing left to stop
    b.close()


class _Recorder:
    """The world's publisher: what it would put on the bus, kept in memory."""

    def __init__(self, bus: Bus) -> None:
        self.bus = bus

    def publish(self, topic: str, fields: dict, *, t_ns: int | None = None) -> object:  # type: ignore[type-arg]
        return self.bus.publish(topic, fields, t_ns=t_ns)

    def put_raw(self, topic: str, payload: bytes, attachment: bytes | None = None) -> None:
        self.bus.put_raw(topic, payload, attachment)


def _close_all(motors: socket.socket, world: World, b: br.Bridge, ground: Bus, bus: Bus) -> dict:  # type: ignore[type-arg]
    """Tear a world-with-bridge test down in order; the bridge's stats."""
    motors.close()
    world.stop()
    stats = b.stop()
    b.close()
    ground.close()
    bus.close()
    return stats


def test_world_follows_the_bridge_and_publishes_its_states(
    tmp_path: Path, fdm_port: socket.socket, stand_in: subprocess.Popen[bytes]
) -> None:
    cfg = _cfg()
    ep = f"tcp/127.0.0.1:{free_port()}"
    bus = Bus(open_session(cfg.bus, listen=[ep], connect=[]), "bridge1")
    ground = Bus(
        open_session(cfg.bus, listen=[f"tcp/127.0.0.1:{free_port()}"], connect=[ep]), "bridge1"
    )
    pose = ground.latest("vehicle/pose")
    truth = ground.latest("sim/truth")
    b = _bridge(tmp_path, stand_in.pid, fdm_port)
    fc = sitl.BetaflightSitl(Path("/nonexistent"), cfg, tmp_path / "sitl")
    fc.bridge = b
    world = World(cfg, fc, _Recorder(bus), source=b)
    motors = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        world.controls.held = True  # on the stand from the start: it must not climb
        world.start()
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            fdm_port.recvfrom(256)
            motors.sendto(struct.pack("<4f", 0.6, 0.6, 0.6, 0.6), MOTOR_ADDR[id(fdm_port)])
            if world.counters.source_states > 300 and pose.get() is not None:
                break
        state, _ = world.snapshot()
        assert world.armed and fc.state().armed
        held_z = float(state.vehicle_pos[2])
        assert held_z == pytest.approx(ph.landed_state(world.params).vehicle_pos[2], abs=1e-6)
        world.controls.held = False  # released: now the motors lift it
        while time.monotonic() < deadline:
            fdm_port.recvfrom(256)
            motors.sendto(struct.pack("<4f", 0.6, 0.6, 0.6, 0.6), MOTOR_ADDR[id(fdm_port)])
            p = pose.get()
            if p is not None and -p.pos_ned_m[2] > 0.5:
                break
        p = pose.get()
        assert p is not None and -p.pos_ned_m[2] > 0.5, "vehicle/pose did not follow the climb"
        t = truth.get()
        assert t is not None and t.armed
        assert world.counters.source_states == world.counters.steps
        print("world:", dataclasses.asdict(world.counters))
    finally:
        stats = _close_all(motors, world, b, ground, bus)
    assert stats["ring_skipped"] == 0 and stats["ring_torn"] == 0


def test_bridge_publishes_the_pose_and_the_world_does_not(
    tmp_path: Path, fdm_port: socket.socket, stand_in: subprocess.Popen[bytes]
) -> None:
    """The pose the controller flies on comes from the bridge process (real Zenoh: the
    bridge joins the simulator's bus, a third session receives), stamped at its states'
    instants; the world, following the same states, publishes none."""
    cfg = _cfg()
    ep = f"tcp/127.0.0.1:{free_port()}"
    bus = Bus(open_session(cfg.bus, listen=[ep], connect=[]), cfg.vehicle.id)
    ground = Bus(
        open_session(cfg.bus, listen=[f"tcp/127.0.0.1:{free_port()}"], connect=[ep]),
        cfg.vehicle.id,
    )
    poses = ground.queue("vehicle/pose", maxsize=4096)
    b = _bridge(tmp_path, stand_in.pid, fdm_port)
    fc = sitl.BetaflightSitl(Path("/nonexistent"), cfg, tmp_path / "sitl")
    fc.bridge = b
    world = World(cfg, fc, _Recorder(bus), source=b)
    motors = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    got: list = []  # type: ignore[type-arg]
    try:
        assert b.publish_pose("tcp/127.0.0.1:1", "") != ""  # a bad vehicle id: refused, said
        assert not b.publishes_pose
        assert b.publish_pose(ep, cfg.vehicle.id) == "" and b.publishes_pose
        assert b.pose_scheduling.startswith("normal")  # priority 0 in this test
        world.start()
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and len(got) < 50:
            fdm_port.recvfrom(256)
            motors.sendto(struct.pack("<4f", 0.6, 0.6, 0.6, 0.6), MOTOR_ADDR[id(fdm_port)])
            got += [item.msg for item in poses.drain()]
        assert len(got) >= 50, "no vehicle/pose from the bridge"
        assert world.counters.poses == 0  # the world left it to the bridge
        assert world.counters.source_states > 0
        dt = 1.0 / cfg.sim.pose_rate_hz
        t_rel = [(m.t_ns - world.t_start_ns) / 1e9 for m in got]
        assert all(b2 > a for a, b2 in itertools.pairwise(t_rel)), "poses out of order"
        steps = [round(t / dt) for t in t_rel]
        assert len(set(steps)) == len(steps)  # one per pose period, none twice
        phys_dt = 1.0 / cfg.sim.physics_hz
        assert all(abs(t / phys_dt - round(t / phys_dt)) < 1e-3 for t in t_rel)  # at a state
    finally:
        stats = _close_all(motors, world, b, ground, bus)
    assert stats["poses"] >= len(got) and stats["pose_errors"] == 0
    assert {"gc_collections", "host_steal_s", "fdm_gaps_over_100ms_steal"} <= set(stats)


def test_bridge_holds_fdm_for_a_firmware_restart_and_counts_no_gap(
    tmp_path: Path, fdm_port: socket.socket, stand_in: subprocess.Popen[bytes]
) -> None:
    """While the firmware restarts the bridge sends no FDM (a booting SITL crashes on one
    before its IMU driver is up) but keeps stepping; after the hold it streams again and
    the hold is not counted as an FDM gap."""
    b = _bridge(tmp_path, stand_in.pid, fdm_port)
    try:
        b.go(time.monotonic_ns())
        fdm_port.recvfrom(256)
        b.hold_fdm(True)
        fdm_port.settimeout(0.5)
        for _ in range(2000):  # what was on the way before the hold
            try:
                fdm_port.recvfrom(256)
            except TimeoutError:
                break
        else:
            pytest.fail("FDM kept coming during the hold")
        steps = b.steps
        with pytest.raises(TimeoutError):
            fdm_port.recvfrom(256)  # still held
        assert b.steps > steps  # the physics ran on
        b.hold_fdm(False)
        fdm_port.settimeout(5.0)
        packet, _ = fdm_port.recvfrom(256)
        assert len(packet) == 144
        stats = b.stop()
    finally:
        b.close()
    assert stats["fdm_holds"] == 1 and stats["fdm_sent"] < stats["steps"]
    assert stats["max_fdm_gap_s"] < 1.0  # the hold (>= 1 s) is not a gap; host stalls may be
    causes = sum(stats[f"fdm_gaps_over_100ms_{c}"] for c in ("steal", "runnable", "other"))
    assert causes == stats["fdm_gaps_over_100ms"]  # each long gap put down to a cause
