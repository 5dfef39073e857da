"""The on-board inputs of the camera-free estimators, built the same way in flight and from
a black-box log (so a model trained on logs sees in flight what it saw in training).

Per control step, from the vehicle's pose (velocity, NED m/s, with the pose's own time
stamp), the FC's attitude (loadcam convention) and the RC frame sent on the previous step:

* ``acc_n, acc_e, acc_d``: the vehicle's measured acceleration, NED, in g: the difference
  of consecutive pose velocities over their stamps (held until a new pose arrives),
  optionally low-passed (``accel_filter_s``);
* ``tilt_n, tilt_e``: the acceleration the measured thrust tilt gives at 1 g, in g
  (the thrust axis' horizontal over its vertical part: what
  ``loadcam.control.laws.accel_from_tilt`` computes, here without importing the controller);
* ``cmd_n, cmd_e``: the same for the tilt commanded by the sticks sent, in g;
* ``throttle``: the throttle sent, ``(us - hover) / 500``;
* ``vel_n, vel_e``: the velocity, m/s;
* ``pull_n, pull_e``: the cable's pull seen in the vehicle's motion, as a tilt (rad), from
  the vehicle's force balance: the thrust ``T`` along the measured body axis ``-z_b`` from
  the vertical, ``T cos(roll) cos(pitch) = m_v (g - a_d) + m_l g`` (the cable carrying the
  load's weight), then the horizontal force the thrust leaves unexplained,
  ``F = m_v a_h - T (-z_b)_h``, against that weight: ``atan2(F, m_l g)``.

Why these: the cable pulls the vehicle towards the load, so the part of the measured
acceleration that the thrust tilt does not explain is the cable's force, m_l g sin(angle)
over the vehicle's mass: the swing is visible in the vehicle's own motion. The rest
(commands, velocity: drag) lets the readout separate it from the thrust.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

G = 9.80665  # standard gravity, m/s^2 (the controller's laws.G)

FEATURES: tuple[str, ...] = (
    "acc_n",
    "acc_e",
    "acc_d",
    "tilt_n",
    "tilt_e",
    "cmd_n",
    "cmd_e",
    "throttle",
    "vel_n",
    "vel_e",
    "pull_n",
    "pull_e",
)
MAX_ACCEL_DT_S = 0.5  # velocity differences over longer gaps are not an acceleration


@dataclass(frozen=True)
class FeatureState:
    pose_t_ns: int | None = None  # stamp of the last pose used
    vel: tuple[float, float, float] | None = None
    acc: tuple[float, float, float] = (0.0, 0.0, 0.0)  # measured acceleration, NED m/s^2


def sticks_tilt(roll_us: float, pitch_us: float, max_angle_rad: float) -> tuple[float, float]:
    """(roll, pitch) rad commanded by the roll and pitch sticks (pitch high = nose down)."""
    return (
        (roll_us - 1500.0) / 500.0 * max_angle_rad,
        -(pitch_us - 1500.0) / 500.0 * max_angle_rad,
    )


def step(
    fs: FeatureState,
    pose_t_ns: int | None,
    vel: tuple[float, float, float] | None,
    attitude: tuple[float, float, float],
    sent: tuple[float, float, float] | None,
    max_angle_rad: float,
    hover_us: float,
    masses_kg: tuple[float, float],
    accel_filter_s: float = 0.0,
) -> tuple[FeatureState, np.ndarray]:
    """One step: the new feature state and the input vector (``FEATURES`` order).

    ``attitude`` is (roll, pitch, yaw) rad; ``sent`` the (roll, pitch, throttle) µs of the
    RC frame sent on the previous step, or None before the first; ``masses_kg`` (vehicle
    without the load, load)."""
    acc = fs.acc
    if vel is not None and pose_t_ns is not None and pose_t_ns != fs.pose_t_ns:
        if fs.vel is not None and fs.pose_t_ns is not None:
            dt = (pose_t_ns - fs.pose_t_ns) / 1e9
            if 0.0 < dt <= MAX_ACCEL_DT_S:
                raw = tuple((vel[i] - fs.vel[i]) / dt for i in range(3))
                a = 1.0 if accel_filter_s <= 0 else dt / (accel_filter_s + dt)
                acc = (
                    acc[0] + a * (raw[0] - acc[0]),
                    acc[1] + a * (raw[1] - acc[1]),
                    acc[2] + a * (raw[2] - acc[2]),
                )
        fs = FeatureState(pose_t_ns, vel, acc)
    roll, pitch, yaw = attitude
    tn, te = tilt_accel(roll, pitch, yaw)
    if sent is not None:
        c_roll, c_pitch = sticks_tilt(sent[0], sent[1], max_angle_rad)
        cn, ce = tilt_accel(c_roll, c_pitch, yaw)
        thr = (sent[2] - hover_us) / 500.0
    else:
        cn = ce = thr = 0.0
    v = vel if vel is not None else (0.0, 0.0, 0.0)
    pn, pe = cable_pull(acc, roll, pitch, yaw, masses_kg)
    u = np.array(
        [
            acc[0] / G,
            acc[1] / G,
            acc[2] / G,
            tn / G,
            te / G,
            cn / G,
            ce / G,
            thr,
            v[0],
            v[1],
            pn,
            pe,
        ]
    )
    if not np.all(np.isfinite(u)):
        u = np.nan_to_num(u, nan=0.0, posinf=0.0, neginf=0.0)
    return fs, u


def thrust_axis(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """The thrust direction ``-z_b`` in NED for ``ned_from_body = Rz(yaw) Ry(pitch) Rx(roll)``."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (-(cy * sp * cr + sy * sr), -(sy * sp * cr - cy * sr), -(cp * cr))


def tilt_accel(roll: float, pitch: float, yaw: float) -> tuple[float, float]:
    """The horizontal NED acceleration (m/s^2) the thrust tilt gives at 1 g vertical."""
    un, ue, ud = thrust_axis(roll, pitch, yaw)
    up = max(-ud, 1e-3)
    return G * un / up, G * ue / up


def cable_pull(
    acc: tuple[float, float, float],
    roll: float,
    pitch: float,
    yaw: float,
    masses_kg: tuple[float, float],
) -> tuple[float, float]:
    """(north, east) tilt of the cable's pull on the vehicle, rad (module docstring)."""
    m_v, m_l = masses_kg
    un, ue, ud = thrust_axis(roll, pitch, yaw)
    thrust = (m_v * (G - acc[2]) + m_l * G) / max(-ud, 0.2)
    weight = m_l * G
    return (
        math.atan2(m_v * acc[0] - thrust * un, weight),
        math.atan2(m_v * acc[1] - thrust * ue, weight),
    )


def angles_rates_from_vector(
    r: tuple[float, float, float], v: tuple[float, float, float]
) -> tuple[float, float, float, float]:
    """(angle_n, angle_e, rate_n, rate_e) of a load vector ``r`` (attachment -> load, NED)
    moving at ``v``."""
    n, e, d = r
    vn, ve, vd = v
    qn, qe = n * n + d * d, e * e + d * d
    return (
        math.atan2(n, d),
        math.atan2(e, d),
        (vn * d - n * vd) / qn if qn > 0 else 0.0,
        (ve * d - e * vd) / qe if qe > 0 else 0.0,
    )
