"""The pendulum identified in flight (loadcam.control.pendulum): the cable length from the
swing and the vehicle's motion, on the linear vehicle + load model with vision-like noise."""

from __future__ import annotations

import itertools
import math
import random

import pytest

from loadcam.config import Config, from_dict
from loadcam.control import laws, pendulum
from loadcam.control.model import ModelParams, ModelState, model_step

G = laws.G


def fly(
    length,
    seconds,
    chase=0.0,
    noise_deg=0.4,
    swing0=0.1,
    fps=30.0,
    hint=1.0,
    seed=1,
    steps=True,
    params=None,
):
    """The model with a load swinging from ``swing0`` rad; the vehicle flies to a setpoint
    that steps 0.5 m north and back every 3 s (with ``steps``) through a PD and, with
    ``chase`` > 0, moves towards the load (as swing damping does).
    The identifier sees the angle at ``fps`` with ``noise_deg`` of noise and the pose at
    100 Hz with 2 mm of noise. Returns the identifier's state, its estimates once a second
    and the swing's zero crossings (s)."""
    rng = random.Random(seed)
    mp = ModelParams(cable_length_m=length, mass_ratio=0.15, attitude_lag_s=0.1)
    s = ModelState(swing=(swing0, 0.4 * swing0))
    st, p = pendulum.PendulumId(), params or pendulum.IdParams()
    dt, t, next_frame, next_pose = 0.002, 0.0, 0.0, 0.0
    estimates, crossings, last = [], [], s.swing[0]
    noise = math.radians(noise_deg)
    while t < seconds:
        target = (0.5 if steps and int(t / 3.0) % 2 else 0.0, 0.0)
        acc = [
            1.5 * (target[i] - s.pos[i])
            - 2.0 * s.vel[i]
            + chase * (3.0 * s.swing[i] + 1.5 * s.swing_rate[i])
            for i in range(2)
        ]
        roll, pitch = laws.tilt_from_accel(acc[0], acc[1], 0.0)
        s = model_step(s, laws.AttitudeCommand(roll, pitch, 0.0, 1360.0), mp, dt)
        t += dt
        if last < 0 <= s.swing[0] or last > 0 >= s.swing[0]:
            crossings.append(t)
        last = s.swing[0]
        t_ns = round(t * 1e9)
        if t >= next_pose:
            next_pose += 0.01
            n, e = s.pos[0] + rng.gauss(0, 0.002), s.pos[1] + rng.gauss(0, 0.002)
            st = pendulum.push_pose(st, t_ns, n, e)
        if t >= next_frame:
            next_frame += 1.0 / fps
            an, ae = s.swing[0] + rng.gauss(0, noise), s.swing[1] + rng.gauss(0, noise)
            st = pendulum.update(st, t_ns, an, ae, p, hint)
        if len(estimates) < int(t):
            estimates.append(pendulum.estimate(st, p))
    return st, estimates, crossings


@pytest.mark.parametrize("length", [0.5, 1.0, 2.0, 3.0])
def test_length_within_5_percent_after_10_s_of_swing(length):
    # the configured length (the hint) is 20 % off: it sets only the filter's bandwidth
    _, est, _ = fly(length, 11.0, hint=1.2 * length)
    last = est[-1]
    assert last is not None and last.ready
    assert last.length_m == pytest.approx(length, rel=0.05)
    assert last.length_sd_m < 0.05 * length
    assert abs(last.damping_ratio) < 0.05  # the model's pendulum has no drag


def test_the_vehicle_chasing_its_load_is_corrected_for():
    """A vehicle that moves under its load changes the swing's period: g / omega^2 from the
    period alone is then far off; the identifier, which sees the vehicle move, is not."""
    length = 1.0
    _, est, crossings = fly(length, 12.0, chase=1.0, swing0=0.2, noise_deg=0.2, steps=False)
    _, est, _ = fly(length, 12.0, chase=1.0)
    half_periods = [b - a for a, b in itertools.pairwise(crossings)]
    omega = math.pi / (sum(half_periods[:6]) / 6)
    naive = G / omega**2
    assert abs(naive / length - 1.0) > 0.15
    ready = [e for e in est if e is not None and e.ready]
    assert ready, "no settled estimate while the swing lasted"
    assert ready[-1].length_m == pytest.approx(length, rel=0.05)


