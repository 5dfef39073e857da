"""The controller loop's MSP inputs and extra outputs on a fake clock, against the simulated
FC through the real MSP client (real MSP bytes through the in-process transport): outdoor
pose from RAW_GPS + ALTITUDE, the servo gimbal's commands sent as extra RC channels, and
what the loop publishes."""

from __future__ import annotations

import math

import pytest

from loadcam import schema
from loadcam.config import Config, from_dict
from loadcam.control.loop import ControlLoop, MemoryPorts
from loadcam.gimbal import servo
from loadcam.msp.client import MspClient
from loadcam.msp.simfc import SimFlightController
from loadcam.msp.transport import SimTransport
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
