"""A rigid-body QUADX driven by four motor commands, with the load on its cable.

For ``loadcam sim --fc betaflight-sitl``: the firmware's mixer decides the motors, so the
vehicle's attitude comes from rotational dynamics instead of the angle-mode model of
:mod:`loadcam.sim.physics`. Translation, the cable and the load stay
:func:`loadcam.sim.physics.step` (given the attitude and total thrust of this model for the
step, ``Inputs.attitude_thrust``).

Frames: body FRD (x forward, y right, z down), NED earth, ``R = ned_from_body``. Motors in
Betaflight's QUADX order and default props-in spin (``src/main/flight/mixer_init.c``):

    M1 rear right CW, M2 front right CCW, M3 rear left CCW, M4 front left CW

at ``(±d, ±d)`` with ``d = arm_length / sqrt(2)``. Per motor:

* thrust ``T_i`` follows its command ``u_i`` (0..1, the firmware's motor output) through
  ``T_max * (k u^2 + (1 - k) u)`` (``k`` = ``thrust_curve_expo``: 0 linear, 1 quadratic
  as for a fixed-pitch prop at rpm proportional to throttle) and a first-order lag
  ``motor_time_constant_s``;
* the rotor's drag torque ``c_q T_i`` on the body is opposite to its spin: a CW rotor
  (seen from above) yaws the body counter-clockwise (nose left, negative FRD yaw).

Moments about the centre of mass (the cable attachment point, so the cable exerts no
moment): ``tau_x = -sum y_i T_i``, ``tau_y = sum x_i T_i``, ``tau_z = sum s_i c_q T_i``
(``s`` = +1 CCW, -1 CW); ``I w' = tau - w x I w - c_w w``. Landed (the physics reports
ground contact and thrust is below weight) the vehicle stands level with no rotation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from loadcam.sim import physics as ph

# x forward, y right (m per unit d), spin: +1 CCW (yaws the body right), -1 CW
MOTOR_LAYOUT = (
    (-1.0, +1.0, -1.0),  # M1 rear right, CW
    (+1.0, +1.0, +1.0),  # M2 front right, CCW
    (-1.0, -1.0, +1.0),  # M3 rear left, CCW
    (+1.0, -1.0, -1.0),  # M4 front left, CW
)


@dataclass(frozen=True)
class QuadParams:
    mass_kg: float
    inertia_kg_m2: tuple[float, float, float]
    arm_length_m: float
    max_thrust_n: float  # per motor, at command 1.0
    thrust_curve_expo: float
    motor_time_constant_s: float
    yaw_torque_per_thrust_m: float
    rate_damping_n_m_s: float = 0.0

    def thrust_of(self, u: float) -> float:
        u = min(max(u, 0.0), 1.0)
        k = self.thrust_curve_expo
        return self.max_thrust_n * (k * u * u + (1.0 - k) * u)

    def command_for(self, thrust_n: float) -> float:
        """The motor command giving ``thrust_n`` per motor (inverse of :meth:`thrust_of`)."""
        f = min(max(thrust_n / self.max_thrust_n, 0.0), 1.0)
        k = self.thrust_curve_expo
        if k <= 1e-9:
            return f
        return (-(1.0 - k) + math.sqrt((1.0 - k) ** 2 + 4.0 * k * f)) / (2.0 * k)


def euler_from_r(r: np.ndarray) -> tuple[float, float, float]:
    """ZYX Euler angles (loadcam's roll, pitch nose-up +, yaw) of ``ned_from_body``."""
    pitch = math.asin(max(-1.0, min(1.0, -float(r[2, 0]))))
    roll = math.atan2(float(r[2, 1]), float(r[2, 2]))
    yaw = math.atan2(float(r[1, 0]), float(r[0, 0]))
    return roll, pitch, yaw


def r_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _rotation(w: np.ndarray, dt: float) -> np.ndarray:
    """exp([w]x dt) by Rodrigues' formula."""
    angle = float(np.linalg.norm(w)) * dt
    if angle < 1e-12:
        return np.eye(3)
    k = w / np.linalg.norm(w)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


class QuadX:
    """The rotational state (``R``, body rates, motor thrusts) of the vehicle whose
    translation and cable live in a :class:`loadcam.sim.physics.SimState`."""

    def __init__(self, params: QuadParams, yaw: float = 0.0) -> None:
        self.p = params
        self.r = r_from_euler(0.0, 0.0, yaw)
        self.w = np.zeros(3)  # body FRD rates, rad/s
        self.thrust = np.zeros(4)  # per motor, N
        self._steps = 0
        d = params.arm_length_m / math.sqrt(2.0)
        self._xy = np.array([(x * d, y * d) for x, y, _s in MOTOR_LAYOUT])
        self._spin = np.array([s for _x, _y, s in MOTOR_LAYOUT])
        self._inertia = np.array(params.inertia_kg_m2)
        self.specific_force_body = np.array([0.0, 0.0, -ph.PhysicsParams().g_m_s2])

    @property
    def attitude(self) -> tuple[float, float, float]:
        return euler_from_r(self.r)

    def torques(self) -> np.ndarray:
        t = self.thrust
        return np.array(
            [
                -float(self._xy[:, 1] @ t),
                float(self._xy[:, 0] @ t),
                float((self._spin * self.p.yaw_torque_per_thrust_m) @ t),
            ]
        )

    def step(
        self,
        state: ph.SimState,
        motors: tuple[float, float, float, float],
        inputs: ph.Inputs,
        params: ph.PhysicsParams,
        dt: float,
    ) -> tuple[ph.SimState, ph.StepInfo]:
        """One step: motors -> thrusts -> rotation; then the translation, cable and load
        through :func:`loadcam.sim.physics.step` with this attitude and total thrust."""
        p = self.p
        a = math.exp(-dt / p.motor_time_constant_s)
        target = np.array([p.thrust_of(u) for u in motors])
        self.thrust = target + (self.thrust - target) * a
        w, inertia = self.w, self._inertia
        wx, wy, wz = float(w[0]), float(w[1]), float(w[2])
        ix, iy, iz = float(inertia[0]), float(inertia[1]), float(inertia[2])
        gyroscopic = np.array([(iz - iy) * wy * wz, (ix - iz) * wz * wx, (iy - ix) * wx * wy])
        w_dot = (self.torques() - gyroscopic - p.rate_damping_n_m_s * w) / inertia  # w x Iw
        w_mid = w + 0.5 * dt * w_dot
        self.r = self.r @ _rotation(w_mid, dt)
        self._steps += 1
        if self._steps % 100 == 0:  # keep it a rotation (the drift per step is ~1e-16)
            u, _s, vt = np.linalg.svd(self.r)
            self.r = u @ vt
        self.w = w + dt * w_dot
        roll, pitch, yaw = self.attitude
        total = float(self.thrust.sum())
        given = ph.Inputs(
            rc_us=inputs.rc_us,
            motors_on=True,
            held=inputs.held,
            wind_ned_m_s=inputs.wind_ned_m_s,
            load_force_ned_n=inputs.load_force_ned_n,
            attitude_thrust=(roll, pitch, yaw, total),
        )
        new, info = ph.step(state, given, params, dt)
        weight = params.vehicle_mass_kg * params.g_m_s2
        if (
            info.ground_contact
            and total < weight
            and new.vehicle_pos[2] >= -(params.vehicle_ground_height_m + 1e-3)
        ):
            # Standing on its gear: level, not turning (friction holds it).
            self.r = r_from_euler(0.0, 0.0, yaw)
            self.w = np.zeros(3)
            new.x[ph.ATT] = (0.0, 0.0, yaw)
        acc = (new.vehicle_vel - state.vehicle_vel) / dt
        g = np.array([0.0, 0.0, params.g_m_s2])
        self.specific_force_body = self.r.T @ (acc - g)
        return new, info
