"""The pendulum filter (latency compensation, gap bridging) and swing damping (eqs 7.34-7.35)."""

from __future__ import annotations

import math
import random
from dataclasses import replace

import pytest

from loadcam.config import Config, from_dict
from loadcam.control import laws, swing
from loadcam.control.model import ModelParams, ModelState, model_step

G = laws.G


def params(load=None, **control):
    return swing.SwingParams.from_config(
        from_dict(Config, {"control": control, "load": load or {}})
    )


def free_swing(t, amp=0.2, length=1.0):
    w = math.sqrt(G / length)
    return amp * math.cos(w * t), -amp * w * math.sin(w * t)


def run_filter(p, seconds, latency_s=0.06, fps=30.0, noise=0.01, gap=None, seed=1):
    """Feed a free pendulum (about north, small swing east) through the filter as the
    tracker would: frames at ``fps``, each arriving ``latency_s`` after capture."""
    rng = random.Random(seed)
    flt = swing.SwingFilter()
    pending = []
    next_frame = 0.0
    dt = 0.01
    t = 0.0
    last_raw = None
    errs, raw_errs = [], []
    while t < seconds:
        if t >= next_frame:
            if gap is None or not (gap[0] <= t < gap[1]):
                a, _ = free_swing(t)
                pending.append((t, a + rng.gauss(0, noise), 0.5 * a + rng.gauss(0, noise)))
            next_frame += 1.0 / fps
        while pending and pending[0][0] + latency_s <= t:
            tc, an, ae = pending.pop(0)
            flt, reason = swing.measure(flt, int(tc * 1e9), an, ae, p)
            assert reason is None
            last_raw = an
        flt = swing.push_accel(flt, int(t * 1e9), 0.0, 0.0)
        est = swing.estimate(flt, int(t * 1e9), p)
        truth = free_swing(t)
        if t > 2.0 and est is not None:
            errs.append((est.angle_n - truth[0], est.rate_n - truth[1], est.bridged))
            raw_errs.append(last_raw - truth[0])
        t += dt
    return flt, errs, raw_errs


def rms(xs):
    return math.sqrt(sum(x * x for x in xs) / len(xs))


def test_filter_compensates_latency_and_estimates_rate():
    p = params()
    _, errs, raw = run_filter(p, 8.0)
    angle_rms = rms([e[0] for e in errs])
    rate_rms = rms([e[1] for e in errs])
    # the raw, 60 ms + up to 33 ms old measurement is off by ~0.05 rad RMS at this swing
    assert rms(raw) > 0.03
    assert angle_rms < 0.015  # about the 0.01 rad measurement noise
    assert angle_rms < 0.4 * rms(raw)
    w = math.sqrt(G)
    assert rate_rms < 0.15 * 0.2 * w  # within 15 % of the swing's peak rate


def test_filter_bridges_a_short_gap_then_gives_up():
    p = params(swing_bridge_s=0.3)  # load timeout: 3 frames at 30 fps = 0.1 s
    _, errs, _ = run_filter(p, 6.0, gap=(4.0, 4.3))
    bridged = [e for e in errs if e[2]]
    assert bridged, "the gap was not bridged"
    assert max(abs(e[0]) for e in bridged) < 0.05  # prediction still close to the truth
    # a longer gap: no estimate after timeout + bridge
    flt, _, _ = run_filter(p, 4.0)
    last = flt.t_ns
    assert swing.estimate(flt, last + int(0.39e9), p) is not None
    assert swing.estimate(flt, last + int(0.41e9), p) is None
    # and the next measurement restarts it cleanly
    flt2, reason = swing.measure(flt, last + int(1e9), 0.05, 0.0, p)
    assert reason is None and flt2.n is not None and flt2.n.angle == 0.05 and flt2.n.rate == 0.0


def test_filter_uses_the_vehicle_acceleration():
    """A vehicle accelerating north sets a still load swinging; the filter predicts that
    swing through a 2 s gap from the logged acceleration alone."""
    p = params(swing_bridge_s=2.0, load={"mass_kg": 0.0})
    m = ModelParams(mass_ratio=0.0, attitude_lag_s=0.0)
    s = ModelState()
    flt = swing.SwingFilter()
    dt = 0.01
    for i in range(300):
        t_ns = int(i * dt * 1e9)
        accel = 1.0 if 100 <= i < 200 else 0.0
        pitch = -math.atan(accel / G)
        s = model_step(s, laws.AttitudeCommand(0, pitch, 0, 1360), m, dt)
        a_n, a_e = laws.accel_from_tilt(s.roll, s.pitch, 0.0)
        flt = swing.push_accel(flt, t_ns, a_n, a_e)
        if i < 100 and i % 3 == 0:  # measurements only while at rest
            flt, _ = swing.measure(flt, t_ns, s.swing[0], s.swing[1], p)
    est = swing.estimate(flt, int(299 * dt * 1e9), p)
    assert est is not None and est.bridged
    assert abs(s.swing[0]) > 0.05  # it swings (it hung still before the acceleration)
    assert est.angle_n == pytest.approx(s.swing[0], abs=0.01)
    assert est.rate_n == pytest.approx(s.swing_rate[0], abs=0.03)


