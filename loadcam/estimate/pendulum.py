"""The physics predictor: the cable pendulum driven by the vehicle's measured acceleration,
run open loop from the last vision state.

The load hangs at ``r`` (attachment point -> load, NED m, ``|r| = L``) and moves at ``v``
relative to the attachment point, whose acceleration ``a`` (NED m/s^2) is measured (the
pose velocity's differences, :mod:`loadcam.estimate.features`). In the attachment point's
frame the load feels ``f = g z - a`` per unit mass; a taut cable cancels its radial part
and supplies the centripetal acceleration:

    r'' = f - rhat (rhat . f) - rhat |v|^2 / L

integrated in sub-steps of at most ``MAX_SUBSTEP_S`` (semi-implicit Euler, then ``r`` put
back on the sphere and ``v`` made tangent). This is the full spherical pendulum, so large
swings keep their period; what it leaves out is the load's drag and any error in ``a``.

Its predicted error grows with the time since the last vision state: ``sigma(t) =
sqrt(sigma0^2 + (k t)^2)``, ``sigma0`` the vision filter's angle uncertainty at hand-over
and ``k`` (rad/s) measured by ``loadcam train`` on black-box logs (open-loop runs from every
vision state against what vision saw next) or ``estimate.physics_error_rate_rad_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from loadcam.estimate.features import G, angles_rates_from_vector

MAX_SUBSTEP_S = 0.005
Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class PendulumState:
    r: Vec3  # attachment -> load, NED m
    v: Vec3  # load velocity relative to the attachment point, NED m/s
    t_ns: int  # the time of r, v
    anchor_ns: int  # when the last vision state was taken
    sigma0_rad: float  # angle uncertainty at the anchor


def vector_from_angles(angle_n: float, angle_e: float, length_m: float) -> Vec3:
    """The load vector of length ``length_m`` with tilts ``atan2(n, d) = angle_n`` and
    ``atan2(e, d) = angle_e`` (both below 90°)."""
    x, y = math.tan(angle_n), math.tan(angle_e)
    s = length_m / math.sqrt(x * x + y * y + 1.0)
    return (x * s, y * s, s)


def start(
    angle_n: float,
    angle_e: float,
    rate_n: float,
    rate_e: float,
    length_m: float,
    t_ns: int,
    sigma0_rad: float,
) -> PendulumState:
    """The pendulum at a vision state (angles rad, rates rad/s)."""
    eps = 1e-4
    r0 = vector_from_angles(angle_n, angle_e, length_m)
    r1 = vector_from_angles(angle_n + rate_n * eps, angle_e + rate_e * eps, length_m)
    v = ((r1[0] - r0[0]) / eps, (r1[1] - r0[1]) / eps, (r1[2] - r0[2]) / eps)
    return PendulumState(r0, v, t_ns, t_ns, sigma0_rad)


def predict(p: PendulumState, t_ns: int, accel_ned: Vec3, length_m: float) -> PendulumState:
    """``p`` carried to ``t_ns`` with the attachment point accelerating at ``accel_ned``
    (held over the interval). A time before ``p.t_ns`` returns ``p``."""
    dt = (t_ns - p.t_ns) / 1e9
    if dt <= 0:
        return p
    n = max(1, math.ceil(dt / MAX_SUBSTEP_S))
    h = dt / n
    fx, fy, fz = -accel_ned[0], -accel_ned[1], G - accel_ned[2]
    (rx, ry, rz), (vx, vy, vz) = p.r, p.v
    for _ in range(n):
        norm = math.sqrt(rx * rx + ry * ry + rz * rz)
        ux, uy, uz = rx / norm, ry / norm, rz / norm
        fr = ux * fx + uy * fy + uz * fz
        cent = (vx * vx + vy * vy + vz * vz) / length_m
        vx += h * (fx - ux * (fr + cent))
        vy += h * (fy - uy * (fr + cent))
        vz += h * (fz - uz * (fr + cent))
        rx, ry, rz = rx + h * vx, ry + h * vy, rz + h * vz
        norm = math.sqrt(rx * rx + ry * ry + rz * rz)
        scale = length_m / norm
        rx, ry, rz = rx * scale, ry * scale, rz * scale
        ux, uy, uz = rx / length_m, ry / length_m, rz / length_m
        vr = ux * vx + uy * vy + uz * vz
        vx, vy, vz = vx - vr * ux, vy - vr * uy, vz - vr * uz
    return PendulumState((rx, ry, rz), (vx, vy, vz), t_ns, p.anchor_ns, p.sigma0_rad)


def angles(p: PendulumState) -> tuple[float, float, float, float]:
    """(angle_n, angle_e, rate_n, rate_e) of the predictor's state."""
    return angles_rates_from_vector(p.r, p.v)


