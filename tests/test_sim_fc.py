"""The simulated flight controller's rules: arming, the ARM-switch latch, RX loss,
failsafe and recovery, rcmap, unsent channels; driven through real MSP frames on a
manual clock (no sleeping)."""

from __future__ import annotations

import math

import pytest
from conftest import free_port

from loadcam.msp import MspClient, MspErrorReply, RcCommand
from loadcam.sim.fc import SimFlightController, SimTransport
from loadcam.types import Attitude

ARM = 1800
DISARM = 1000


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


@pytest.fixture
def clock() -> Clock:
    return Clock()


def _link(fc: SimFlightController, rcmap: str = "AETR") -> MspClient:
    return MspClient(SimTransport(fc), timeout_s=0.05, retries=0, rcmap=rcmap)


def _rc(throttle: int = 1000, arm: int = DISARM, roll: int = 1500) -> RcCommand:
    return RcCommand(roll=roll, pitch=1500, yaw=1500, throttle=throttle, aux=(arm,))


@pytest.mark.parametrize(
    "throttle,arm,roll_deg,armed,flags",
    [
        (1000, ARM, 0.0, True, []),
        (1000, DISARM, 0.0, False, []),
        (1000, 1700, 0.0, False, []),  # the switch must be ABOVE 1700
        (1100, ARM, 0.0, False, ["THROTTLE", "ARMSWITCH"]),
        (1049, ARM, 0.0, True, []),
        (1000, ARM, 30.0, False, ["ANGLE", "ARMSWITCH"]),
        (1000, ARM, 24.0, True, []),
        (1300, DISARM, 40.0, False, ["THROTTLE", "ANGLE"]),
    ],
)
def test_arming_rules(
    clock: Clock, throttle: int, arm: int, roll_deg: float, armed: bool, flags: list[str]
) -> None:
    fc = SimFlightController(clock=clock)
    fc.set_vehicle_state(attitude=Attitude(math.radians(roll_deg), 0.0, 0.0))
    c = _link(fc)
    c.set_raw_rc(_rc(throttle, arm))
    state = fc.state()
    assert state.armed is armed
    assert state.arming_disable_names == flags
    status = c.status()
    assert status.armed is armed
    assert status.arming_disable_names == flags


def test_arm_switch_latches_until_toggled(clock: Clock) -> None:
    fc = SimFlightController(clock=clock)
    c = _link(fc)
    c.set_raw_rc(_rc(1300, ARM))  # switch on with throttle up: refused
    assert fc.state().arming_disable_names == ["THROTTLE", "ARMSWITCH"]
    c.set_raw_rc(_rc(1000, ARM))  # throttle down, switch still on: still refused
    assert not fc.state().armed
    assert fc.state().arming_disable_names == ["ARMSWITCH"]
    c.set_raw_rc(_rc(1000, DISARM))
    assert fc.state().arming_disable_names == []
    c.set_raw_rc(_rc(1000, ARM))
    assert fc.state().armed
    c.set_raw_rc(_rc(1600, ARM))  # throttle up once armed is flying, not a disarm
    assert fc.state().armed and fc.state().motors_us[:4] == (1600,) * 4
    c.set_raw_rc(_rc(1600, DISARM))
    assert not fc.state().armed and fc.state().motors_us[:4] == (1000,) * 4
    assert fc.counters["arms"] == 1 and fc.counters["disarms"] == 1


def test_no_rc_yet_means_rxloss(clock: Clock) -> None:
    fc = SimFlightController(clock=clock)
    state = fc.state()
    assert not state.rx_ok and not state.armed and not state.failsafe
    assert state.arming_disable_names == ["RXLOSS"]
    assert fc.last_rc() is None


def test_rx_loss_then_failsafe_then_recovery(clock: Clock) -> None:
    fc = SimFlightController(clock=clock)
    c = _link(fc)
    c.set_raw_rc(_rc(1000, ARM))
    c.set_raw_rc(_rc(1450, ARM, roll=1600))
    assert fc.state().armed

    clock.advance(0.14)  # 140 ms after the last frame: RX still fine
    s = fc.state()
    assert s.rx_ok and s.armed and s.rc_us[:4] == (1600, 1500, 1500, 1450)

    clock.advance(0.02)  # 160 ms: RX lost, stage 1: sticks centred, throttle low, still armed
    s = fc.state()
    assert not s.rx_ok and s.armed and not s.failsafe
    assert s.rc_us[:5] == (1500, 1500, 1500, 1000, ARM)
    assert s.motors_us[:4] == (1040,) * 4  # idle
    assert "RXLOSS" in s.arming_disable_names

    clock.advance(1.5 - 0.16 - 0.001)  # just under 1.5 s: still stage 1
    assert fc.state().armed
    clock.advance(0.002)  # 1.5 s: stage 2 (DROP): disarm, motors stop
    s = fc.state()
    assert s.failsafe and not s.armed
    assert s.motors_us[:4] == (1000,) * 4
    assert s.arming_disable_names == ["FAILSAFE", "RXLOSS", "ARMSWITCH"]
    assert c.status().arming_disable_names == ["FAILSAFE", "RXLOSS", "ARMSWITCH"]

    # RC is back with the switch still on: failsafe clears after 0.5 s of good RX, but the
    # ARM switch must be toggled before the craft arms again.
    for _ in range(6):
        c.set_raw_rc(_rc(1000, ARM))
        clock.advance(0.1)
    c.set_raw_rc(_rc(1000, ARM))
    s = fc.state()
    assert not s.failsafe and s.rx_ok and not s.armed
    assert s.arming_disable_names == ["ARMSWITCH"]
    c.set_raw_rc(_rc(1000, DISARM))
    c.set_raw_rc(_rc(1000, ARM))
    assert fc.state().armed
    assert fc.counters["failsafes"] == 1