def test_out_of_order_and_angles():
    p = params()
    flt, _ = swing.measure(swing.SwingFilter(), 2_000_000_000, 0.1, 0.0, p)
    same, reason = swing.measure(flt, 1_999_000_000, 0.2, 0.0, p)
    assert reason == "out_of_order" and same is flt
    assert swing.angles_from_load((0.0, 0.0, -1.0)) is None  # above the attachment point
    an, ae = swing.angles_from_load((0.5, -0.2, 0.8))
    assert (an, ae) == pytest.approx((math.atan2(0.5, 0.8), math.atan2(-0.2, 0.8)))


def test_offset_limited_filtered_and_switching_off_is_smooth():
    p = params(swing_filter_s=0.1, swing_gain=1.0, swing_max_offset_m=0.5)
    est = swing.SwingEstimate(0.7, 0.0, 0.0, 0.0, 0.0, False)  # a wild swing: 0.64 m
    off = swing.OffsetState()
    off = swing.offset_step(off, est, p, 0.01)
    assert off.n == pytest.approx(0.01 / 0.11 * 0.5)  # filtered towards the 0.5 m limit
    for _ in range(500):
        off = swing.offset_step(off, est, p, 0.01)
    assert off.n == pytest.approx(p.max_offset_m)
    assert params().max_offset_m == pytest.approx(1.0)  # default: 1.0 * L
    nxt = swing.offset_step(off, None, p, 0.01)  # estimate lost: decays, no step
    assert 0 < off.n - nxt.n < 0.1 * off.n
    # eq 7.34 in small angles: k_psl * L * angle (no rate)
    small = swing.SwingEstimate(0.05, -0.02, 0.0, 0.0, 0.0, False)
    p0 = replace(p, filter_s=0.0)
    o = swing.offset_step(swing.OffsetState(), small, p0, 0.01)
    assert (o.n, o.e) == pytest.approx((math.sin(0.05), math.sin(-0.02)))


def test_defaults_scale_with_cable_length():
    # the offset law's scaling, at the position loop it was tuned with (kp_xy 1.5)
    def at(length):
        cfg = {"load": {"cable_length_m": length}, "control": {"kp_xy_per_s2": 1.5}}
        return swing.SwingParams.from_config(from_dict(Config, cfg))

    short, long = at(0.5), at(2.0)
    # the rate term k_psl * tau is one lead in the position loop's time, whatever L is
    assert long.gain * long.rate_gain_s == pytest.approx(short.gain * short.rate_gain_s)
    assert long.gain * long.rate_gain_s == pytest.approx(1.4 / math.sqrt(1.5))
    # the angle gain is rolled off where the pendulum outruns the loop (omega > 2.6 omega_n)
    assert long.gain == pytest.approx(2.0) and short.gain < 0.3 * long.gain
    assert long.max_offset_m / short.max_offset_m == pytest.approx(4.0)  # 1.0 L
    assert short.load_timeout_s == pytest.approx(0.1)  # 3 frames at camera.fps 30


def fly_swinging(swing_free, length=1.0, seconds=14.0, estimator="kalman"):
    """A 1 m step with the load attached; the camera sees it at 30 fps with 60 ms latency."""
    cfg = from_dict(
        Config,
        {
            "load": {"cable_length_m": length},
            "control": {"swing_estimator": estimator, "swing_gain": 1.0 if swing_free else 0.0},
        },
    )
    lp = laws.ControlParams.from_config(cfg.control)
    sp = swing.SwingParams.from_config(cfg)
    mp = ModelParams(cable_length_m=length)
    s, st, flt, off = ModelState(), laws.ControlState(), swing.SwingFilter(), swing.OffsetState()
    dt, frames, late = 0.01, [], []
    last_raw = None
    for i in range(int(seconds / dt)):
        t_ns = i * 10_000_000
        if i % 3 == 0:
            frames.append((t_ns, s.swing))
        while frames and frames[0][0] + 60_000_000 <= t_ns:
            tc, (an, ae) = frames.pop(0)
            flt, _ = swing.measure(flt, tc, an, ae, sp)
            last_raw = (tc, (an, ae))
        if estimator == "kalman":
            est = swing.estimate(flt, t_ns, sp)
        else:
            age = 1e9 if last_raw is None else (t_ns - last_raw[0]) / 1e9
            est = swing.raw_estimate(last_raw[1] if last_raw else None, age, sp)
        off = swing.offset_step(off, est, sp, dt)
        target = laws.Target((1.0 + off.n, off.e, 0.0))
        st, cmd = laws.step(st, target, laws.Measured(s.pos, s.vel, s.roll, s.pitch, 0.0), lp, dt)
        s = model_step(s, cmd, mp, dt)
        a_n, a_e = laws.accel_from_tilt(s.roll, s.pitch, 0.0)
        flt = swing.push_accel(flt, t_ns, a_n, a_e)
        if i * dt > 7.0:
            late.append(abs(s.swing[0]))
    return max(late), s


