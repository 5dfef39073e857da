"""Swing estimation and swing damping (thesis §7.4, eqs 7.34-7.35), pure functions.

Swing angles here are the cable's tilt towards each earth axis, rad:
``angle_n = atan2(load_n, load_d)`` (positive when the load hangs north of the attachment
point; design.md's ``swing_rad[1]``) and ``angle_e = atan2(load_e, load_d)`` (``swing_rad[0]``).

Pendulum filter. Each horizontal axis is a linear pendulum driven by the attachment point's
acceleration ``a`` (NED, from the vehicle's thrust tilt):

    angle'' = -(g / L) angle - a / L

A Kalman filter on [angle, rate] per axis, discretised exactly for the oscillator, is
updated with each load measurement *at its capture time* (``t_capture_ns``) and predicted
forward to the loop's ``now`` through the accelerations logged since, which compensates
the camera latency and gives the swing rate, so the damping acts on the whole state and
not on one phase of it. It bridges *detection gaps* (load messages keep arriving from a
live tracker, ``valid: false``) of up to ``swing_bridge_s`` by prediction; after that it
reports no estimate and is restarted by the next measurement. A *stale stream* (no load
message at all for ``stream_timeout_s``, 3 frame periods: the tracker is gone) is never
bridged: the controller drops the estimate at once (:mod:`loadcam.control.step`).

Swing damping, ``swing_law: accel`` (the default): feedback of the filtered swing on the
acceleration command, its gains placed on the vehicle + pendulum model
(:func:`accel_gains`). ``swing_law: offset``: the setpoint moves by ``k_psl (load -
vehicle)`` (eq 7.34; added to the
trajectory in eq 7.35), here with a lead on the rate, ``k_psl L (sin angle + tau rate)``,
low-pass filtered (``swing_filter_s``) and limited in magnitude (``swing_max_offset_m``).
The defaults scale with the cable length (a rate lead fixed in the position loop's time,
the angle gain rolled off for short cables, offset limit 1.0 L; :func:`scaled_gains`); the
rule and how it was found are in docs/control.md, "The offset law".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from loadcam.config import Config
from loadcam.control.laws import G, Vec3, clamp
from loadcam.control.margins import AttitudeModel, place_pendulum
from loadcam.estimate.pendulum import predict_axis

RATE_LEAD_LOOP = 1.4  # default k_psl * tau in units of 1/omega_n = 1/sqrt(kp_xy)
ANGLE_FULL_RATIO = 2.6  # full angle gain while omega <= this * omega_n
ANGLE_ROLL_OFF = 4.0  # beyond it the angle gain falls as (ratio * omega_n / omega)^this
OFFSET_LIMIT_L = 1.0  # default offset limit in cable lengths
OUTLIER_RESTART = 3  # gated measurements in a row that restart the filter
FRAMES_STALE = 3.0  # frame periods of camera.fps after which the load (stream) is stale


@dataclass(frozen=True)
class SwingParams:
    cable_length_m: float
    gain: float  # k_psl
    rate_gain_s: float  # tau
    filter_s: float
    max_offset_m: float
    estimator: str  # "kalman" | "none"
    bridge_s: float
    meas_noise_rad: float
    process_noise: float
    load_timeout_s: float
    gate_sigma: float = 0.0
    stream_timeout_s: float = math.inf  # no load message at all for this long: no estimate
    mass_ratio: float = 0.0  # mu = load / vehicle without the load
    law: str = "offset"  # "offset" (eq 7.34 setpoint offset) | "accel" (pole placement)
    k_angle: float = 0.0  # accel law: m/s^2 per rad of swing
    k_rate: float = 0.0  # accel law: m/s^2 per rad/s of swing rate
    lead_s: float = 0.0  # the damping acts on the swing predicted this far past now
    reference: str = "absolute"  # damp the whole angle, or about the path's "equilibrium"
    shaper: str = "none"  # "none" | "zv" | "zvd": setpoint changes and trajectories
    damping_ratio: float = 0.0  # accel law: the pendulum mode's closed-loop damping
    shaper_min_cable_m: float = 0.0  # the shaper is built for at least this cable

    @property
    def effective_length_m(self) -> float:
        """The pendulum driven by the thrust tilt: ``L / (1 + mu)`` (module doc)."""
        return self.cable_length_m / (1.0 + self.mass_ratio)

    @property
    def omega(self) -> float:
        return math.sqrt(G / self.effective_length_m)

    @classmethod
    def from_config(cls, cfg: Config, cable_length_m: float | None = None) -> SwingParams:
        """The parameters for ``cfg``; ``cable_length_m`` overrides ``load.cable_length_m``
        (the length identified in flight, with ``control.adapt_cable``)."""
        c = cfg.control
        length = cfg.load.cable_length_m if cable_length_m is None else cable_length_m
        gain, rate_gain_s = scaled_gains(c.swing_gain, c.swing_rate_gain_s, length, c.kp_xy_per_s2)
        mu = mass_ratio(cfg)
        zeta = c.swing_damping_ratio
        acc = accel_gains(length, mu, c.kp_xy_per_s2, c.kd_xy_per_s, zeta)
        omega = c.fc_attitude_omega_rad_s
        if acc.zeta_pendulum > 0 and (omega is not None or c.fc_attitude_delay_s > 0):
            att = AttitudeModel(
                0.0 if omega is None else omega, c.fc_attitude_damping, c.fc_attitude_delay_s
            )
            ka, kr = place_pendulum(
                length,
                mu,
                c.kp_xy_per_s2,
                c.kd_xy_per_s,
                c.d_filter_s,
                acc.zeta_pendulum,
                att,
                c.swing_lead_s,
            )
            acc = replace(acc, k_angle=ka, k_rate=kr)
        return cls(
            cable_length_m=length,
            gain=gain,
            rate_gain_s=rate_gain_s,
            filter_s=c.swing_filter_s,
            max_offset_m=_or(c.swing_max_offset_m, OFFSET_LIMIT_L * length),
            estimator=c.swing_estimator,
            bridge_s=c.swing_bridge_s,
            meas_noise_rad=c.swing_meas_noise_rad,
            process_noise=c.swing_process_noise,
            load_timeout_s=_or(c.load_timeout_s, FRAMES_STALE / cfg.camera.fps),
            gate_sigma=c.swing_gate_sigma,
            stream_timeout_s=_or(c.load_stream_timeout_s, FRAMES_STALE / cfg.camera.fps),
            mass_ratio=mu,
            law=c.swing_law,
            k_angle=acc.k_angle * c.swing_accel_scale,
            k_rate=acc.k_rate * c.swing_accel_scale,
            lead_s=c.swing_lead_s,
            reference=c.swing_reference,
            shaper=c.swing_shaper,
            damping_ratio=acc.zeta_pendulum,
            shaper_min_cable_m=c.swing_shaper_min_cable_m,
        )


def mass_ratio(cfg: Config) -> float:
    """``mu`` = load mass / vehicle mass (``control.mass_kg`` is the vehicle with its load)."""
    vehicle = cfg.control.mass_kg - cfg.load.mass_kg
    return cfg.load.mass_kg / vehicle if vehicle > 0 else 0.0


@dataclass(frozen=True)
class AccelGains:
    k_angle: float  # m/s^2 (commanded) per rad of swing
    k_rate: float  # m/s^2 per rad/s
    zeta_position: float  # the damping ratio left to the position mode
    w_position: float  # its frequency, rad/s
    w_pendulum: float  # the pendulum mode's frequency, rad/s
    zeta_pendulum: float = 0.0  # its damping ratio (below the request when clamped)


def accel_gains(
    length_m: float, mu: float, kp: float, kd: float, zeta: float, zeta_min: float = 0.3
) -> AccelGains:
    """Swing feedback at the acceleration level, placed on the vehicle + pendulum model.

    Per axis, with the commanded acceleration ``a`` (the thrust tilt, ``g tan(tilt)``) the
    thrust that holds vehicle and load gives the vehicle ``(1 + mu) a + mu g theta`` and the
    load ``theta'' = -(1 + mu) (g/L) theta - (1 + mu) a / L``. With the position PID's
    ``a = -kp x - kd v`` plus ``k_angle theta + k_rate theta'`` the closed loop is

        s^4 + (kd' + kr'/L) s^3 + (w'^2 + kp' + ka'/L) s^2 + kd' w0^2 s + kp' w0^2

    (primes: times ``1 + mu``; ``w0^2 = g/L``, ``w'^2 = (1 + mu) g/L``). The last two
    coefficients do not depend on the swing gains: the product of the two modes' frequencies
    and the sum of their damping are fixed by the position loop. The pendulum mode keeps its
    frequency ``w'`` and gets damping ``zeta``; the position mode gets what is left
    (not below ``zeta_min``: then the pendulum's damping is lowered instead)."""
    if zeta <= 0:
        return AccelGains(0.0, 0.0, kd / (2 * math.sqrt(max(kp, 1e-9))), math.sqrt(kp), 0.0, 0.0)
    k = 1.0 + mu
    w0sq = G / length_m
    wp = math.sqrt(k * w0sq)
    kp1, kd1 = k * kp, k * kd
    w2 = wp
    w1 = math.sqrt(kp1 * w0sq) / w2
    # 2 w1 w2 (z1 w2 + z2 w1) = kd' w0^2
    budget = kd1 * w0sq / (2 * w1 * w2)
    z2 = zeta
    z1 = (budget - z2 * w1) / w2
    if z1 < zeta_min:
        z1 = zeta_min
        z2 = max((budget - z1 * w2) / w1, 0.0)
    kr1 = length_m * (2 * z1 * w1 + 2 * z2 * w2 - kd1)
    ka1 = length_m * (w1 * w1 + w2 * w2 + 4 * z1 * z2 * w1 * w2 - wp * wp - kp1)
    return AccelGains(ka1 / k, kr1 / k, z1, w1, w2, z2)


def _or(value: float | None, auto: float) -> float:
    """A config value, or its derived ("auto") value when it is None."""
    return auto if value is None else value


def scaled_gains(
    swing_gain: float, rate_gain_s: float | None, length_m: float, kp_xy_per_s2: float
) -> tuple[float, float]:
    """(k_psl, tau) for a cable of ``length_m`` under a position loop of ``kp_xy_per_s2``
    (module doc): the angle gain ``swing_gain`` rolled off where the pendulum is faster than
    ``ANGLE_FULL_RATIO`` times the loop's bandwidth, and ``tau`` (None = auto) such that the rate
    term ``k_psl tau`` is ``RATE_LEAD_LOOP / omega_n``."""
    omega = math.sqrt(G / length_m)
    omega_n = math.sqrt(max(kp_xy_per_s2, 1e-6))
    gain = swing_gain * min(1.0, (ANGLE_FULL_RATIO * omega_n / omega) ** ANGLE_ROLL_OFF)
    if rate_gain_s is None:
        rate_gain_s = RATE_LEAD_LOOP / (omega_n * gain) if gain > 0 else 0.0
    return gain, rate_gain_s


def angles_from_load(load_ned_m: tuple[float, float, float]) -> tuple[float, float] | None:
    """(angle_n, angle_e) of a load vector, or None when the load is not below the
    attachment point (d <= 0: not a hanging load)."""
    n, e, d = load_ned_m
    if not d > 0:
        return None
    return math.atan2(n, d), math.atan2(e, d)


# --------------------------------------------------------------------------- the filter


@dataclass(frozen=True)
class AxisFilter:
    angle: float
    rate: float
    p00: float
    p01: float
    p11: float


@dataclass(frozen=True)
class SwingEstimate:
    angle_n: float
    angle_e: float
    rate_n: float
    rate_e: float
    age_s: float  # time since the last measurement's capture
    bridged: bool  # no measurement within the load timeout: prediction only


@dataclass(frozen=True)
class SwingFilter:
    n: AxisFilter | None = None
    e: AxisFilter | None = None
    t_ns: int = 0  # time of the filter state (capture time of the last measurement)
    # (t_ns, a_n, a_e): attachment-point acceleration, held from each stamp to the next
    inputs: tuple[tuple[int, float, float], ...] = field(default_factory=tuple)
    outliers: int = 0  # measurements rejected in a row by the innovation gate


def _predict(f: AxisFilter, dt: float, accel: float, p: SwingParams) -> AxisFilter:
    if dt <= 0:
        return f
    x = predict_axis(
        (f.angle, f.rate, f.p00, f.p01, f.p11),
        p.omega,
        -accel / p.effective_length_m,
        dt,
        p.process_noise,
    )
    return AxisFilter(*x)


def _update(f: AxisFilter, meas: float, p: SwingParams) -> AxisFilter:
    r = p.meas_noise_rad**2
    s = f.p00 + r
    k0, k1 = f.p00 / s, f.p01 / s
    innov = meas - f.angle
    return AxisFilter(
        f.angle + k0 * innov,
        f.rate + k1 * innov,
        (1 - k0) * f.p00,
        (1 - k0) * f.p01,
        f.p11 - k1 * f.p01,
    )


def _start(meas: float, p: SwingParams) -> AxisFilter:
    rate_sd = 0.3 * p.omega  # a swing of up to ~0.3 rad amplitude
    return AxisFilter(meas, 0.0, p.meas_noise_rad**2, 0.0, rate_sd**2)


def _propagate(
    flt: SwingFilter, t_to: int, p: SwingParams
) -> tuple[AxisFilter | None, AxisFilter | None]:
    n, e = flt.n, flt.e
    if n is None or e is None:
        return n, e
    t = flt.t_ns
    a_n = a_e = 0.0
    inputs = flt.inputs
    i = 0
    # the input in force at t: the last stamp at or before it
    while i < len(inputs) and inputs[i][0] <= t:
        a_n, a_e = inputs[i][1], inputs[i][2]
        i += 1
    while t < t_to:
        t_next = inputs[i][0] if i < len(inputs) and inputs[i][0] < t_to else t_to
        dt = (t_next - t) / 1e9
        n, e = _predict(n, dt, a_n, p), _predict(e, dt, a_e, p)
        t = t_next
        if i < len(inputs) and inputs[i][0] <= t:
            a_n, a_e = inputs[i][1], inputs[i][2]
            i += 1
    return n, e


def _prune(inputs: tuple[tuple[int, float, float], ...], t_ns: int) -> tuple:
    keep_from = 0
    for i, item in enumerate(inputs):
        if item[0] <= t_ns:
            keep_from = i
    return inputs[keep_from:]


def push_accel(
    flt: SwingFilter, t_ns: int, a_n: float, a_e: float, max_len: int = 2000
) -> SwingFilter:
    """Record the attachment point's acceleration at loop time ``t_ns``."""
    inputs = (*flt.inputs, (t_ns, a_n, a_e))
    if len(inputs) > max_len:
        inputs = inputs[-max_len:]
    return replace(flt, inputs=inputs)


def measure(
    flt: SwingFilter, t_capture_ns: int, angle_n: float, angle_e: float, p: SwingParams
) -> tuple[SwingFilter, str | None]:
    """Fuse one load measurement taken at ``t_capture_ns``. Returns the new filter and a
    reject reason (``out_of_order``, ``outlier``) or None.

    A measurement after a gap longer than the bridge time restarts the filter. One whose
    innovation is beyond ``gate_sigma`` standard deviations (a false detection) is refused,
    unless ``OUTLIER_RESTART`` come in a row: then the filter, not the camera, is wrong, and
    it restarts at the measurement."""
    if flt.n is not None and t_capture_ns <= flt.t_ns:
        return flt, "out_of_order"
    if (
        flt.n is None
        or flt.e is None
        or (t_capture_ns - flt.t_ns) / 1e9 > p.bridge_s + p.load_timeout_s
    ):
        n, e = _start(angle_n, p), _start(angle_e, p)
    else:
        n0, e0 = _propagate(flt, t_capture_ns, p)
        assert n0 is not None and e0 is not None
        if p.gate_sigma > 0 and (
            _normalised_innovation(n0, angle_n, p) > p.gate_sigma
            or _normalised_innovation(e0, angle_e, p) > p.gate_sigma
        ):
            if flt.outliers + 1 < OUTLIER_RESTART:
                return replace(flt, outliers=flt.outliers + 1), "outlier"
            n, e = _start(angle_n, p), _start(angle_e, p)
        else:
            n, e = _update(n0, angle_n, p), _update(e0, angle_e, p)
    return SwingFilter(n, e, t_capture_ns, _prune(flt.inputs, t_capture_ns)), None


def _normalised_innovation(f: AxisFilter, meas: float, p: SwingParams) -> float:
    return abs(meas - f.angle) / math.sqrt(f.p00 + p.meas_noise_rad**2)


def estimate(flt: SwingFilter, now_ns: int, p: SwingParams) -> SwingEstimate | None:
    """The swing predicted to ``now_ns``, or None when there is no measurement within the
    load timeout plus the bridge time (or none yet)."""
    if flt.n is None or flt.e is None:
        return None
    age = (now_ns - flt.t_ns) / 1e9
    if age > p.load_timeout_s + p.bridge_s:
        return None
    n, e = _propagate(flt, max(now_ns, flt.t_ns), p)
    assert n is not None and e is not None
    return SwingEstimate(n.angle, e.angle, n.rate, e.rate, age, age > p.load_timeout_s)


def raw_estimate(
    angles: tuple[float, float] | None, age_s: float, p: SwingParams
) -> SwingEstimate | None:
    """The thesis' estimator-free form: the last measured angles while fresh, no rate."""
    if angles is None or age_s > p.load_timeout_s:
        return None
    return SwingEstimate(angles[0], angles[1], 0.0, 0.0, age_s, False)


# --------------------------------------------------------------------------- damping


@dataclass(frozen=True)
class OffsetState:
    n: float = 0.0
    e: float = 0.0


def offset_step(
    state: OffsetState, est: SwingEstimate | None, p: SwingParams, dt: float
) -> OffsetState:
    """Eq 7.34/7.35 setpoint offset (m, north and east): ``k_psl L (sin angle + tau rate)``
    with no estimate giving 0, magnitude-limited, then first-order filtered so a swing term
    switching on or off never steps the setpoint."""
    if est is None or p.gain <= 0:
        tn = te = 0.0
    else:
        length = p.cable_length_m
        tn = p.gain * length * (math.sin(est.angle_n) + p.rate_gain_s * est.rate_n)
        te = p.gain * length * (math.sin(est.angle_e) + p.rate_gain_s * est.rate_e)
        mag = math.hypot(tn, te)
        if mag > p.max_offset_m:
            tn, te = tn * p.max_offset_m / mag, te * p.max_offset_m / mag
    alpha = 1.0 if p.filter_s <= 0 else clamp(dt / (p.filter_s + dt), 0.0, 1.0)
    return OffsetState(state.n + alpha * (tn - state.n), state.e + alpha * (te - state.e))


# --------------------------------------------------------------------------- accel law


@dataclass(frozen=True)
class Equilibrium:
    """The swing a load carried along the reference path has (rad, rad/s): it leans against
    the path's acceleration, ``tan(angle) = -a / g``. Zero while holding a point."""

    angle_n: float = 0.0
    angle_e: float = 0.0
    rate_n: float = 0.0
    rate_e: float = 0.0


HOLD = Equilibrium()


def equilibrium(acc: Vec3, jerk: Vec3) -> Equilibrium:
    """The lean for a path acceleration ``acc`` and its rate for the jerk (NED)."""
    an, ae = acc[0], acc[1]
    cn, ce = 1.0 / (1.0 + (an / G) ** 2), 1.0 / (1.0 + (ae / G) ** 2)
    return Equilibrium(-math.atan(an / G), -math.atan(ae / G), -cn * jerk[0] / G, -ce * jerk[1] / G)


@dataclass(frozen=True)
class DampState:
    """The acceleration law's output fades in and out over ``swing_filter_s`` (so switching
    the damping on or off never steps the command): ``engage`` in 0..1 and the last term."""

    engage: float = 0.0
    a_n: float = 0.0
    a_e: float = 0.0


def accel_step(
    state: DampState,
    est: SwingEstimate | None,
    p: SwingParams,
    dt: float,
    eq: Equilibrium = HOLD,
) -> tuple[DampState, tuple[float, float]]:
    """The swing feedback at the acceleration level (:func:`accel_gains`): ``k_angle
    (angle - eq) + k_rate (rate - eq rate)`` per axis, NED m/s^2, added to the position
    loop's acceleration command. No estimate: the last term fades out."""
    fade = 1.0 if p.filter_s <= 0 else clamp(dt / p.filter_s, 0.0, 1.0)
    if est is None:
        engage = max(state.engage - fade, 0.0)
        a_n, a_e = state.a_n, state.a_e
    else:
        engage = min(state.engage + fade, 1.0)
        a_n = p.k_angle * (est.angle_n - eq.angle_n) + p.k_rate * (est.rate_n - eq.rate_n)
        a_e = p.k_angle * (est.angle_e - eq.angle_e) + p.k_rate * (est.rate_e - eq.rate_e)
    new = DampState(engage, a_n, a_e)
    return new, (engage * a_n, engage * a_e)


def predict(flt: SwingFilter, now_ns: int, p: SwingParams) -> SwingEstimate | None:
    """:func:`estimate` predicted ``lead_s`` further (the attitude loop's lag: the command
    acts that much later), the acceleration held at its last value."""
    est = estimate(flt, now_ns, p)
    if est is None or p.lead_s <= 0:
        return est
    n, e = _propagate(flt, max(now_ns, flt.t_ns) + round(p.lead_s * 1e9), p)
    assert n is not None and e is not None
    return SwingEstimate(n.angle, e.angle, n.rate, e.rate, est.age_s, est.bridged)


# --------------------------------------------------------------------------- input shaping

SHAPERS = ("none", "zv", "zvd")


def shaper_impulses(kind: str, omega: float, zeta: float) -> tuple[tuple[float, float], ...]:
    """(time s, weight) of a ZV or ZVD input shaper for a mode of natural frequency
    ``omega`` and damping ``zeta`` (Singer and Seering 1990); the weights sum to 1.
    ``none``: one impulse at 0. ZVD keeps the residual under 5 % for a frequency up to
    about 10 % off (a cable length 20 % off); ZV is shorter but keeps it only to ~3 %."""
    if kind == "none" or omega <= 0:
        return ((0.0, 1.0),)
    z = clamp(zeta, 0.0, 0.9)
    root = math.sqrt(1.0 - z * z)
    k = math.exp(-z * math.pi / root)
    half = math.pi / (omega * root)  # half the damped period
    if kind == "zv":
        return ((0.0, 1.0 / (1.0 + k)), (half, k / (1.0 + k)))
    if kind == "zvd":
        d = (1.0 + k) ** 2
        return ((0.0, 1.0 / d), (half, 2.0 * k / d), (2.0 * half, k * k / d))
    raise ValueError(f"shaper must be one of {', '.join(SHAPERS)}, got {kind!r}")


def shaper_of(p: SwingParams) -> tuple[tuple[float, float], ...]:
    """The shaper for the mode the setpoint excites: the pendulum under the damping law
    (accel: its closed-loop frequency and damping), else the free pendulum — for a cable
    of at least ``shaper_min_cable_m``: a short cable's shaper is too short to smooth a
    trajectory, whose lean then dominates the swing (docs/control.md)."""
    length = max(p.cable_length_m, p.shaper_min_cable_m)
    omega = math.sqrt(G * (1.0 + p.mass_ratio) / length)
    if p.law == "accel" and p.damping_ratio > 0:
        return shaper_impulses(p.shaper, omega, p.damping_ratio)
    return shaper_impulses(p.shaper, omega, 0.0)


def shaped_fraction(impulses: tuple[tuple[float, float], ...], t_s: float) -> float:
    """How much of a setpoint step the shaped reference has made at ``t_s`` after it
    (exactly 1 from the last impulse on)."""
    if t_s >= impulses[-1][0]:
        return 1.0
    return sum(w for ti, w in impulses if ti <= t_s)