def test_rc_frames_keep_the_link_alive(clock: Clock) -> None:
    fc = SimFlightController(clock=clock)
    c = _link(fc)
    c.set_raw_rc(_rc(1000, ARM))
    for _ in range(300):  # 3 s at 100 Hz
        clock.advance(0.01)
        c.cycle(_rc(1300, ARM))
    s = fc.state()
    assert s.armed and s.rx_ok and not s.failsafe and s.frames_rx == 301


def test_channels_not_sent_read_back_as_zero(clock: Clock) -> None:
    fc = SimFlightController(clock=clock)
    c = _link(fc)
    c.set_raw_rc(RcCommand(1500, 1500, 1500, 1000, (1200, 1300)))
    assert c.rc().channels_us == (1500, 1500, 1500, 1000, 1200, 1300) + (0,) * 12
    assert fc.state().rc_us == (1500, 1500, 1500, 1000, 1200, 1300) + (0,) * 12
    # AUX1 not sent at all: the ARM switch reads 0, i.e. off.
    c.set_raw_rc(RcCommand(1500, 1500, 1500, 1000))
    assert fc.last_rc() == RcCommand(1500, 1500, 1500, 1000)
    assert not fc.state().armed


def test_rcmap_on_both_sides(clock: Clock) -> None:
    fc = SimFlightController(rcmap="TAER", clock=clock)
    rc = RcCommand(roll=1600, pitch=1400, yaw=1550, throttle=1000, aux=(ARM,))
    _link(fc, rcmap="TAER").set_raw_rc(rc)
    assert fc.last_rc() == rc
    assert fc.state().armed


def test_the_rcmap_trap(clock: Clock) -> None:
    # Sender thinks AETR, FC is TAER: the FC reads the roll stick (1500) as throttle.
    fc = SimFlightController(rcmap="TAER", clock=clock)
    _link(fc, rcmap="AETR").set_raw_rc(
        RcCommand(roll=1500, pitch=1500, yaw=1500, throttle=1000, aux=(ARM,))
    )
    assert fc.state().throttle_us == 1500
    assert not fc.state().armed and "THROTTLE" in fc.state().arming_disable_names


def test_invalid_pulses_are_not_signal(clock: Clock) -> None:
    fc = SimFlightController(clock=clock)
    c = _link(fc)
    c.set_raw_rc(_rc(1000, ARM))
    clock.advance(0.1)
    c.request(200, bytes(8))  # four channels of 0 µs
    clock.advance(0.1)
    assert not fc.state().rx_ok  # the zero frame did not refresh the 150 ms
    assert fc.counters["rc_invalid"] == 1
    with pytest.raises(MspErrorReply):
        c.request(200, bytes(38))  # 19 channels


def test_vehicle_state_setter_checks_fields() -> None:
    fc = SimFlightController()
    with pytest.raises(ValueError, match="unknown vehicle state field"):
        fc.set_vehicle_state(atitude=Attitude())
    with pytest.raises(ValueError, match="attitude must be a loadcam Attitude"):
        fc.set_vehicle_state(attitude=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="altitude_m must be a finite number"):
        fc.set_vehicle_state(altitude_m=float("nan"))
    with pytest.raises(ValueError, match="num_sat must be an integer"):
        fc.set_vehicle_state(num_sat=7.5)
    fc.set_vehicle_state(altitude_m=2, vario_m_s=-0.25, num_sat=9)  # ints accepted for floats
    assert fc.vehicle_state().altitude_m == 2.0 and fc.vehicle_state().num_sat == 9


def test_sequential_tcp_connections() -> None:
    with SimFlightController() as fc:
        port = fc.serve_tcp("127.0.0.1", free_port())
        for i in range(3):
            with MspClient(f"tcp://127.0.0.1:{port}", timeout_s=0.5) as c:
                fc.set_vehicle_state(altitude_m=float(i))
                assert c.altitude().altitude_cm == 100 * i
        assert fc.counters["connections"] == 3