@pytest.mark.parametrize("length", [1.0, 2.0])
def test_swing_free_damps_the_swing_after_a_step(length):
    plain, _ = fly_swinging(False, length)
    damped, s = fly_swinging(True, length)
    assert plain > math.radians(1.5)  # it does swing without the swing term
    assert damped < plain / 3
    assert s.pos[0] == pytest.approx(1.0, abs=0.05)  # and still gets there


def test_thesis_form_without_estimator_suffers_from_latency():
    """Eq 7.34 on the raw, 60-93 ms old angle (no filter) does worse than no swing term at
    this gain; the filter's prediction to now and its rate make the difference."""
    plain, _ = fly_swinging(False)
    raw, _ = fly_swinging(True, estimator="none")
    kalman, _ = fly_swinging(True)
    assert kalman < plain / 3
    assert kalman < raw / 3


def test_false_detection_is_gated_and_a_real_change_restarts():
    p = params(swing_gate_sigma=6.0)
    flt, _, _ = run_filter(p, 3.0, noise=0.005)
    before = swing.estimate(flt, flt.t_ns + 10_000_000, p)
    t = flt.t_ns
    # a blob elsewhere in the image: 0.5 rad off, refused, the estimate untouched
    gated, reason = swing.measure(flt, t + 33_000_000, before.angle_n + 0.5, 0.0, p)
    assert reason == "outlier" and gated.outliers == 1 and gated.n == flt.n
    # three in a row: the filter is the one that is wrong; it restarts there
    f2 = gated
    for i in (2, 3):
        f2, reason = swing.measure(f2, t + i * 33_000_000, 0.6, 0.0, p)
    assert reason is None and f2.n.angle == 0.6 and f2.outliers == 0
    # off: the same measurement is fused
    p0 = params(swing_gate_sigma=0.0)
    fused, reason = swing.measure(flt, t + 33_000_000, before.angle_n + 0.5, 0.0, p0)
    assert reason is None and fused.n.angle > flt.n.angle + 0.2


# --------------------------------------------------------------------------- accel law


def _closed_loop_poles(length, mu, kp, kd, g):
    """Eigenvalues of the vehicle + pendulum model (module doc of accel_gains) under the
    PD and the placed swing gains, as (frequency, damping ratio) pairs."""
    import numpy as np

    k = 1.0 + mu
    a = np.zeros((4, 4))
    a[0, 1] = 1.0
    a[1] = [-k * kp, -k * kd, k * g.k_angle + mu * G, k * g.k_rate]
    a[2, 3] = 1.0
    a[3] = [k * kp / length, k * kd / length, -k * (G + g.k_angle) / length, -k * g.k_rate / length]
    ev = [e for e in np.linalg.eigvals(a) if e.imag >= 0]
    return sorted((abs(e), -e.real / abs(e)) for e in ev)


@pytest.mark.parametrize("length", [0.5, 1.0, 2.0, 3.0])
def test_accel_gains_place_the_pendulum_mode(length):
    mu, kp, kd = 0.176, 1.5, 2.0
    g = swing.accel_gains(length, mu, kp, kd, 0.4)
    poles = _closed_loop_poles(length, mu, kp, kd, g)
    wp = math.sqrt((1 + mu) * G / length)
    pend = min(poles, key=lambda p: abs(p[0] - wp))
    assert pend[0] == pytest.approx(wp, rel=1e-6) and pend[1] == pytest.approx(0.4, abs=1e-6)
    other = next(p for p in poles if p is not pend)
    assert other[1] == pytest.approx(g.zeta_position, abs=1e-6) and other[1] >= 0.3
    # without the swing gains the pendulum is undamped
    none = _closed_loop_poles(length, mu, kp, kd, swing.accel_gains(length, mu, kp, kd, 0.0))
    assert min(p[1] for p in none) < 0.1


