"""Slung-load multirotor physics: two point masses on a massless inelastic cable, flown
through a flight controller's angle mode. Pure numpy and math: no I/O, no clocks.

Frames and units (docs/design.md §2): NED earth frame (x north, y east, z down), metres,
seconds, radians. Attitude is loadcam's ZYX Euler (roll right-down +, pitch nose-UP +, yaw
clockwise from north), ``ned_from_body = Rz(yaw) Ry(pitch) Rx(roll)``. The ground is the
plane z = 0; height above ground is ``-z``.

Model (thesis §7.2, eqs 7.8-7.27, written in an equivalent constraint form):

* The vehicle (mass M) is a point mass at the cable attachment point; its attitude
  only steers the thrust vector ``-T * body_z``. The load (mass m) hangs at
  ``r_L = r_Q + L q`` (eq 7.8). The cable force is a tension ``lam >= 0`` along
  ``e = (r_L - r_Q) / |r_L - r_Q|``, pulling the load towards the vehicle and the vehicle
  towards the load. ``lam`` is the Lagrange multiplier that keeps ``|r_L - r_Q| = L``:

      lam = mu * ( e . (F_L / m - F_Q / M) + |v_L - v_Q|^2 / |r_L - r_Q| ),  mu = M m / (M + m)

  which is eq 7.18/7.27's coupling without the pendulum coordinates. With the vehicle
  free, the small-swing period is ``2 pi sqrt(L M / ((M + m) g))``; held, ``2 pi sqrt(L/g)``.
* Slack cable: when the computed tension is <= 0 (or the load is inside the sphere of
  radius L) the cable carries nothing, both bodies fly free and the step reports
  ``slack=True``. When the cable comes taut again the relative radial velocity is removed
  inelastically (momentum conserved) and the step reports ``jerk=True``.
* Flight controller, angle mode, read from the RC channels the way Betaflight does
  (``rc.c``): channels constrained to 1000..2000 us, deadband around 1500, deflection
  ``(rc - 1500 -+ deadband) / (500 - deadband)``; roll and pitch targets are
  ``deflection * max_angle`` (roll stick high = roll right; pitch stick high = nose DOWN,
  so loadcam pitch target = ``-deflection * max_angle``); the yaw stick commands a rate
  ``deflection * max_yaw_rate`` (high = clockwise). The attitude follows its target as a
  second-order system (natural frequency, damping) with a rate limit; yaw rate follows
  first order. Euler-angle rates stand in for body rates (near-hover approximation).
* Thrust: linear in throttle through the hover point, ``T = W (thr - idle) / (hover - idle)``
  with ``W = (M + m) g`` (hover_throttle_us holds the vehicle and its load), limited to
  ``[0, max_thrust_to_weight * W]``, through a first-order motor lag. Motors off (disarmed
  or failsafe) -> thrust command 0 (idle).
* Drag: quadratic in the air-relative velocity on each body (wind included).
* Ground contact: the attachment point rests ``vehicle_ground_height_m`` above the
  plane z = 0 (landing gear), the load's centre ``load_radius_m`` above it; a body that
  reaches the ground stops there (reported).
* Integration: fixed-step classical RK4; the cable constraint drift is projected out after
  each step (mass-weighted, momentum-conserving).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# State vector layout (one flat float64 array, for RK4).
Q_POS = slice(0, 3)  # vehicle (attachment point) position, NED m
Q_VEL = slice(3, 6)  # vehicle velocity, NED m/s
L_POS = slice(6, 9)  # load position, NED m
L_VEL = slice(9, 12)  # load velocity, NED m/s
ATT = slice(12, 15)  # roll, pitch, yaw rad
ATT_RATE = slice(15, 18)  # roll, pitch, yaw rates rad/s
THRUST = 18  # current thrust, N
N_STATE = 19

RC_MID_US = 1500.0
RC_MIN_US = 1000.0
RC_MAX_US = 2000.0
SLACK_TOLERANCE = 1e-4  # fraction of L inside the sphere that counts as a slack cable
RADIAL_TOLERANCE_M_S = 1e-6  # inward load speed that counts as a slackening cable


@dataclass(frozen=True)
class PhysicsParams:
    """Vehicle, load and flight-controller model parameters (SI units, rad)."""

    vehicle_mass_kg: float = 0.714
    load_mass_kg: float = 0.126
    cable_length_m: float = 1.0
    g_m_s2: float = 9.80665
    max_angle_rad: float = math.radians(30.0)
    max_yaw_rate_rad_s: float = math.radians(180.0)
    hover_throttle_us: float = 1360.0
    idle_throttle_us: float = 1000.0
    max_thrust_to_weight: float = 2.5
    motor_time_constant_s: float = 0.03
    attitude_omega_rad_s: float = 15.0
    attitude_damping: float = 0.9
    attitude_max_rate_rad_s: float = math.radians(300.0)
    yaw_time_constant_s: float = 0.1
    rc_deadband_us: float = 0.0
    vehicle_drag_n_s2_m2: float = 0.05
    load_drag_n_s2_m2: float = 0.005
    vehicle_ground_height_m: float = 0.0
    load_radius_m: float = 0.0

    def __post_init__(self) -> None:
        if self.vehicle_mass_kg <= 0 or self.load_mass_kg <= 0:
            raise ValueError(
                "vehicle_mass_kg and load_mass_kg must be > 0, got "
                f"{self.vehicle_mass_kg}, {self.load_mass_kg}"
            )
        if self.cable_length_m <= 0:
            raise ValueError(f"cable_length_m must be > 0, got {self.cable_length_m}")
        if self.hover_throttle_us <= self.idle_throttle_us:
            raise ValueError(
                f"hover_throttle_us ({self.hover_throttle_us}) must exceed idle_throttle_us "
                f"({self.idle_throttle_us})"
            )
        if not 0 <= self.rc_deadband_us < 500:
            raise ValueError(f"rc_deadband_us must be in 0..500, got {self.rc_deadband_us}")
        for name in ("motor_time_constant_s", "yaw_time_constant_s"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")

    @property
    def weight_n(self) -> float:
        """Weight of vehicle and load together: what hover throttle holds."""
        return (self.vehicle_mass_kg + self.load_mass_kg) * self.g_m_s2

    @property
    def pendulum_period_s(self) -> float:
        """Small-swing period with the vehicle free: 2 pi sqrt(L M / ((M + m) g))."""
        m_q, m_l = self.vehicle_mass_kg, self.load_mass_kg
        return 2 * math.pi * math.sqrt(self.cable_length_m * m_q / ((m_q + m_l) * self.g_m_s2))


@dataclass(frozen=True)
class Inputs:
    """What acts on the vehicle during one step.

    ``rc_us``: roll, pitch, yaw, throttle in µs, the flight controller's internal order
    (after rcmap). ``motors_on``: armed and not in failsafe. ``held``: the vehicle is held
    in place (a test stand or a hand before release): it does not move, the load swings
    from it. ``load_force_ned_n``: an external push on the load. ``attitude_thrust``:
    roll, pitch, yaw (rad) and total thrust (N) given by an outside rigid-body model
    (:mod:`loadcam.sim.quadx`) and held over the step; the angle-mode model and the motor
    lag are then bypassed and ``rc_us`` is not used."""

    rc_us: tuple[float, float, float, float] = (1500.0, 1500.0, 1500.0, 1000.0)
    motors_on: bool = False
    held: bool = False
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    load_force_ned_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attitude_thrust: tuple[float, float, float, float] | None = None


@dataclass(frozen=True)
class StepInfo:
    """What happened during one step: cable tension, slack and re-tension, ground contact."""

    tension_n: float
    slack: bool
    jerk: bool
    ground_contact: bool


@dataclass(frozen=True)
class SimState:
    """The whole physical state at simulated time ``t_s``: ``x`` laid out as ``Q_POS`` ..."""

    x: np.ndarray = field(repr=False)
    t_s: float = 0.0

    def __post_init__(self) -> None:
        if self.x.shape != (N_STATE,) or not np.all(np.isfinite(self.x)):
            raise ValueError(f"SimState.x must be {N_STATE} finite floats, got {self.x!r}")

    @property
    def vehicle_pos(self) -> np.ndarray:
        return self.x[Q_POS].copy()

    @property
    def vehicle_vel(self) -> np.ndarray:
        return self.x[Q_VEL].copy()

    @property
    def load_pos(self) -> np.ndarray:
        return self.x[L_POS].copy()

    @property
    def load_vel(self) -> np.ndarray:
        return self.x[L_VEL].copy()

    @property
    def attitude(self) -> tuple[float, float, float]:
        r, p, y = self.x[ATT]
        return float(r), float(p), float(y)

    @property
    def attitude_rate(self) -> tuple[float, float, float]:
        r, p, y = self.x[ATT_RATE]
        return float(r), float(p), float(y)

    @property
    def thrust_n(self) -> float:
        return float(self.x[THRUST])

    @property
    def load_vector(self) -> np.ndarray:
        """Attachment point -> load, NED m (docs/design.md §2's load position)."""
        return self.x[L_POS] - self.x[Q_POS]


def initial_state(
    params: PhysicsParams,
    vehicle_pos_ned_m: tuple[float, float, float] = (0.0, 0.0, -1.8),
    *,
    swing_rad: tuple[float, float] = (0.0, 0.0),
    yaw_rad: float = 0.0,
    hovering: bool = True,
) -> SimState:
    """The vehicle at rest at ``vehicle_pos_ned_m``, level, the load on a taut cable tilted
    by ``swing_rad`` ([about north, about east], docs/design.md §3) and, if ``hovering``, the motors
    already at hover thrust."""
    x = np.zeros(N_STATE)
    x[Q_POS] = vehicle_pos_ned_m
    x[L_POS] = np.asarray(vehicle_pos_ned_m) + load_vector_from_swing(
        swing_rad, params.cable_length_m
    )
    x[ATT] = (0.0, 0.0, yaw_rad)
    x[THRUST] = params.weight_n if hovering else 0.0
    return SimState(x, 0.0)


def landed_state(
    params: PhysicsParams, vehicle_ne_m: tuple[float, float] = (0.0, 0.0), yaw_rad: float = 0.0
) -> SimState:
    """The vehicle standing on the ground, motors off, the load resting on the ground right
    under it (the cable slack)."""
    x = np.zeros(N_STATE)
    x[Q_POS] = (vehicle_ne_m[0], vehicle_ne_m[1], -params.vehicle_ground_height_m)
    x[L_POS] = (vehicle_ne_m[0], vehicle_ne_m[1], -params.load_radius_m)
    x[ATT] = (0.0, 0.0, yaw_rad)
    return SimState(x, 0.0)


def load_vector_from_swing(swing_rad: tuple[float, float], cable_length_m: float) -> np.ndarray:
    """The NED load vector of length L whose swing angles are ``[atan2(e, d), atan2(n, d)]``."""
    about_north, about_east = swing_rad
    v = np.array([math.tan(about_east), math.tan(about_north), 1.0])
    return cable_length_m * v / float(np.linalg.norm(v))


def swing_angles(load_vector_ned: np.ndarray) -> tuple[float, float]:
    """docs/design.md §3 swing: ``[atan2(e, d), atan2(n, d)]`` (rad)."""
    n, e, d = (float(v) for v in load_vector_ned)
    return math.atan2(e, d), math.atan2(n, d)


def swing_magnitude(load_vector_ned: np.ndarray) -> float:
    """Angle between the cable and the vertical (rad)."""
    n, e, d = (float(v) for v in load_vector_ned)
    return math.atan2(math.hypot(n, e), d)


def rc_deflection(rc_us: float, deadband_us: float) -> float:
    """A stick channel as the firmware reads it: -1..1 around 1500 µs with a deadband."""
    v = min(max(float(rc_us), RC_MIN_US), RC_MAX_US) - RC_MID_US
    if abs(v) <= deadband_us:
        return 0.0
    v -= math.copysign(deadband_us, v)
    return v / (500.0 - deadband_us)


def fc_targets(
    rc_us: tuple[float, float, float, float], params: PhysicsParams, motors_on: bool
) -> tuple[float, float, float, float]:
    """Angle mode: RC (roll, pitch, yaw, throttle µs) -> roll, pitch target (rad, loadcam
    convention), yaw-rate target (rad/s) and thrust command (N)."""
    roll_t = rc_deflection(rc_us[0], params.rc_deadband_us) * params.max_angle_rad
    pitch_t = -rc_deflection(rc_us[1], params.rc_deadband_us) * params.max_angle_rad
    yaw_rate_t = rc_deflection(rc_us[2], params.rc_deadband_us) * params.max_yaw_rate_rad_s
    if not motors_on:
        return roll_t, pitch_t, 0.0, 0.0
    thr = min(max(float(rc_us[3]), RC_MIN_US), RC_MAX_US)
    frac = (thr - params.idle_throttle_us) / (params.hover_throttle_us - params.idle_throttle_us)
    thrust = min(max(frac, 0.0), params.max_thrust_to_weight) * params.weight_n
    return roll_t, pitch_t, yaw_rate_t, thrust


def body_z_in_ned(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """Third column of ``ned_from_body = Rz(yaw) Ry(pitch) Rx(roll)``: body down in NED."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)


def _derivative(
    x: np.ndarray,
    targets: tuple[float, float, float, float],
    inputs: Inputs,
    params: PhysicsParams,
    slack_decided: bool | None = None,
) -> tuple[np.ndarray, float, bool]:
    """dx/dt, the cable tension and whether the cable is slack, at state ``x``.

    The cable is slack when the load is inside the sphere of radius L, moves inwards, or
    the tension needed to keep it on the sphere would be <= 0. ``slack_decided`` carries the
    first RK4 stage's decision to the step's other stages. (Plain floats: a 3-vector in
    numpy costs more than its arithmetic.)"""
    m_q, m_l, g = params.vehicle_mass_kg, params.load_mass_kg, params.g_m_s2
    roll_t, pitch_t, yaw_rate_t, thrust_cmd = targets
    (qn, qe, qd, vqn, vqe, vqd, ln, le, ld, vln, vle, vld) = x[:12].tolist()
    roll, pitch, yaw, p_rate, q_rate, r_rate, thrust = x[12:19].tolist()
    wn, we, wd = inputs.wind_ned_m_s

    bz = body_z_in_ned(roll, pitch, yaw)
    # vehicle: thrust along -body z, gravity, quadratic drag on the air-relative velocity
    rn, re, rd = vqn - wn, vqe - we, vqd - wd
    c = params.vehicle_drag_n_s2_m2 * math.sqrt(rn * rn + re * re + rd * rd)
    fqn = -thrust * bz[0] - c * rn
    fqe = -thrust * bz[1] - c * re
    fqd = m_q * g - thrust * bz[2] - c * rd
    # load: gravity, the external push, drag
    pn, pe, pd = inputs.load_force_ned_n
    rn, re, rd = vln - wn, vle - we, vld - wd
    c = params.load_drag_n_s2_m2 * math.sqrt(rn * rn + re * re + rd * rd)
    fln = pn - c * rn
    fle = pe - c * re
    fld = m_l * g + pd - c * rd

    dn, de, dd = ln - qn, le - qe, ld - qd
    dist = math.sqrt(dn * dn + de * de + dd * dd)
    if dist > 0:
        en, ee, ed = dn / dist, de / dist, dd / dist
    else:
        en, ee, ed = 0.0, 0.0, 1.0
    un, ue, ud = vln - vqn, vle - vqe, vld - vqd  # load relative to vehicle
    lam = 0.0
    if slack_decided is None:
        slack = (
            dist < params.cable_length_m * (1.0 - SLACK_TOLERANCE)
            or en * un + ee * ue + ed * ud < -RADIAL_TOLERANCE_M_S
        )
    else:
        slack = slack_decided
    if not slack:
        u2 = un * un + ue * ue + ud * ud
        if inputs.held:
            lam = m_l * ((en * fln + ee * fle + ed * fld) / m_l + u2 / dist)
        else:
            mu = m_q * m_l / (m_q + m_l)
            rel = (
                en * (fln / m_l - fqn / m_q)
                + ee * (fle / m_l - fqe / m_q)
                + ed * (fld / m_l - fqd / m_q)
            )
            lam = mu * (rel + u2 / dist)
        if lam <= 0.0:
            lam, slack = 0.0, slack_decided is None

    if inputs.held:
        dq = [0.0] * 6
    else:
        dq = [
            vqn,
            vqe,
            vqd,
            (fqn + lam * en) / m_q,
            (fqe + lam * ee) / m_q,
            (fqd + lam * ed) / m_q,
        ]
    dl = [vln, vle, vld, (fln - lam * en) / m_l, (fle - lam * ee) / m_l, (fld - lam * ed) / m_l]

    w_n, zeta = params.attitude_omega_rad_s, params.attitude_damping
    max_rate = params.attitude_max_rate_rad_s
    att: list[float] = []
    acc: list[float] = []
    for angle, rate, target in ((roll, p_rate, roll_t), (pitch, q_rate, pitch_t)):
        a = w_n * w_n * (target - angle) - 2.0 * zeta * w_n * rate
        if (rate >= max_rate and a > 0) or (rate <= -max_rate and a < 0):
            a = 0.0
        att.append(min(max(rate, -max_rate), max_rate))
        acc.append(a)
    dx = np.array(
        [
            *dq,
            *dl,
            att[0],
            att[1],
            r_rate,
            acc[0],
            acc[1],
            (yaw_rate_t - r_rate) / params.yaw_time_constant_s,
            (thrust_cmd - thrust) / params.motor_time_constant_s,
        ]
    )
    return dx, lam, slack


def _enforce_constraints(x: np.ndarray, params: PhysicsParams, held: bool, was_slack: bool) -> bool:
    """Project the cable drift out (in place); returns True on a slack-to-taut jerk."""
    m_q, m_l, cable = params.vehicle_mass_kg, params.load_mass_kg, params.cable_length_m
    d = x[L_POS] - x[Q_POS]
    dist = float(np.linalg.norm(d))
    if dist <= 0.0 or (was_slack and dist < cable):
        return False
    e = d / dist
    share_q = 0.0 if held else m_l / (m_q + m_l)
    share_l = 1.0 - share_q
    excess = dist - cable
    x[Q_POS] += excess * share_q * e
    x[L_POS] -= excess * share_l * e
    radial = float(e @ (x[L_VEL] - x[Q_VEL]))
    jerk = was_slack and radial > 0.0
    if not was_slack or radial > 0.0:
        x[Q_VEL] += radial * share_q * e
        x[L_VEL] -= radial * share_l * e
    return jerk


def _ground(x: np.ndarray, params: PhysicsParams) -> bool:
    """Stop bodies at the ground (in place): the attachment point rests
    ``vehicle_ground_height_m`` above z = 0 (landing gear), the load's centre
    ``load_radius_m`` above it. A body resting there has no velocity (friction). True when
    either touches the ground."""
    touched = False
    for pos, vel, rest in (
        (Q_POS, Q_VEL, -params.vehicle_ground_height_m),
        (L_POS, L_VEL, -params.load_radius_m),
    ):
        if x[pos][2] >= rest and x[vel][2] >= 0.0:
            x[pos.start + 2] = rest
            x[vel] = 0.0
            touched = True
    return touched


def step(
    state: SimState, inputs: Inputs, params: PhysicsParams, dt: float
) -> tuple[SimState, StepInfo]:
    """Advance one fixed RK4 step of ``dt`` seconds with the inputs held constant."""
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    x0 = state.x
    if inputs.attitude_thrust is not None:  # an outside rigid body sets both for the step
        roll, pitch, yaw, thrust = inputs.attitude_thrust
        x0 = x0.copy()
        x0[ATT] = (roll, pitch, yaw)
        x0[ATT_RATE] = 0.0
        x0[THRUST] = thrust
        targets = (roll, pitch, 0.0, thrust)  # with zero rates: no attitude or thrust change
    else:
        targets = fc_targets(inputs.rc_us, params, inputs.motors_on)
    k1, lam, slack = _derivative(x0, targets, inputs, params)
    k2, _, _ = _derivative(x0 + 0.5 * dt * k1, targets, inputs, params, slack)
    k3, _, _ = _derivative(x0 + 0.5 * dt * k2, targets, inputs, params, slack)
    k4, _, _ = _derivative(x0 + dt * k3, targets, inputs, params, slack)
    x = x0 + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    if inputs.held:
        x[Q_POS] = x0[Q_POS]
        x[Q_VEL] = 0.0
    max_rate = params.attitude_max_rate_rad_s
    x[15:17] = np.clip(x[15:17], -max_rate, max_rate)
    jerk = _enforce_constraints(x, params, inputs.held, slack)
    ground = _ground(x, params)
    x[14] = math.remainder(x[14], 2.0 * math.pi)
    return SimState(x, state.t_s + dt), StepInfo(lam, slack, jerk, ground)


def mechanical_energy(state: SimState, params: PhysicsParams) -> float:
    """Kinetic plus gravitational potential energy of both bodies (J), heights from z = 0."""
    x = state.x
    m_q, m_l, g = params.vehicle_mass_kg, params.load_mass_kg, params.g_m_s2
    kinetic = 0.5 * m_q * float(x[Q_VEL] @ x[Q_VEL]) + 0.5 * m_l * float(x[L_VEL] @ x[L_VEL])
    return kinetic - m_q * g * float(x[Q_POS][2]) - m_l * g * float(x[L_POS][2])


@dataclass(frozen=True)
class GustParams:
    """Wind: a mean plus an Ornstein-Uhlenbeck gust per axis (std ``sigma``, correlation
    time ``tau``)."""

    mean_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sigma_m_s: float = 0.0
    tau_s: float = 2.0


def gust_step(
    gust: np.ndarray, params: GustParams, rng: np.random.Generator, dt: float
) -> np.ndarray:
    """Advance the gust part of the wind by ``dt`` (exact OU discretisation)."""
    if params.sigma_m_s <= 0:
        return np.zeros(3)
    a = math.exp(-dt / params.tau_s)
    return a * gust + params.sigma_m_s * math.sqrt(1.0 - a * a) * rng.standard_normal(3)