def test_a_swing_beyond_max_swing_is_left_out():
    """Two planar pendulums are not the spherical one at large swings (a 45° figure-of-eight
    swing read 6.6 % long in the simulator): such samples are not used, and the 2 s peak
    hold keeps out the low-angle samples of the same swing too."""
    st, _, _ = fly(1.0, 4.0, swing0=0.8, steps=False)  # 46°, still above 20° after 4 s
    assert st.peak_rad > math.radians(20) and st.weight == 0
    wide = pendulum.IdParams(max_swing_rad=1.0)
    st, _, _ = fly(1.0, 4.0, swing0=0.8, steps=False, params=wide)
    assert st.weight > 50


@pytest.mark.parametrize("climb_m_s, used", [(0.0, True), (0.05, True), (1.0, False)])
def test_a_climb_is_left_out(climb_m_s, used):
    """While the vehicle climbs (a take-off: the load's gravity is not g, and it may still
    be on the ground) the swing tells nothing about the cable."""
    st, p = pendulum.PendulumId(), pendulum.IdParams()
    w = math.sqrt(G / 1.0)
    for i in range(600):  # 6 s, poses at 100 Hz, frames at 33 Hz
        t = i * 0.01
        st = pendulum.push_pose(st, round(t * 1e9), 0.0, 0.0, -climb_m_s * t)
        if i % 3 == 0:
            a = 0.1 * math.cos(w * t)
            st = pendulum.update(st, round(t * 1e9), a, 0.5 * a, p, 1.0)
    assert (st.weight > 50) is used


def test_no_swing_no_estimate_and_noise_alone_does_not_fake_one():
    _, est, _ = fly(1.0, 8.0, swing0=0.0, noise_deg=0.4, steps=False)
    assert all(e is None or not e.ready for e in est)


def test_measurements_outside_the_poses_and_gaps():
    p = pendulum.IdParams()
    st = pendulum.PendulumId()
    # no pose around the capture time: nothing is taken
    assert pendulum.update(st, 1_000_000_000, 0.1, 0.0, p, 1.0) is st
    for i in range(100):
        st = pendulum.push_pose(st, i * 10_000_000, 0.0, 0.0)
    # an old pose stamp (a repeat) is ignored; the history keeps ~1.5 s
    assert pendulum.push_pose(st, 500_000_000, 1.0, 1.0) is st
    st = pendulum.update(st, 900_000_000, 0.1, 0.0, p, 1.0)
    assert st.n is not None and st.t_ns == 900_000_000
    # out of order: ignored
    assert pendulum.update(st, 800_000_000, 0.1, 0.0, p, 1.0) is st


def test_mismatch_flag_and_adapt_cable_in_the_controller():
    """The controller flags a configured cable 25 % off, and with adapt_cable its gains use
    the identified length."""
    from loadcam.control.step import StepConfig

    cfg = from_dict(Config, {"load": {"cable_length_m": 1.25}, "control": {"adapt_cable": True}})
    scfg = StepConfig.from_config(cfg)
    near = scfg.swing_for(1.0)
    assert near.cable_length_m == pytest.approx(1.0, rel=0.01)
    assert scfg.swing_for(1.003) is near  # one set of gains per 1 % of length
    assert near.k_angle != scfg.swing.k_angle
    warn = pendulum.mismatch_warning(
        pendulum.PendulumEstimate(1.0, 0.01, 0.0, math.sqrt(G), 10.0, True), 1.25, 0.1
    )
    assert "-20%" in warn and "1.25" in warn
