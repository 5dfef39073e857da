"""The controller loop's MSP inputs and extra outputs on a fake clock, against the simulated
FC through the real MSP client (real MSP bytes through the in-process transport): outdoor
pose from RAW_GPS + ALTITUDE, the servo gimbal's commands sent as extra RC channels, and
what the loop publishes."""

from __future__ import annotations

import collections
import math

import pytest

from loadcam import schema
from loadcam.bus import topics
from loadcam.config import Config, from_dict
from loadcam.control.loop import ControlLoop, MemoryPorts
from loadcam.gimbal import servo
from loadcam.msp.client import MspClient
from loadcam.msp.messages import Cmd, Rc
from loadcam.sim.fc import SimFlightController, SimTransport
from loadcam.timing import GcPauses, StallMeter
from loadcam.types import Attitude

T0 = 10**12
PERIOD = 10_000_000  # 100 Hz


class Rig:
    def __init__(self, cfg: Config) -> None:
        self.now = T0
        self.fc = SimFlightController(rcmap=cfg.control.rcmap, clock=lambda: self.now / 1e9)
        self.ports = MemoryPorts()
        client = MspClient(SimTransport(self.fc), rcmap=cfg.control.rcmap)
        self.loop = ControlLoop(cfg, self.ports, self.ports, client, lambda: self.now)

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds * 1e9 / PERIOD)):
            self.loop.tick(self.now)
            self.now += PERIOD


def test_msp_pose_and_servo_gimbal_channels():
    cfg = from_dict(
        Config,
        {
            "control": {"pose_source": "msp", "manual_source": "bus"},
            "mount": {"gimbal": "servo"},
        },
    )
    rig = Rig(cfg)
    fc, loop = rig.fc, rig.loop
    att = Attitude(0.1, -0.05, 0.5)
    fc.set_vehicle_state(attitude=att, lat_deg=55.0, lon_deg=-4.0, altitude_m=10.0)
    rig.run(0.3)
    assert loop.state.pose is not None
    assert loop.state.pose.pos == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)  # the origin
    # fly 1e-5 deg of latitude north (1.112 m), 2e-5 deg of longitude east, 2 m up, in
    # small steps (a jump of more than control.pose_jump_m would be rejected)
    for i in range(1, 11):
        f = i / 10
        fc.set_vehicle_state(
            lat_deg=55.0 + 1e-5 * f, lon_deg=-4.0 + 2e-5 * f, altitude_m=10.0 + 2.0 * f
        )
        rig.run(0.15)
    rig.run(0.3)
    east = math.radians(2e-5) * 6_371_000.0 * math.cos(math.radians(55.0))
    assert loop.state.pose.pos == pytest.approx((1.112, east, -2.0), abs=0.02)
    assert loop.state.pose.yaw == pytest.approx(math.radians(29), abs=1e-6)  # MSP heading, 1°
    # the gimbal servos ride on channels 6 and 7 (aux 2 and 3), arm on 5 (aux 1)
    cmd = servo.servo_command_rad(loop.attitude, cfg.mount.servo)
    want = (servo.pwm_us(cmd[0], 636.6), servo.pwm_us(cmd[1], 636.6))
    assert want[0] < 1500 < want[1]  # counter-rotating a right-down, nose-down vehicle
    assert fc.last_rc() is not None and fc.last_rc().aux[1:3] == want
    assert fc.last_rc().aux[0] == 1000  # disarmed


def test_the_loop_publishes_attitude_state_and_status_at_their_rates():
    cfg = from_dict(Config, {"control": {"state_hz": 20.0}, "bus": {"status_hz": 2.0}})
    rig = Rig(cfg)
    rig.fc.set_vehicle_state(attitude=Attitude(0.1, 0.2, -0.3))
    counts: dict[str, int] = {}
    publish = rig.ports.publish

    def counting(topic, msg, t_ns=None):
        counts[topic] = counts.get(topic, 0) + 1
        return publish(topic, msg, t_ns)

    rig.ports.publish = counting  # type: ignore[method-assign]
    rig.run(2.0)
    assert counts["vehicle/attitude"] == 200  # every period
    assert counts["control/state"] == pytest.approx(40, abs=1)
    assert counts["status"] == pytest.approx(4, abs=1)
    att = rig.ports.sent["vehicle/attitude"]
    assert isinstance(att, schema.VehicleAttitude)
    assert (att.roll_rad, att.pitch_rad) == pytest.approx((0.1, 0.2), abs=0.002)
    status = rig.ports.sent["status"]
    assert status.process == "control" and status.link_state == "up"
    assert status.counters["loops"] >= 100 and status.counters["msp"]["frames_tx"] > 0


def test_commands_are_applied_in_arrival_order_and_bad_ones_counted():
    rig = Rig(Config())
    now = rig.now
    ports = rig.ports
    ports.deliver(
        "vehicle/pose", now, schema.VehiclePose(t_ns=now, pos_ned_m=(0.0, 0.0, -1.0), yaw_rad=0.0)
    )
    ports.command("control/mode", now + 2, schema.ModeCommand(mode=schema.Mode.FAILSAFE))
    ports.command("control/mode", now + 1, schema.ModeCommand(mode=schema.Mode.POSITION_HOLD))
    rig.run(0.05)
    assert rig.loop.state.mode == "position_hold"
    assert rig.loop.counters.values.get("unknown_mode") == 1  # failsafe is not selectable


