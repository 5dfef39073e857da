"""Position controller with dynamic inversion (thesis §4.3, eqs 4.13-4.22), pure functions.

Frames and signs (docs/design.md §2): positions and accelerations in NED (x north, y east,
z down), attitude in loadcam's convention (roll positive right side down, pitch positive
nose UP, yaw clockwise from north). Thrust points along body -z, so for small angles the
horizontal acceleration in the heading frame (forward, right) is

    a_fwd = -g * pitch          a_right = g * roll

and with a_fwd = cos(yaw) a_n + sin(yaw) a_e, a_right = -sin(yaw) a_n + cos(yaw) a_e the
inversion (eq 4.15 written for NED/FRD) is

    pitch_des = -(cos(yaw) a_n + sin(yaw) a_e) / g
    roll_des  =  (-sin(yaw) a_n + cos(yaw) a_e) / g

RC edge (eq 4.16): 1000..2000 µs spans -max_angle..+max_angle; roll high = roll right,
pitch high = nose DOWN, so ``pitch_us = 1500 - pitch * 500 / max_angle``. Throttle (eqs
4.19-4.20, with z down): ``u = u0 + (u_hover - u0) (g - a_d) / (g cos(roll) cos(pitch))``;
the mass cancels between 4.19 and 4.20. Yaw (eqs 4.21-4.22): a rate command,
``yaw_us = 1500 + rate * 500 / max_yaw_rate``.

No I/O, clocks or globals: ``step(state, target, measured, params, dt) -> (state, command)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from loadcam.config import ControlConfig

G = 9.80665
RC_MID_US = 1500.0
RC_MIN_US = 1000.0
RC_MAX_US = 2000.0

Vec3 = tuple[float, float, float]


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def wrap_pi(a: float) -> float:
    """An angle in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


# --------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class AxisGains:
    kp: float  # m/s^2 per m
    ki: float  # m/s^2 per m.s
    kd: float  # m/s^2 per m/s
    i_limit: float  # largest |ki * integral|, m/s^2
    i_zone: float = 0.0  # integrate only while |error| < i_zone (m); 0 = always


@dataclass(frozen=True)
class ControlParams:
    """Everything the laws need, in SI units (built once from the config)."""

    xy: AxisGains
    z: AxisGains
    kp_yaw: float
    d_filter_s: float
    max_angle_rad: float  # eq 4.16 span (the FC's angle-mode limit)
    max_yaw_rate_rad_s: float  # eq 4.22 span
    max_tilt_rad: float  # command limit, <= max_angle_rad
    max_tilt_rate_rad_s: float
    max_accel_z: float
    hover_throttle_us: float
    min_throttle_us: float  # u0 of eqs 4.19-4.20
    max_throttle_us: float
    max_throttle_rate_us_s: float

    @classmethod
    def from_config(cls, c: ControlConfig) -> ControlParams:
        max_angle = math.radians(c.max_angle_deg)
        return cls(
            xy=AxisGains(
                c.kp_xy_per_s2, c.ki_xy_per_s3, c.kd_xy_per_s, c.i_limit_xy_m_s2, c.i_zone_xy_m
            ),
            z=AxisGains(c.kp_z_per_s2, c.ki_z_per_s3, c.kd_z_per_s, c.i_limit_z_m_s2),
            kp_yaw=c.kp_yaw_per_s,
            d_filter_s=c.d_filter_s,
            max_angle_rad=max_angle,
            max_yaw_rate_rad_s=math.radians(c.max_yaw_rate_deg_s),
            max_tilt_rad=min(math.radians(c.max_tilt_deg), max_angle),
            max_tilt_rate_rad_s=math.radians(c.max_tilt_rate_deg_s),
            max_accel_z=c.max_accel_z_m_s2,
            hover_throttle_us=c.hover_throttle_us,
            min_throttle_us=c.min_throttle_us,
            max_throttle_us=c.max_throttle_us,
            max_throttle_rate_us_s=c.max_throttle_rate_us_s,
        )


# --------------------------------------------------------------------------- data


