"""A small linearised vehicle + slung-load model for tuning the laws and testing them
(the full simulator is :mod:`loadcam.sim`). NED, SI units.

The vehicle follows the commanded roll and pitch through a first-order lag (the FC's
angle mode), accelerates horizontally by the thrust tilt (``(1 + mu) accel_from_tilt``: the
thrust holds vehicle and load) plus the cable's pull ``mu g sin(angle)`` (``mu`` = load
mass / vehicle mass), and vertically by
the throttle through eqs 4.19-4.20 with a true hover throttle that may differ from the
configured one. The load is a pendulum per horizontal axis driven by the vehicle's
acceleration: ``angle'' = -(g/L) sin(angle) - a cos(angle) / L``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from loadcam.control.laws import AttitudeCommand, G, Vec3, accel_from_tilt


@dataclass(frozen=True)
class ModelParams:
    cable_length_m: float = 1.0
    mass_ratio: float = 0.15
    attitude_lag_s: float = 0.1
    hover_throttle_us: float = 1360.0  # the real one
    min_throttle_us: float = 1000.0
    wind_m_s2: Vec3 = (0.0, 0.0, 0.0)  # a constant disturbance acceleration


@dataclass(frozen=True)
class ModelState:
    pos: Vec3 = (0.0, 0.0, 0.0)
    vel: Vec3 = (0.0, 0.0, 0.0)
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    swing: tuple[float, float] = (0.0, 0.0)  # angle_n, angle_e (rad)
    swing_rate: tuple[float, float] = (0.0, 0.0)
    acc: Vec3 = (0.0, 0.0, 0.0)

    def load_ned(self, length: float) -> Vec3:
        an, ae = self.swing
        # a load vector whose atan2(n, d) and atan2(e, d) are the two swing angles
        tn, te = math.tan(an), math.tan(ae)
        d = length / math.sqrt(1.0 + tn * tn + te * te)
        return (d * tn, d * te, d)


def model_step(s: ModelState, cmd: AttitudeCommand, p: ModelParams, dt: float) -> ModelState:
    k = min(dt / p.attitude_lag_s, 1.0) if p.attitude_lag_s > 0 else 1.0
    roll = s.roll + k * (cmd.roll - s.roll)
    pitch = s.pitch + k * (cmd.pitch - s.pitch)
    yaw = s.yaw + cmd.yaw_rate * dt
    a_n, a_e = accel_from_tilt(roll, pitch, yaw)
    span = p.hover_throttle_us - p.min_throttle_us
    thrust_g = (cmd.throttle_us - p.min_throttle_us) / span  # thrust in g
    a_d = G - thrust_g * G * math.cos(roll) * math.cos(pitch)
    an_sw, ae_sw = s.swing
    # the hover thrust carries vehicle and load, so its tilt accelerates the vehicle alone
    # (1 + mu) times harder; the cable pulls it towards the load
    k = 1.0 + p.mass_ratio
    a_n = k * a_n + p.mass_ratio * G * math.sin(an_sw) + p.wind_m_s2[0]
    a_e = k * a_e + p.mass_ratio * G * math.sin(ae_sw) + p.wind_m_s2[1]
    a_d += p.wind_m_s2[2]
    acc = (a_n, a_e, a_d)
    length = p.cable_length_m
    rates = []
    angles = []
    for i, a in enumerate((a_n, a_e)):
        ang, rate = s.swing[i], s.swing_rate[i]
        rate += (-(G / length) * math.sin(ang) - a * math.cos(ang) / length) * dt
        ang += rate * dt
        rates.append(rate)
        angles.append(ang)
    vel = tuple(s.vel[i] + acc[i] * dt for i in range(3))
    pos = tuple(s.pos[i] + vel[i] * dt for i in range(3))
    return replace(
        s,
        pos=(pos[0], pos[1], pos[2]),
        vel=(vel[0], vel[1], vel[2]),
        roll=roll,
        pitch=pitch,
        yaw=yaw,
        swing=(angles[0], angles[1]),
        swing_rate=(rates[0], rates[1]),
        acc=acc,
    )
