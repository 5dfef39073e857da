"""The 2-axis servo gimbal of the thesis (§7.3.1) as a pure step function.

The flight controller drives two RC servos with the *reversed* vehicle roll and pitch, so the
camera keeps looking down. Here: the commanded servo angles are ``(-roll, -pitch)``, clamped to
the servo travel (``mount.servo.roll_limit_deg`` / ``pitch_limit_deg``) and to what the PWM
range 1000..2000 µs can express; the servos follow with a first-order lag
(``time_constant_s``, discretised exactly: ``a += (cmd - a) (1 - exp(-dt / tau))``); the PWM
sent is ``1500 + us_per_rad * cmd`` µs, clamped to 1000..2000.

``gimbal_rad = (roll, pitch)`` is the camera's rotation relative to the body, applied as
``body_from_gimbal = Rx(gimbal roll) @ Ry(gimbal pitch)`` (outer roll axis on the frame,
inner pitch axis), so ``(-roll, -pitch)`` levels the camera exactly. The *residual tilt*
``achieved - needed`` is what the geometry must account for when the servos saturate or lag.

Modes (``mount.gimbal``): ``level`` = ideal, gimbal_rad = (-roll, -pitch) exactly; ``fixed``
= (0, 0); ``servo`` = this model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from loadcam.config import ServoGimbalConfig
from loadcam.types import Attitude

PWM_CENTRE_US = 1500.0
PWM_MIN_US = 1000.0
PWM_MAX_US = 2000.0
GIMBAL_MODES = ("level", "servo", "fixed")


@dataclass(frozen=True)
class GimbalState:
    """Angles the servos have actually reached, rad (roll, pitch), camera relative to body."""

    angle_rad: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class GimbalOutput:
    """One step's result: the camera's achieved angles relative to the body (what the
    geometry uses), the PWM commands for the (roll, pitch) servos, and the residual tilt
    ``achieved - needed`` (needed = ``(-roll, -pitch)``), all rad except the µs."""

    gimbal_rad: tuple[float, float]
    servo_us: tuple[int, int]
    residual_rad: tuple[float, float]


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def servo_limits_rad(s: ServoGimbalConfig) -> tuple[float, float]:
    """Largest |angle| per axis (roll, pitch): the mechanical travel, or what 1000..2000 µs
    can command, whichever is smaller."""
    pwm_lim = (PWM_MAX_US - PWM_CENTRE_US) / s.us_per_rad
    return (
        min(math.radians(s.roll_limit_deg), pwm_lim),
        min(math.radians(s.pitch_limit_deg), pwm_lim),
    )


def servo_command_rad(attitude: Attitude, servo: ServoGimbalConfig) -> tuple[float, float]:
    """The servo angles commanded for ``attitude``: reversed roll and pitch, clamped."""
    lr, lp = servo_limits_rad(servo)
    return _clamp(-attitude.roll, -lr, lr), _clamp(-attitude.pitch, -lp, lp)


def pwm_us(angle_rad: float, us_per_rad: float) -> int:
    """PWM pulse for a servo angle: 1500 ± us_per_rad·angle, clamped to 1000..2000 µs."""
    return round(_clamp(PWM_CENTRE_US + us_per_rad * angle_rad, PWM_MIN_US, PWM_MAX_US))


def step(
    state: GimbalState,
    attitude: Attitude,
    s: ServoGimbalConfig,
    dt: float,
) -> tuple[GimbalState, GimbalOutput]:
    """Advance the servo gimbal (``mount.servo``) by ``dt`` s towards the command for
    ``attitude``."""
    if not (dt >= 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a finite number >= 0 s, got {dt!r}")
    cmd = servo_command_rad(attitude, s)
    tau = s.time_constant_s
    alpha = 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)
    a_r, a_p = state.angle_rad
    a_r += (cmd[0] - a_r) * alpha
    a_p += (cmd[1] - a_p) * alpha
    out = GimbalOutput(
        gimbal_rad=(a_r, a_p),
        servo_us=(pwm_us(cmd[0], s.us_per_rad), pwm_us(cmd[1], s.us_per_rad)),
        residual_rad=(a_r + attitude.roll, a_p + attitude.pitch),
    )
    return GimbalState((a_r, a_p)), out


def gimbal_for_mode(
    mode: str,
    attitude: Attitude,
    state: GimbalState | None = None,
    servo: ServoGimbalConfig | None = None,
) -> tuple[float, float]:
    """Camera angles relative to the body (roll, pitch) rad for a ``mount.gimbal`` mode.

    ``level``: ``(-roll, -pitch)`` exactly; ``fixed``: ``(0, 0)``; ``servo``: the angles
    in ``state`` when given (the servos' lagging position), else the steady state for
    ``attitude`` (the clamped command; limits from ``servo``, the defaults when None).
    """
    if mode == "level":
        return -attitude.roll, -attitude.pitch
    if mode == "fixed":
        return 0.0, 0.0
    if mode == "servo":
        if state is not None:
            return state.angle_rad
        return servo_command_rad(attitude, servo or ServoGimbalConfig())
    raise ValueError(f"gimbal mode must be one of {', '.join(GIMBAL_MODES)}, got {mode!r}")