@dataclass(frozen=True)
class Target:
    """Where the vehicle should be: position, and feed-forward velocity and acceleration."""

    pos: Vec3
    yaw: float = 0.0
    vel: Vec3 = (0.0, 0.0, 0.0)
    acc: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Measured:
    """Vehicle state: NED position (m), velocity (m/s) when the pose source gives it, and
    attitude (rad, loadcam convention)."""

    pos: Vec3
    vel: Vec3 | None
    roll: float
    pitch: float
    yaw: float


@dataclass(frozen=True)
class AxisState:
    integral: float = 0.0  # of the position error, m.s
    rate: float = 0.0  # filtered measured rate, m/s
    last: float | None = None  # last measurement (for a rate by difference)
    saturated: int = 0  # -1, 0, +1: the last output was limited in that direction


@dataclass(frozen=True)
class AttitudeCommand:
    roll: float  # rad
    pitch: float  # rad, loadcam convention (nose up +)
    yaw_rate: float  # rad/s, clockwise +
    throttle_us: float
    acc_des: Vec3 = (0.0, 0.0, 0.0)  # desired acceleration, NED m/s^2 (for logs)


@dataclass(frozen=True)
class ControlState:
    axes: tuple[AxisState, AxisState, AxisState] = field(
        default_factory=lambda: (AxisState(), AxisState(), AxisState())
    )
    last: AttitudeCommand | None = None  # the last command sent (slew limits, bumpless)


@dataclass(frozen=True)
class Sticks:
    """The four stick channels in µs, integers in 1000..2000."""

    roll_us: int
    pitch_us: int
    yaw_us: int
    throttle_us: int

    def as_dict(self) -> dict[str, int]:
        return {
            "roll": self.roll_us,
            "pitch": self.pitch_us,
            "yaw": self.yaw_us,
            "throttle": self.throttle_us,
        }


# --------------------------------------------------------------------------- PID


def pid_axis(
    state: AxisState,
    setpoint: float,
    setpoint_rate: float,
    meas: float,
    meas_rate: float | None,
    gains: AxisGains,
    d_filter_s: float,
    dt: float,
    hold_integral: bool = False,
) -> tuple[AxisState, float]:
    """One axis of eq 4.13 (without feed-forward): kp e + ki ∫e + kd (ṙ_T - ṙ).

    The derivative acts on the measurement (a setpoint step does not kick), through a
    first-order filter of time constant ``d_filter_s``; the rate is the pose's velocity when
    given, else the difference of measurements. The integrator stops when the last output
    was limited in the direction the error pushes (conditional integration) or while the
    error is outside ``i_zone`` (a large step does not wind it up), and is clamped so that
    |ki ∫e| <= i_limit.
    """
    error = setpoint - meas
    if meas_rate is not None:
        raw_rate = meas_rate
    elif state.last is not None and dt > 0:
        raw_rate = (meas - state.last) / dt
    else:
        raw_rate = state.rate
    alpha = 1.0 if d_filter_s <= 0 else dt / (d_filter_s + dt)
    rate = state.rate + alpha * (raw_rate - state.rate)
    integral = state.integral
    pushes = 1 if error > 0 else -1 if error < 0 else 0
    in_zone = gains.i_zone <= 0 or abs(error) < gains.i_zone
    limited = state.saturated != 0 and pushes == state.saturated
    if gains.ki > 0 and in_zone and not limited and not hold_integral:
        integral += error * dt
        lim = gains.i_limit / gains.ki
        integral = clamp(integral, -lim, lim)
    out = gains.kp * error + gains.ki * integral + gains.kd * (setpoint_rate - rate)
    return replace(state, integral=integral, rate=rate, last=meas), out


# --------------------------------------------------------------------------- inversion


def tilt_from_accel(a_n: float, a_e: float, yaw: float) -> tuple[float, float]:
    """Eq 4.15 in NED/FRD: desired (roll, pitch) in rad for a horizontal acceleration."""
    c, s = math.cos(yaw), math.sin(yaw)
    a_fwd = c * a_n + s * a_e
    a_right = -s * a_n + c * a_e
    return a_right / G, -a_fwd / G