def predicted_error_rad(p: PendulumState, t_ns: int, rate_rad_s: float) -> float:
    """The predictor's expected angle error (RMS per axis) at ``t_ns``."""
    t = max(0.0, (t_ns - p.anchor_ns) / 1e9)
    return math.sqrt(p.sigma0_rad**2 + (rate_rad_s * t) ** 2)


# --------------------------------------------------------------------------- the network's filter


@dataclass(frozen=True)
class AxisKF:
    """One axis of the linear pendulum Kalman filter that smooths the network's angles and
    gives their rate: state [angle, rate], covariance [[p00, p01], [p01, p11]]."""

    angle: float
    rate: float
    p00: float
    p01: float
    p11: float


def predict_axis(
    x: tuple[float, float, float, float, float], w: float, u: float, dt: float, q: float
) -> tuple[float, float, float, float, float]:
    """One axis of the linear pendulum ``angle'' = -w² angle + u`` over ``dt``, exactly
    discretised: ``x`` = (angle, rate, P00, P01, P11) in, the same out, with white
    angular-acceleration process noise of density ``q`` (P' = F P Fᵀ + Q). The swing filter
    of :mod:`loadcam.control.swing` runs the same step."""
    angle0, rate0, q00, q01, q11 = x
    c, s = math.cos(w * dt), math.sin(w * dt)
    angle = c * angle0 + s / w * rate0 + (1.0 - c) / (w * w) * u
    rate = -w * s * angle0 + c * rate0 + s / w * u
    f00, f01, f10, f11 = c, s / w, -w * s, c
    a00 = f00 * q00 + f01 * q01
    a01 = f00 * q01 + f01 * q11
    a10 = f10 * q00 + f11 * q01
    a11 = f10 * q01 + f11 * q11
    p00 = a00 * f00 + a01 * f01 + q * dt**3 / 3.0
    p01 = a00 * f10 + a01 * f11 + q * dt**2 / 2.0
    p11 = a10 * f10 + a11 * f11 + q * dt
    return angle, rate, p00, p01, p11


def kf_start(angle: float, sigma_rad: float, length_m: float) -> AxisKF:
    omega = math.sqrt(G / length_m)
    return AxisKF(angle, 0.0, sigma_rad**2, 0.0, (0.3 * omega) ** 2)


def kf_step(
    f: AxisKF,
    dt: float,
    accel: float,
    accel_d: float,
    length_m: float,
    meas: float,
    meas_sigma_rad: float,
    process_noise: float,
) -> AxisKF:
    """Predict ``dt`` with the pendulum ``angle'' = -((g - a_d)/L) angle - a/L`` (exact
    discretisation, ``a`` the attachment point's acceleration on this axis), then fuse the
    network's angle ``meas`` (standard deviation ``meas_sigma_rad``)."""
    w = math.sqrt(max(G - accel_d, 0.1 * G) / length_m)
    angle, rate, p00, p01, p11 = predict_axis(
        (f.angle, f.rate, f.p00, f.p01, f.p11), w, -accel / length_m, dt, process_noise
    )
    sv = p00 + meas_sigma_rad**2
    k0, k1 = p00 / sv, p01 / sv
    innov = meas - angle
    return AxisKF(
        angle + k0 * innov, rate + k1 * innov, (1 - k0) * p00, (1 - k0) * p01, p11 - k1 * p01
    )
