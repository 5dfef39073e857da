"""The pendulum identified in flight: the effective cable length and the swing's damping
from the vision estimates and the vehicle's pose, pure functions.

Model (per horizontal axis, NED; ``angle`` is the cable's tilt towards that axis as in
:mod:`loadcam.control.swing`, ``x`` the attachment point's position). The load sits at
``x + L sin(angle)`` and the cable's pull is all that moves it sideways, ``g tan(angle)``
per unit mass (its vertical acceleration neglected), so with a linear drag ``c``:

    x'' + L (sin angle)'' + c L (sin angle)' + g tan(angle) = 0

With the vehicle still this is the free pendulum, ``L = g / omega^2``; the ``x''`` term is
the correction for the vehicle's motion (a vehicle that chases its load, as the swing-free
controller makes it, shortens the apparent period: ``g / omega^2`` alone would be wrong).
No mass ratio, no thrust model: the pose says how the attachment point moved.

Identification (continuous-time least squares with a state-variable filter, e.g. Garnier
and Wang, *Identification of Continuous-time Models from Sampled Data*, 2008, ch. 2): the
same critically damped low-pass ``F(s) = wf^3 / (s + wf)^3`` is applied to ``x``, ``sin
angle`` and ``tan angle`` at each load measurement (its capture time; the vehicle's position
at that instant interpolated from the poses), which gives the filtered derivatives without
differencing noise. The regression ``s^2 F sin = -(1/L) (s^2 F x + g F tan) - c s F sin``
over both axes is solved with exponential forgetting (``forget_s``): the noisiest signal,
the filtered second derivative of the measured tilt, is the regressand, whose noise does
not bias least squares (as a regressor it pulled L down by 20-70 % at 0.4 deg of vision
noise); the length's standard error comes from the residuals. Each axis has its own
constant term: a tilt offset in the measured angle (the FC's horizon or the camera mount a
few degrees off) adds ``g offset / L`` to that axis' equation, and without it a 3° offset read
a 1 m cable as 1.6 m. Samples with less swing
than ``min_swing_rad`` are left out (noise only). Gaps longer than ``GAP_S`` restart the filters (the sums are
kept) and the first ``SETTLE_WF / wf`` seconds after a restart are not used.

The damping ratio reported is ``zeta = c / (2 omega)``, ``omega = sqrt(g / L)``: the free
pendulum's (air drag on the load), not the closed loop's.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np

from loadcam.control.laws import G

GAP_S = 0.3  # measurements further apart than this restart the filters
SETTLE_WF = 8.0  # after a restart, skip this many filter time constants (1 / wf)
FILTER_RANGE = (3.5, 6.0)  # rad/s
POSE_HISTORY_S = 1.5  # poses kept to find the vehicle's position at a capture time


CLIMB_BASE_S = 0.25  # the vertical speed is taken over this (pose noise: ~0.01 m/s)
PEAK_S = 2.0  # the swing's peak is held this long (about a period at 1 m)


@dataclass(frozen=True)
class IdParams:
    filter_rad_s: float = 0.0  # wf of the state-variable filter; 0 = the hint's frequency
    # clamped to FILTER_RANGE (a lower wf passes less vision noise into the derivatives)
    forget_s: float = 30.0  # exponential forgetting of the regression
    min_swing_rad: float = math.radians(1.0)  # below this swing amplitude: no information
    # above this one the two planar pendulums are not the spherical one (their coupling
    # grows with the amplitude squared): a 45° swing read 6.6 % long (docs/control.md)
    max_swing_rad: float = math.radians(20.0)
    # climbing or descending: the load's gravity is g minus the attachment point's vertical
    # acceleration, and a take-off lifts it off the ground (a take-off read 1 m as 1.6 m)
    max_climb_m_s: float = 0.2
    min_swing_s: float = 3.0  # swing seen at least this long before an estimate is given
    max_rel_sd: float = 0.03  # and the length's standard error below this fraction


@dataclass(frozen=True)
class _Svf:
    """``y0 = F u``, ``y1 = s F u``, ``y2 = s^2 F u`` of one signal, and the input held
    last; ``F = wf^3 / (s + wf)^3`` (third order: ``s^2 F`` still falls off at high
    frequency, so pose and vision noise are not passed through at full gain)."""

    y0: float = 0.0
    y1: float = 0.0
    y2: float = 0.0
    u: float = 0.0


def _svf_start(u: float) -> _Svf:
    return _Svf(u, 0.0, 0.0, u)


def _svf_step(f: _Svf, u_new: float, dt: float, wf: float) -> _Svf:
    """Advance ``(s + wf)^3 y = wf^3 u`` by ``dt``, exactly for an input linear from the last
    one to ``u_new``: the particular solution ``u(t) - 3 m / wf`` (``m`` the input's slope)
    plus the homogeneous part, ``exp(A dt) = exp(-wf dt) (I + M dt + M^2 dt^2 / 2)`` with
    ``M = A + wf I`` nilpotent (the pole is triple)."""
    if dt <= 0:
        return replace(f, u=u_new)
    m = (u_new - f.u) / dt
    z = (f.y0 - (f.u - 3.0 * m / wf), f.y1 - m, f.y2)
    # companion matrix of (s + wf)^3 plus wf I
    w2, w3 = wf * wf, wf * wf * wf
    mm = ((wf, 1.0, 0.0), (0.0, wf, 1.0), (-w3, -3.0 * w2, -2.0 * wf))
    mz = tuple(sum(mm[r][c] * z[c] for c in range(3)) for r in range(3))
    m2z = tuple(sum(mm[r][c] * mz[c] for c in range(3)) for r in range(3))
    decay = math.exp(-wf * dt)
    h = tuple(decay * (z[r] + dt * mz[r] + 0.5 * dt * dt * m2z[r]) for r in range(3))
    return _Svf(h[0] + u_new - 3.0 * m / wf, h[1] + m, h[2], u_new)


@dataclass(frozen=True)
class _Axis:
    x: _Svf
    s: _Svf  # sin(angle)
    t: _Svf  # tan(angle)


@dataclass(frozen=True)
class PendulumId:
    """The identifier's state: the filters per axis, the regression sums and the poses."""

    n: _Axis | None = None
    e: _Axis | None = None
    t_ns: int = 0  # capture time of the last measurement used
    settle_until_ns: int = 0
    # normal equations of [1/L, c, d_n, d_e] with forgetting: R (4 x 4, row-major), b, yy, w
    r: tuple[float, ...] = (0.0,) * 16
    b: tuple[float, ...] = (0.0,) * 4
    yy: float = 0.0
    weight: float = 0.0
    swing_s: float = 0.0  # time with the swing above min_swing_rad (used samples)
    peak_rad: float = 0.0  # the measured tilt's recent peak (held, decaying over PEAK_S)
    poses: tuple[tuple[int, float, float, float], ...] = ()  # (t_ns, n, e, d), recent


@dataclass(frozen=True)
class PendulumEstimate:
    length_m: float
    length_sd_m: float
    damping_ratio: float
    omega_rad_s: float
    swing_s: float  # how long the swing was seen (the estimate's basis)
    ready: bool  # enough swing seen and the standard error small enough


def push_pose(st: PendulumId, t_ns: int, n: float, e: float, d: float = 0.0) -> PendulumId:
    """Record the vehicle's position at ``t_ns`` (the pose's own stamp when it has one)."""
    poses = st.poses
    if poses and t_ns <= poses[-1][0]:
        return st
    cut = t_ns - round(POSE_HISTORY_S * 1e9)
    i = 0
    while i < len(poses) and poses[i][0] < cut:
        i += 1
    return replace(st, poses=(*poses[i:], (t_ns, n, e, d)))


def _pose_at(
    poses: tuple[tuple[int, float, float, float], ...], t_ns: int
) -> tuple[float, float, float] | None:
    """The position (n, e, d) at ``t_ns`` interpolated between the poses around it (None
    when it is outside them by more than 50 ms)."""
    if not poses or t_ns < poses[0][0] - 50_000_000 or t_ns > poses[-1][0] + 50_000_000:
        return None
    if t_ns <= poses[0][0]:
        return poses[0][1], poses[0][2], poses[0][3]
    for (t0, n0, e0, d0), (t1, n1, e1, d1) in itertools.pairwise(poses):
        if t0 <= t_ns <= t1:
            f = (t_ns - t0) / (t1 - t0) if t1 > t0 else 0.0
            return n0 + f * (n1 - n0), e0 + f * (e1 - e0), d0 + f * (d1 - d0)
    return poses[-1][1], poses[-1][2], poses[-1][3]


def _climb_rate(poses: tuple[tuple[int, float, float, float], ...], t_ns: int) -> float:
    """The vertical speed (m/s) over the ``CLIMB_BASE_S`` before ``t_ns`` (0 without poses
    that far back)."""
    now = _pose_at(poses, t_ns)
    before = _pose_at(poses, t_ns - round(CLIMB_BASE_S * 1e9))
    if now is None or before is None or poses[0][0] > t_ns - round(CLIMB_BASE_S * 1e9):
        return 0.0
    return (now[2] - before[2]) / CLIMB_BASE_S


def _axis_start(x: float, angle: float) -> _Axis:
    return _Axis(_svf_start(x), _svf_start(math.sin(angle)), _svf_start(math.tan(angle)))


def _axis_step(a: _Axis, x: float, angle: float, dt: float, wf: float) -> _Axis:
    return _Axis(
        _svf_step(a.x, x, dt, wf),
        _svf_step(a.s, math.sin(angle), dt, wf),
        _svf_step(a.t, math.tan(angle), dt, wf),
    )


def update(
    st: PendulumId,
    t_capture_ns: int,
    angle_n: float,
    angle_e: float,
    p: IdParams,
    length_hint_m: float,
) -> PendulumId:
    """Take one load measurement (captured at ``t_capture_ns``). ``length_hint_m`` (the
    configured cable) sets the filter's bandwidth and the frequency used to judge the swing's
    amplitude, not the estimate."""
    pos = _pose_at(st.poses, t_capture_ns)
    if pos is None or (st.n is not None and t_capture_ns <= st.t_ns):
        return st
    w_hint = math.sqrt(G / max(length_hint_m, 1e-3))
    wf = p.filter_rad_s or min(max(w_hint, FILTER_RANGE[0]), FILTER_RANGE[1])
    dt = (t_capture_ns - st.t_ns) / 1e9
    if st.n is None or st.e is None or dt > GAP_S:
        settle = t_capture_ns + round(SETTLE_WF / wf * 1e9)
        return replace(
            st,
            n=_axis_start(pos[0], angle_n),
            e=_axis_start(pos[1], angle_e),
            t_ns=t_capture_ns,
            settle_until_ns=settle,
        )
    n = _axis_step(st.n, pos[0], angle_n, dt, wf)
    e = _axis_step(st.e, pos[1], angle_e, dt, wf)
    tilt = math.hypot(angle_n, angle_e)
    peak = max(tilt, st.peak_rad * math.exp(-dt / PEAK_S))
    st = replace(st, n=n, e=e, t_ns=t_capture_ns, peak_rad=peak)
    if t_capture_ns < st.settle_until_ns:
        return st
    lam = math.exp(-dt / p.forget_s)
    r = [lam * v for v in st.r]
    b = [lam * v for v in st.b]
    yy, weight = lam * st.yy, lam * st.weight
    amp = 0.0
    for ax in (n, e):
        amp = max(amp, math.hypot(ax.s.y0, ax.s.y1 / w_hint))
    if amp < p.min_swing_rad:  # noise only: it would bias the fit, and tells nothing
        return st
    if peak > p.max_swing_rad:
        return st
    if abs(_climb_rate(st.poses, t_capture_ns)) > p.max_climb_m_s:
        return st
    for i, ax in enumerate((n, e)):
        # the noisy second derivative is the regressand (its noise does not bias the fit);
        # the regressors are the low-passed tilt plus the vehicle's acceleration, the rate,
        # and the axis' own constant (a tilt offset in the measured angle)
        y = ax.s.y2
        row = (-(ax.x.y2 + G * ax.t.y0), -ax.s.y1, float(i == 0), float(i == 1))
        for j in range(4):
            b[j] += row[j] * y
            for k in range(4):
                r[4 * j + k] += row[j] * row[k]
        yy += y * y
        weight += 1.0
    return replace(st, r=tuple(r), b=tuple(b), yy=yy, weight=weight, swing_s=st.swing_s + dt)


def estimate(st: PendulumId, p: IdParams) -> PendulumEstimate | None:
    """The length and damping from the sums, or None before any information."""
    if st.weight < 10:
        return None
    r = np.array(st.r).reshape(4, 4)
    scale = np.sqrt(np.maximum(np.diag(r), 1e-300))
    rn = r / np.outer(scale, scale)  # equilibrated: the columns' units differ a lot
    if np.linalg.cond(rn) > 1e10:
        return None
    cov = np.linalg.inv(rn) / np.outer(scale, scale)  # R^-1
    theta = cov @ np.array(st.b)
    inv_l, c = float(theta[0]), float(theta[1])
    if not inv_l > 0 or not math.isfinite(inv_l):
        return None
    length = 1.0 / inv_l
    resid = max(st.yy - float(theta @ np.array(st.b)), 0.0)
    sigma2 = resid / max(st.weight - 4.0, 1.0)
    sd = math.sqrt(sigma2 * max(float(cov[0, 0]), 0.0)) * length * length  # d(1/L) -> dL
    omega = math.sqrt(G / length)
    zeta = c / (2.0 * omega)
    ready = st.swing_s >= p.min_swing_s and sd <= p.max_rel_sd * length
    return PendulumEstimate(length, sd, zeta, omega, st.swing_s, ready)


def state_fields(
    est: PendulumEstimate | None, config_length_m: float, used_length_m: float
) -> dict[str, float | bool] | None:
    """The ``pendulum`` object of ``control/state`` (None before any estimate)."""
    if est is None:
        return None
    return {
        "length_m": round(est.length_m, 4),
        "length_sd_m": round(est.length_sd_m, 4),
        "damping_ratio": round(est.damping_ratio, 4),
        "swing_s": round(est.swing_s, 2),
        "ready": est.ready,
        "config_length_m": config_length_m,
        "used_length_m": round(used_length_m, 4),
    }


def mismatch_warning(est: PendulumEstimate, config_length_m: float, fraction: float) -> str:
    """The one-line warning when the identified length is off the configured one."""
    off = est.length_m / config_length_m - 1.0
    return (
        f"warning: the pendulum identified in flight is L = {est.length_m:.2f} m "
        f"(± {est.length_sd_m:.2f}), {off:+.0%} off load.cable_length_m = {config_length_m:g} m "
        f"(more than {fraction:.0%}); set it, or control.adapt_cable: true"
    )
