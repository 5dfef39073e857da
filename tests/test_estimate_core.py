"""The camera-free estimators' parts: the physics predictor against the closed-form
pendulum and the simulator's physics, the echo state network's reservoir and readout
(ridge, and recursive least squares continuing it), and the features."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from loadcam.control.laws import G, accel_from_tilt
from loadcam.estimate import esn, pendulum
from loadcam.estimate import features as ft
from loadcam.sim import physics as ph

L = 1.0
T0 = 1_000_000_000


@given(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(-3, 3), st.floats(-3, 3))
def test_vector_and_angles_round_trip(an, ae, rn, re):
    p = pendulum.start(an, ae, rn, re, L, T0, 0.0)
    assert math.dist(p.r, (0, 0, 0)) == pytest.approx(L)
    got = pendulum.angles(p)
    assert got[:2] == pytest.approx((an, ae), abs=1e-9)
    assert got[2:] == pytest.approx((rn, re), rel=1e-3, abs=1e-3)


def test_free_swing_keeps_the_pendulum_period():
    """Small swing, no acceleration: the angle comes back after 2 pi sqrt(L/g)."""
    period = 2 * math.pi * math.sqrt(L / G)
    p = pendulum.start(0.05, 0.0, 0.0, 0.0, L, T0, 0.0)
    p = pendulum.predict(p, T0 + round(period * 1e9), (0.0, 0.0, 0.0), L)
    an, ae, _, _ = pendulum.angles(p)
    assert an == pytest.approx(0.05, abs=2e-3) and abs(ae) < 1e-9
    half = pendulum.predict(
        pendulum.start(0.05, 0.0, 0.0, 0.0, L, T0, 0.0), T0 + round(period / 2 * 1e9), (0, 0, 0), L
    )
    assert pendulum.angles(half)[0] == pytest.approx(-0.05, abs=2e-3)


def test_constant_acceleration_swings_about_the_trailing_lean():
    """Accelerating north at a: the load swings about atan(a/g) behind (south), from rest
    at 0 to twice the lean (undamped)."""
    a = 2.0
    lean = -math.atan(a / G)
    p = pendulum.start(0.0, 0.0, 0.0, 0.0, L, T0, 0.0)
    angles = []
    for k in range(1, 401):
        p = pendulum.predict(p, T0 + k * 10_000_000, (a, 0.0, 0.0), L)
        angles.append(pendulum.angles(p)[0])
    assert min(angles) == pytest.approx(2 * lean, abs=0.02)
    assert max(angles) == pytest.approx(0.0, abs=0.01)
    assert np.mean(angles[-int(2 * math.pi * math.sqrt(L / G) / 0.01) :]) == pytest.approx(
        lean, abs=0.03
    )


def test_predictor_follows_the_simulator_driven_by_the_vehicle_acceleration():
    """The simulator's two-body physics (the vehicle flown about by random sticks, the load
    pulling back on it, RK4 at 500 Hz) and the predictor fed only the vehicle's
    acceleration (velocity differences, 100 Hz) agree over 10 s of open loop."""
    params = ph.PhysicsParams(load_drag_n_s2_m2=0.0)
    state = ph.initial_state(params, (0.0, 0.0, -5.0), swing_rad=(0.1, -0.15))
    an, ae, rn, re = ft.angles_rates_from_vector(tuple(state.load_vector), (0.0, 0.0, 0.0))
    p = pendulum.start(an, ae, rn, re, L, T0, 0.0)
    rng = np.random.default_rng(3)
    rc = (1500.0, 1500.0, 1500.0, 1360.0)
    errs, swings = [], []
    v_prev = state.vehicle_vel
    for k in range(1, 1001):  # 10 s at 100 Hz, 5 physics steps each
        if k % 50 == 0:
            rc = (1500 + rng.uniform(-120, 120), 1500 + rng.uniform(-120, 120), 1500.0, 1360.0)
        for _ in range(5):
            state, _ = ph.step(state, ph.Inputs(rc_us=rc, motors_on=True), params, 0.002)
        acc = (state.vehicle_vel - v_prev) / 0.01
        v_prev = state.vehicle_vel
        p = pendulum.predict(p, T0 + k * 10_000_000, (acc[0], acc[1], acc[2]), L)
        about_n, about_e = ph.swing_angles(state.load_vector)  # [about north, about east]
        est = pendulum.angles(p)
        errs.append(max(abs(est[0] - about_e), abs(est[1] - about_n)))
        swings.append(max(abs(about_e), abs(about_n)))
    assert max(swings) > 0.15  # it did swing
    assert max(errs) < 0.03, max(errs)


def test_predicted_error_grows_from_the_anchor():
    p = pendulum.start(0.0, 0.0, 0.0, 0.0, L, T0, 0.02)
    assert pendulum.predicted_error_rad(p, T0, 0.01) == pytest.approx(0.02)
    assert pendulum.predicted_error_rad(p, T0 + 10 * 10**9, 0.01) == pytest.approx(
        math.hypot(0.02, 0.1)
    )


# --------------------------------------------------------------------------- the network


def _reservoir(size=30, leak=0.3, seed=1):
    n = len(ft.FEATURES)
    return esn.make_reservoir(
        n,
        size,
        rho=0.9,
        leak=leak,
        input_scale=0.5,
        density=0.2,
        seed=seed,
        z_mean=np.zeros(n),
        z_scale=np.ones(n),
    )


def test_reservoir_has_its_spectral_radius_and_fading_memory():
    res = _reservoir()
    assert max(abs(np.linalg.eigvals(res.w))) == pytest.approx(0.9)
    rng = np.random.default_rng(0)
    u = rng.normal(size=(300, len(ft.FEATURES)))
    a = esn.run(res, u, x0=np.ones(res.size))
    b = esn.run(res, u, x0=-np.ones(res.size))
    assert np.abs(a[0] - b[0]).max() > 0.1
    assert np.abs(a[-1] - b[-1]).max() < 1e-6  # the echo state property: the start is forgotten
    x = np.zeros(res.size)
    for k in range(5):
        x = esn.step(res, x, u[k])
    assert x == pytest.approx(esn.run(res, u[:5])[-1])


def test_rls_continues_the_ridge_solution_exactly():
    """RLS from the ridge fit of the first half over the second half (no forgetting) is
    the ridge fit of all of it: the on-line refinement solves the same problem."""
    rng = np.random.default_rng(5)
    s = rng.normal(size=(400, 12))
    y = s @ rng.normal(size=(12, 4)) + 0.1 * rng.normal(size=(400, 4))
    beta = 0.5
    ro = esn.fit_ridge(s[:200], y[:200], beta)
    for k in range(200, 400):
        ro = esn.rls_update(ro, s[k], y[k], 1.0)
    full = esn.fit_ridge(s, y, beta)
    assert ro.w_out == pytest.approx(full.w_out, abs=1e-8)
    assert ro.p == pytest.approx(full.p, abs=1e-10)


def test_rls_with_forgetting_follows_a_change():
    rng = np.random.default_rng(6)
    s = rng.normal(size=(3000, 6))
    w1, w2 = rng.normal(size=(6, 2)), rng.normal(size=(6, 2))
    ro = esn.fit_ridge(s[:500], s[:500] @ w1, 1e-3)
    for k in range(500, 3000):
        ro = esn.rls_update(ro, s[k], s[k] @ w2, 0.99)
    assert pytest.approx(w2, abs=1e-3) == ro.w_out.T


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"rho": 0.0}, "rho"),
        ({"rho": 2.0}, "rho"),
        ({"leak": 0.0}, "leak"),
        ({"leak": 1.5}, "leak"),
    ],
)
def test_bad_reservoir_parameters_are_refused(kw, message):
    n = len(ft.FEATURES)
    args = dict(rho=0.9, leak=0.3, input_scale=0.5, density=0.2, seed=1)
    args.update(kw)
    with pytest.raises(ValueError, match=message):
        esn.make_reservoir(n, 10, z_mean=np.zeros(n), z_scale=np.ones(n), **args)


# --------------------------------------------------------------------------- features


def test_features_difference_the_pose_velocity_on_new_stamps_only():
    fs = ft.FeatureState()
    att = (0.0, 0.0, 0.0)
    fs, u = ft.step(fs, 0, (0.0, 0.0, 0.0), att, None, math.radians(30), 1360, (0.714, 0.126))
    assert u[:3] == pytest.approx((0, 0, 0))
    fs, u = ft.step(
        fs, 10_000_000, (0.1, -0.2, 0.0), att, None, math.radians(30), 1360, (0.714, 0.126)
    )
    assert u[:3] * G == pytest.approx((10.0, -20.0, 0.0))
    fs, u2 = ft.step(
        fs, 10_000_000, (0.5, 0.5, 0.5), att, None, math.radians(30), 1360, (0.714, 0.126)
    )
    assert u2[:3] == pytest.approx(u[:3])  # a repeated pose: held, not differenced
    # sticks: roll right 250 us of 500 at 30 deg = 15 deg; pitch stick low = nose up 15 deg
    # (high = nose down): accelerating south, eq 4.15
    _, u = ft.step(fs, None, None, att, (1750, 1250, 1360), math.radians(30), 1360, (0.714, 0.126))
    names = dict(zip(ft.FEATURES, u))
    t15 = math.tan(math.radians(15))
    assert names["cmd_e"] == pytest.approx(t15 / math.cos(math.radians(15)))
    assert names["cmd_n"] == pytest.approx(-t15)
    assert names["throttle"] == 0.0


@given(st.floats(-0.7, 0.7), st.floats(-0.7, 0.7), st.floats(-3.2, 3.2))
def test_the_tilt_feature_is_the_controllers_accel_from_tilt(roll, pitch, yaw):
    """estimate computes it from its own thrust axis (it does not import the controller)."""
    assert ft.tilt_accel(roll, pitch, yaw) == pytest.approx(
        accel_from_tilt(roll, pitch, yaw), abs=1e-9
    )
    assert ft.G == G
