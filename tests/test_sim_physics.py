"""Physics checks of the slung-load model: pendulum periods, energy and momentum, the cable
guard, ground contact and the flight controller's angle mode read from RC channels."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from loadcam.sim import physics as ph

DT = 1.0 / 500.0  # the simulator's physics rate
NO_DRAG = ph.PhysicsParams(vehicle_drag_n_s2_m2=0.0, load_drag_n_s2_m2=0.0)
HOVER = (1500.0, 1500.0, 1500.0, 1360.0)


def run(
    state: ph.SimState, inputs: ph.Inputs, params: ph.PhysicsParams, seconds: float
) -> tuple[list[ph.SimState], list[ph.StepInfo]]:
    states, infos = [], []
    for _ in range(round(seconds / DT)):
        state, info = ph.step(state, inputs, params, DT)
        states.append(state)
        infos.append(info)
    return states, infos


def measured_period(values: np.ndarray, dt: float) -> float:
    """Mean period from downward zero crossings, linearly interpolated."""
    idx = np.nonzero((values[:-1] > 0) & (values[1:] <= 0))[0]
    t = (idx + values[idx] / (values[idx] - values[idx + 1])) * dt
    assert len(t) >= 3, "too few oscillations to measure a period"
    return float(np.mean(np.diff(t)))


def small_angle_correction(amplitude_rad: float) -> float:
    """First terms of the large-amplitude series T/T0 = 1 + a^2/16 + 11 a^4/3072."""
    a = amplitude_rad
    return 1.0 + a * a / 16.0 + 11.0 * a**4 / 3072.0


@pytest.mark.parametrize("cable_m", [0.5, 1.0, 2.0])
def test_two_body_period_with_the_vehicle_free(cable_m: float) -> None:
    params = dataclasses.replace(NO_DRAG, cable_length_m=cable_m)
    amp = math.radians(3.0)
    s0 = ph.initial_state(params, (0.0, 0.0, -5.0), swing_rad=(0.0, amp))
    states, infos = run(s0, ph.Inputs(rc_us=HOVER, motors_on=True), params, 4.2 * cable_m**0.5 * 2)
    north = np.array([s.load_vector[0] for s in states])
    expected = 2 * math.pi * math.sqrt(cable_m * params.vehicle_mass_kg / (9.80665 * 0.84))
    assert params.pendulum_period_s == pytest.approx(expected)
    # The swing angle of the two-body system is larger than its pendulum's amplitude...
    # the amplitude correction is below 0.02 % here; 0.3 % covers zero-crossing noise.
    assert measured_period(north, DT) == pytest.approx(expected, rel=3e-3)
    # ...and it is clearly not the fixed-pivot period (differs by ~8 % for m/M = 0.176).
    fixed = 2 * math.pi * math.sqrt(cable_m / 9.80665)
    assert abs(measured_period(north, DT) - fixed) / fixed > 0.05
    assert not any(i.slack for i in infos)


def test_fixed_pivot_period_when_the_vehicle_is_held() -> None:
    amp = math.radians(20.0)
    s0 = ph.initial_state(NO_DRAG, (0.0, 0.0, -3.0), swing_rad=(amp, 0.0))
    states, _ = run(s0, ph.Inputs(held=True), NO_DRAG, 8.0)
    east = np.array([s.load_vector[1] for s in states])
    expected = 2 * math.pi * math.sqrt(1.0 / 9.80665) * small_angle_correction(amp)
    assert measured_period(east, DT) == pytest.approx(expected, rel=1e-3)
    assert np.allclose([s.vehicle_pos for s in states], [0.0, 0.0, -3.0])


def test_energy_and_momentum_conserved_without_control_or_drag() -> None:
    """Level attitude and constant hover thrust (a constant, conservative force) on a
    20-degree swing in both axes: kinetic + gravity + thrust potential stays constant,
    and so does the horizontal momentum."""
    params = NO_DRAG
    s0 = ph.initial_state(params, (0.0, 0.0, -5.0), swing_rad=(0.25, -0.2))
    thrust = params.weight_n

    def total_energy(s: ph.SimState) -> float:
        # thrust force (0, 0, -T) has the potential +T z
        return ph.mechanical_energy(s, params) + thrust * float(s.vehicle_pos[2])

    def momentum(s: ph.SimState) -> np.ndarray:
        return params.vehicle_mass_kg * s.vehicle_vel + params.load_mass_kg * s.load_vel

    states, infos = run(s0, ph.Inputs(rc_us=HOVER, motors_on=True), params, 10.0)
    e0 = total_energy(s0)
    swing_energy = params.load_mass_kg * 9.80665 * 1.0 * (1 - math.cos(0.3))
    drift = max(abs(total_energy(s) - e0) for s in states)
    assert drift < 1e-4 * swing_energy
    assert np.allclose(momentum(states[-1]), momentum(s0), atol=1e-9)
    # it did swing and the cable stayed taut and exactly L long
    assert max(abs(s.load_vector[0]) for s in states) > 0.15
    assert not any(i.slack for i in infos)
    assert all(abs(np.linalg.norm(s.load_vector) - 1.0) < 1e-9 for s in states)


def test_hover_holds_vehicle_and_load_with_tension_equal_to_the_load_weight() -> None:
    s0 = ph.initial_state(ph.PhysicsParams(), (0.0, 0.0, -1.8))
    states, infos = run(s0, ph.Inputs(rc_us=HOVER, motors_on=True), ph.PhysicsParams(), 3.0)
    assert np.allclose(states[-1].vehicle_pos, [0.0, 0.0, -1.8], atol=1e-6)
    assert infos[-1].tension_n == pytest.approx(0.126 * 9.80665, rel=1e-6)


def test_slack_cable_is_reported_and_the_re_tension_jerk_too() -> None:
    """The load thrown upwards: the cable cannot push, it goes slack (tension 0) and the
    load flies free inside the sphere until the cable snaps taut again."""
    s0 = ph.initial_state(NO_DRAG, (0.0, 0.0, -3.0), swing_rad=(0.0, 0.1))
    x = s0.x.copy()
    x[ph.L_VEL] = (0.0, 0.0, -4.0)
    states, infos = run(ph.SimState(x), ph.Inputs(held=True), NO_DRAG, 1.5)
    slack = [i.slack for i in infos]
    assert slack[0] and infos[0].tension_n == 0.0
    assert any(i.jerk for i in infos)
    inside = [float(np.linalg.norm(s.load_vector)) for s in states[:20]]
    assert max(inside) < 1.0
    assert not slack[-1]  # taut again after the jerk


def test_motors_off_the_vehicle_falls_to_the_ground() -> None:
    s0 = ph.initial_state(ph.PhysicsParams(), (0.0, 0.0, -1.8))
    states, infos = run(s0, ph.Inputs(rc_us=HOVER, motors_on=False), ph.PhysicsParams(), 2.0)
    assert states[-1].thrust_n < 1e-3
    assert states[-1].vehicle_pos[2] == 0.0  # default: no landing gear
    assert any(i.ground_contact for i in infos)


def test_throttle_above_hover_climbs_and_below_descends() -> None:
    params = ph.PhysicsParams()
    for thr, sign in ((1450.0, -1.0), (1300.0, 1.0)):
        s0 = ph.initial_state(params, (0.0, 0.0, -3.0))
        states, _ = run(s0, ph.Inputs(rc_us=(1500, 1500, 1500, thr), motors_on=True), params, 0.5)
        assert math.copysign(1.0, states[-1].vehicle_vel[2]) == sign


@pytest.mark.parametrize(
    ("rc", "axis", "expected_deg"),
    [
        ((2000, 1500, 1500, 1360), 0, 30.0),  # roll stick high: roll right, +max
        ((1000, 1500, 1500, 1360), 0, -30.0),
        ((1500, 2000, 1500, 1360), 1, -30.0),  # pitch stick high: nose DOWN (loadcam -)
        ((1500, 1250, 1500, 1360), 1, 15.0),
        ((2400, 1500, 1500, 1360), 0, 30.0),  # out of range: constrained to 2000
    ],
)
def test_angle_mode_from_rc(rc: tuple[float, ...], axis: int, expected_deg: float) -> None:
    params = ph.PhysicsParams()
    s0 = ph.initial_state(params, (0.0, 0.0, -10.0))
    states, _ = run(s0, ph.Inputs(rc_us=rc, motors_on=True), params, 1.0)  # type: ignore[arg-type]
    assert math.degrees(states[-1].attitude[axis]) == pytest.approx(expected_deg, abs=0.05)


def test_pitch_stick_forward_flies_north_and_roll_right_flies_east() -> None:
    params = ph.PhysicsParams()
    s0 = ph.initial_state(params, (0.0, 0.0, -10.0))
    fwd, _ = run(s0, ph.Inputs(rc_us=(1500, 1600, 1500, 1400), motors_on=True), params, 1.0)
    right, _ = run(s0, ph.Inputs(rc_us=(1600, 1500, 1500, 1400), motors_on=True), params, 1.0)
    assert fwd[-1].vehicle_vel[0] > 0.3 and abs(fwd[-1].vehicle_vel[1]) < 1e-6
    assert right[-1].vehicle_vel[1] > 0.3 and abs(right[-1].vehicle_vel[0]) < 1e-6


def test_yaw_stick_commands_a_clockwise_rate() -> None:
    params = ph.PhysicsParams()
    s0 = ph.initial_state(params, (0.0, 0.0, -10.0))
    states, _ = run(s0, ph.Inputs(rc_us=(1500, 1500, 1750, 1360), motors_on=True), params, 1.0)
    assert math.degrees(states[-1].attitude_rate[2]) == pytest.approx(90.0, rel=1e-3)


def test_attitude_rate_is_limited() -> None:
    params = dataclasses.replace(ph.PhysicsParams(), attitude_max_rate_rad_s=math.radians(100))
    s0 = ph.initial_state(params, (0.0, 0.0, -10.0))
    states, _ = run(s0, ph.Inputs(rc_us=(2000, 1500, 1500, 1360), motors_on=True), params, 0.5)
    peak = max(abs(s.attitude_rate[0]) for s in states)
    assert peak <= math.radians(100) + 1e-9
    assert peak > math.radians(99)


@pytest.mark.parametrize(
    ("rc", "deadband", "expected"),
    [
        (1500, 0, 0.0),
        (2000, 0, 1.0),
        (1000, 0, -1.0),
        (1505, 10, 0.0),
        (1755, 10, 0.5),
        (900, 5, -1.0),
    ],
)
def test_rc_deflection_as_firmware_reads_it(rc: float, deadband: float, expected: float) -> None:
    assert ph.rc_deflection(rc, deadband) == pytest.approx(expected)


def test_swing_angle_convention() -> None:
    """docs/design.md §3: a load hanging east of the attachment -> positive about-north angle."""
    v = ph.load_vector_from_swing((0.2, -0.1), 1.5)
    assert np.linalg.norm(v) == pytest.approx(1.5)
    assert v[1] > 0 and v[0] < 0
    assert ph.swing_angles(v) == pytest.approx((0.2, -0.1))


@pytest.mark.parametrize(
    "kwargs",
    [{"vehicle_mass_kg": 0.0}, {"cable_length_m": -1.0}, {"hover_throttle_us": 900.0}],
)
def test_bad_parameters_are_refused(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        ph.PhysicsParams(**kwargs)


def test_gusts_have_the_configured_spread() -> None:
    rng = np.random.default_rng(1)
    gp = ph.GustParams(sigma_m_s=0.5, tau_s=0.5)
    g = np.zeros(3)
    samples = []
    for _ in range(20000):
        g = ph.gust_step(g, gp, rng, 0.01)
        samples.append(g.copy())
    assert np.std(np.array(samples)[2000:], axis=0) == pytest.approx([0.5] * 3, rel=0.15)


def test_take_off_lifts_the_load_off_the_ground_with_a_jerk() -> None:
    params = dataclasses.replace(
        ph.PhysicsParams(), vehicle_ground_height_m=0.15, load_radius_m=0.05
    )
    s0 = ph.landed_state(params)
    states, infos = run(s0, ph.Inputs(rc_us=(1500, 1500, 1500, 1500), motors_on=True), params, 2.0)
    assert infos[0].slack and infos[0].ground_contact
    jerks = [i for i, info in enumerate(infos) if info.jerk]
    assert len(jerks) == 1  # the cable snaps taut once...
    lift = jerks[0]
    assert states[lift - 1].load_pos[2] == -0.05  # ...while the load still lies there
    assert np.linalg.norm(states[lift].load_vector) == pytest.approx(1.0)
    assert not infos[-1].slack and states[-1].load_pos[2] < -0.3  # and it flies
    # before the jerk the climb was faster than after (momentum shared with the load)
    assert states[lift].vehicle_vel[2] > states[lift - 1].vehicle_vel[2]