class LaggingFC(SimFlightController):
    """The simulated FC with Betaflight's read-back lag: MSP_RC reports ``rcData``, which the
    FC's RX task refreshes from the SET_RAW_RC frames at its own pace (33 Hz at least), so
    it can return what loadcam sent ``lag`` frames ago. ``pilot`` (internal order, µs) is
    the pilot's radio: set, it is what MSP_RC reads (the pilot turned the MSP override off)."""

    def __init__(self, lag: int, clock) -> None:
        super().__init__(rx_loss_s=0.5, clock=clock)
        self._echo: collections.deque[tuple[int, ...]] = collections.deque(maxlen=lag + 1)
        self.pilot: tuple[int, ...] | None = None

    def _answer(self, command: int, payload: bytes) -> bytes | None:
        if command == Cmd.RC and self.pilot is not None:
            return Rc(self.pilot).encode()
        if command == Cmd.RC and self._echo:
            return Rc(self._echo[0]).encode()
        reply = super()._answer(command, payload)
        if command == Cmd.SET_RAW_RC:
            self._echo.append(self.state().rc_us)
        return reply


@pytest.mark.parametrize("lag", [1, 4])
def test_rc_readback_of_our_own_late_frames_is_no_stick_override(lag):
    """``manual_source: rc``: MSP_RC echoes loadcam's own frames ``lag`` loops late;
    setpoint steps in swing_free_loiter (a 2 m step moves the tilt stick by ~30 µs a loop,
    a yaw step the yaw stick by ~160 µs at once) must not read as the pilot. The pilot's
    own sticks beyond the deadband still hand over to manual."""
    cfg = from_dict(Config, {"control": {"manual_source": "rc"}})
    now = [T0]
    fc = LaggingFC(lag, clock=lambda: now[0] / 1e9)
    ports = MemoryPorts()
    loop = ControlLoop(cfg, ports, ports, MspClient(SimTransport(fc)), lambda: now[0])

    def run(seconds: float) -> None:
        for _ in range(round(seconds * 1e9 / PERIOD)):
            pose = schema.VehiclePose(t_ns=now[0], pos_ned_m=(0.0, 0.0, -1.5), yaw_rad=0.0)
            ports.deliver("vehicle/pose", now[0], pose)
            loop.tick(now[0])
            now[0] += PERIOD

    def put(topic: str, fields: dict) -> None:
        ports.command(topic, now[0], topics.message(topic, {**fields, "t_ns": now[0]}))

    run(0.5)
    put("control/mode", {"mode": "position_hold"})
    put("control/arm", {"arm": True})
    run(3.0)
    assert fc.armed, fc.state()
    put("control/mode", {"mode": "swing_free_loiter"})
    run(0.1)
    assert loop.state.mode == "swing_free_loiter"
    steps = [
        {"pos_ned_m": [2.0, 0.0, -1.5]},
        {"pos_ned_m": [0.0, 0.0, -1.5]},
        {"pos_ned_m": [0.0, -2.0, -2.5]},
        {"pos_ned_m": [0.0, 0.0, -1.5], "yaw_rad": 1.0},
        {"pos_ned_m": [0.0, 0.0, -1.5], "yaw_rad": -1.0},
    ]
    for sp in steps:
        put("control/setpoint", sp)
        run(0.6)
        assert loop.state.mode == "swing_free_loiter", (sp, loop.last_event)
    rc = fc.last_rc()
    assert rc is not None and rc.yaw < 1400  # the last step (yaw -1 rad) moved the yaw stick
    # the pilot turns the override off, sticks 150 µs off what loadcam sends: manual
    fc.pilot = (rc.roll + 150, rc.pitch, 1500, rc.throttle, *rc.aux)
    run(0.2)
    assert loop.state.mode == "manual" and loop.last_event.endswith("(stick_override)")
    run(0.2)
    assert fc.last_rc().roll == rc.roll + 150  # the pilot's roll sent back


def test_long_rc_gaps_are_counted_by_cause_and_gc_pauses_reported():
    """A 150 ms hole in the loop (the process was not run): the gap is counted, and with a
    stall meter (loadcam control hands in one on the host clock) its cause too — here the
    fake kernel says a CPU was stolen by the hypervisor for the whole hole."""
    rig = Rig(Config())
    steal = [0.0, 0.0]
    rig.loop.stalls = StallMeter(
        clock=lambda: rig.now, read_steal=lambda: list(steal), read_wait=lambda: 0.0
    )
    rig.loop.gc = GcPauses()
    try:
        for _ in range(20):
            rig.loop.stalls.sample()
            rig.loop.tick(rig.now)
            rig.now += PERIOD
        rig.now += 150_000_000
        steal[1] += 0.15
        rig.loop.tick(rig.now)
        rig.now += 2 * PERIOD
        rig.run(0.1)
        status = rig.loop.status_message()
    finally:
        rig.loop.gc.close()
    c = status.counters
    assert c["rc_gaps_over_100ms"] == 1 and c["rc_gaps_over_100ms_steal"] == 1
    assert c["max_rc_gap_ms"] == pytest.approx(160.0)
    assert {"gc_collections", "gc_max_pause_ms", "gc_total_ms"} <= set(c)