def accel_from_tilt(roll: float, pitch: float, yaw: float) -> tuple[float, float]:
    """The horizontal NED acceleration (m/s^2) that a thrust tilt gives at 1 g vertical."""
    a_fwd = -G * math.tan(pitch)
    a_right = G * math.tan(roll) / max(math.cos(pitch), 1e-3)
    c, s = math.cos(yaw), math.sin(yaw)
    return c * a_fwd - s * a_right, s * a_fwd + c * a_right


def throttle_from_accel(a_d: float, roll: float, pitch: float, p: ControlParams) -> float:
    """Eqs 4.19-4.20 with z down: throttle µs for a desired down acceleration ``a_d``,
    compensated for the current tilt (cos clamped at the FC's angle limit)."""
    tilt_cos = max(math.cos(roll) * math.cos(pitch), math.cos(p.max_angle_rad), 0.2)
    return p.min_throttle_us + (p.hover_throttle_us - p.min_throttle_us) * (G - a_d) / (
        G * tilt_cos
    )


def accel_from_throttle(throttle_us: float, roll: float, pitch: float, p: ControlParams) -> float:
    """The inverse of :func:`throttle_from_accel` (for bumpless transfer)."""
    tilt_cos = max(math.cos(roll) * math.cos(pitch), math.cos(p.max_angle_rad), 0.2)
    span = p.hover_throttle_us - p.min_throttle_us
    return G - (throttle_us - p.min_throttle_us) * G * tilt_cos / span


def _slew(new: float, old: float | None, max_step: float) -> float:
    return new if old is None else clamp(new, old - max_step, old + max_step)


def step(
    state: ControlState,
    target: Target,
    measured: Measured,
    p: ControlParams,
    dt: float,
    hold_integral: tuple[bool, bool, bool] = (False, False, False),
) -> tuple[ControlState, AttitudeCommand]:
    """One position-control step: PID + feed-forward → desired acceleration (eq 4.13) →
    roll/pitch through the yaw rotation (eq 4.15), throttle (4.19-4.20), yaw rate (4.21);
    tilt limited as a vector (direction kept), slew-limited, throttle clamped.
    ``hold_integral`` freezes an axis' integrator (while its reference is ramping: the
    integrator is there to learn steady offsets such as the hover throttle)."""
    dt = max(dt, 1e-6)
    vel = measured.vel
    new_axes: list[AxisState] = []
    acc: list[float] = []
    for i in range(3):
        gains = p.xy if i < 2 else p.z
        ax, out = pid_axis(
            state.axes[i],
            target.pos[i],
            target.vel[i],
            measured.pos[i],
            None if vel is None else vel[i],
            gains,
            p.d_filter_s,
            dt,
            hold_integral[i],
        )
        new_axes.append(ax)
        acc.append(out + target.acc[i])
    a_n, a_e, a_d = acc
    a_d = clamp(a_d, -p.max_accel_z, p.max_accel_z)

    roll, pitch = tilt_from_accel(a_n, a_e, measured.yaw)
    tilt = math.hypot(roll, pitch)
    sat_n = sat_e = 0
    if tilt > p.max_tilt_rad:
        scale = p.max_tilt_rad / tilt
        roll, pitch = roll * scale, pitch * scale
        sat_n = 1 if a_n > 0 else -1 if a_n < 0 else 0
        sat_e = 1 if a_e > 0 else -1 if a_e < 0 else 0
    last = state.last
    step_tilt = p.max_tilt_rate_rad_s * dt
    roll = _slew(roll, None if last is None else last.roll, step_tilt)
    pitch = _slew(pitch, None if last is None else last.pitch, step_tilt)
    tilt = math.hypot(roll, pitch)
    if tilt > p.max_tilt_rad:  # slewing each axis may leave the tilt circle: back onto it
        roll, pitch = roll * p.max_tilt_rad / tilt, pitch * p.max_tilt_rad / tilt

    thr = throttle_from_accel(a_d, measured.roll, measured.pitch, p)
    sat_d = 0
    if thr > p.max_throttle_us:
        thr, sat_d = p.max_throttle_us, -1  # wants to climb: error in down axis is negative
    elif thr < p.min_throttle_us:
        thr, sat_d = p.min_throttle_us, 1
    wanted = thr
    thr = _slew(thr, None if last is None else last.throttle_us, p.max_throttle_rate_us_s * dt)
    if thr < wanted - 1e-9:  # slew-limited too (spooling up): the integrator waits
        sat_d = -1
    elif thr > wanted + 1e-9:
        sat_d = 1

    yaw_rate = clamp(
        p.kp_yaw * wrap_pi(target.yaw - measured.yaw), -p.max_yaw_rate_rad_s, p.max_yaw_rate_rad_s
    )
    axes = (
        replace(new_axes[0], saturated=sat_n),
        replace(new_axes[1], saturated=sat_e),
        replace(new_axes[2], saturated=sat_d),
    )
    cmd = AttitudeCommand(roll, pitch, yaw_rate, thr, (a_n, a_e, a_d))
    return ControlState(axes=axes, last=cmd), cmd