def test_accel_gains_keep_the_position_mode_damped():
    """Asking too much damping of a long pendulum takes it from the position mode only
    down to zeta_min; the pendulum then gets what is left."""
    g = swing.accel_gains(20.0, 0.176, 1.5, 2.0, 1.0)
    assert g.zeta_position == pytest.approx(0.3) and 0 < g.zeta_pendulum < 1.0


@pytest.mark.parametrize("kind", ["zv", "zvd"])
def test_shaper_cancels_the_mode_and_tolerates_a_wrong_frequency(kind):
    """A shaped step leaves (almost) no oscillation of the mode it was built for; ZVD also
    for a pendulum 10 % off in frequency (a cable 20 % off)."""
    omega, zeta = 3.0, 0.05

    def residual(shaper, w):
        wd = w * math.sqrt(1 - zeta**2)
        c = sum(a * math.exp(zeta * w * t) * math.cos(wd * t) for t, a in shaper)
        s = sum(a * math.exp(zeta * w * t) * math.sin(wd * t) for t, a in shaper)
        return math.hypot(c, s) * math.exp(-zeta * w * shaper[-1][0])

    imp = swing.shaper_impulses(kind, omega, zeta)
    assert sum(a for _, a in imp) == pytest.approx(1.0)
    assert residual(imp, omega) < 1e-9
    assert residual(((0.0, 1.0),), omega) == pytest.approx(1.0)
    off = residual(imp, omega * 1.1)
    assert off < (0.05 if kind == "zvd" else 0.2)
    assert swing.shaped_fraction(imp, -0.1) == 0 and swing.shaped_fraction(imp, 100) == 1.0
    with pytest.raises(ValueError, match="shaper must be one of"):
        swing.shaper_impulses("zvdd", omega, zeta)


def test_equilibrium_is_the_lean_of_the_path():
    eq = swing.equilibrium((G, 0.0, 0.0), (0.0, 1.0, 0.0))
    assert eq.angle_n == pytest.approx(-math.pi / 4)  # 1 g north: the load hangs 45° south
    assert eq.angle_e == 0.0 and eq.rate_e == pytest.approx(-1.0 / G)


def test_accel_term_fades_in_and_out():
    p = params(swing_law="accel", swing_filter_s=0.1)
    est = swing.SwingEstimate(0.1, 0.0, 0.0, 0.0, 0.0, False)
    st, a = swing.accel_step(swing.DampState(), est, p, 0.01)
    assert a[0] == pytest.approx(0.1 * 0.1 * p.k_angle) and a[1] == 0.0
    for _ in range(20):
        st, a = swing.accel_step(st, est, p, 0.01)
    assert a[0] == pytest.approx(0.1 * p.k_angle)  # chases the load north
    st, a2 = swing.accel_step(st, None, p, 0.01)  # estimate lost: fades, no step
    assert 0 < a2[0] < a[0] and a2[0] == pytest.approx(0.9 * a[0])


def test_filter_mass_ratio_effective_length():
    """The tilt that holds vehicle and load accelerates the vehicle (1 + mu) times harder,
    so the filter's pendulum is L / (1 + mu) (the simulator's coupled period)."""
    p = params(load={"mass_kg": 0.126})
    assert p.mass_ratio == pytest.approx(0.126 / (0.84 - 0.126))
    assert p.omega == pytest.approx(math.sqrt(G * (1 + p.mass_ratio) / 1.0))


def test_a_short_cable_gets_the_shaper_of_the_minimum_cable():
    """swing_shaper_min_cable_m (1 m): a 0.5 m cable's shaper is the 1 m one (the same
    closed-loop damping), so it spans the 1 m pendulum's period; 0 gives its own."""
    short = swing.SwingParams.from_config(from_dict(Config, {}), 0.5)
    one = swing.SwingParams.from_config(from_dict(Config, {}), 1.0)
    own = swing.SwingParams.from_config(
        from_dict(Config, {"control": {"swing_shaper_min_cable_m": 0.0}}), 0.5
    )

    def flat(impulses):
        return [v for pair in impulses for v in pair]

    w1 = math.sqrt(G * (1 + one.mass_ratio) / 1.0)
    want = flat(swing.shaper_impulses("zvd", w1, short.damping_ratio))
    assert flat(swing.shaper_of(short)) == pytest.approx(want)
    assert swing.shaper_of(own)[-1][0] < 0.75 * swing.shaper_of(short)[-1][0]
    want = flat(swing.shaper_impulses("zvd", w1, one.damping_ratio))
    assert flat(swing.shaper_of(one)) == pytest.approx(want)