def bumpless_state(
    previous: AttitudeCommand | None,
    measured: Measured,
    p: ControlParams,
    *,
    hover_from_previous: bool = True,
    z_integral: float | None = None,
) -> ControlState:
    """A fresh controller state for a mode entry at zero position error: horizontal
    integrators reset, rate filters started at the measured velocity, slew limiters started
    at the command that was being sent. The vertical integrator (the learned hover
    throttle) is ``z_integral`` when given (kept across a failsafe), else preloaded so that
    the first throttle equals the one being sent (``hover_from_previous``: a pilot flying
    by hand was sending the real hover throttle), else zero (the configured hover throttle,
    e.g. at arming on the ground); always within its clamp."""
    vel = measured.vel or (0.0, 0.0, 0.0)
    axes = [AxisState(rate=vel[i], last=measured.pos[i]) for i in range(3)]
    if p.z.ki > 0:
        lim = p.z.i_limit / p.z.ki
        integral = 0.0
        if z_integral is not None:
            integral = z_integral
        elif previous is not None and hover_from_previous:
            a_d = accel_from_throttle(previous.throttle_us, measured.roll, measured.pitch, p)
            integral = a_d / p.z.ki
        axes[2] = replace(axes[2], integral=clamp(integral, -lim, lim))
    return ControlState(axes=(axes[0], axes[1], axes[2]), last=previous)


# --------------------------------------------------------------------------- RC edge


def angle_to_us(angle: float, max_angle: float) -> float:
    """Eq 4.16: 1000 µs / (a_max - a_min) per rad, 1500 at zero, symmetric limits."""
    return RC_MID_US + angle * (RC_MAX_US - RC_MIN_US) / (2.0 * max_angle)


def us_to_angle(us: float, max_angle: float) -> float:
    return (us - RC_MID_US) * 2.0 * max_angle / (RC_MAX_US - RC_MIN_US)


def to_sticks(cmd: AttitudeCommand, p: ControlParams) -> Sticks:
    """The command as RC µs (eqs 4.16, 4.22), never outside 1000..2000 (throttle: min..max)."""

    def us(x: float, lo: float = RC_MIN_US, hi: float = RC_MAX_US) -> int:
        return round(clamp(x, max(lo, RC_MIN_US), min(hi, RC_MAX_US)))

    return Sticks(
        roll_us=us(angle_to_us(cmd.roll, p.max_angle_rad)),
        pitch_us=us(angle_to_us(-cmd.pitch, p.max_angle_rad)),  # pitch high = nose down
        yaw_us=us(angle_to_us(cmd.yaw_rate, p.max_yaw_rate_rad_s)),
        throttle_us=us(cmd.throttle_us, p.min_throttle_us, p.max_throttle_us),
    )


def from_sticks(s: Sticks, p: ControlParams) -> AttitudeCommand:
    """The attitude command that sticks stand for (the inverse of :func:`to_sticks`)."""
    return AttitudeCommand(
        roll=us_to_angle(s.roll_us, p.max_angle_rad),
        pitch=-us_to_angle(s.pitch_us, p.max_angle_rad),
        yaw_rate=us_to_angle(s.yaw_us, p.max_yaw_rate_rad_s),
        throttle_us=float(s.throttle_us),
    )
