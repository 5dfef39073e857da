"""Safety checks of the controller, pure functions: pose jumps, pilot stick override, the
failsafe command, and whether the FC's attitude explains the vehicle's motion. The limits
on angle, slew and throttle live in the laws (:mod:`loadcam.control.laws`) and the RC edge
never leaves 1000..2000 µs."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from loadcam.control.inputs import PilotInput, PoseSample
from loadcam.control.laws import AttitudeCommand, Sticks


def pose_jump(last: PoseSample | None, new: PoseSample, jump_m: float) -> float | None:
    """The distance (m) by which ``new`` jumped from where ``last`` predicts the vehicle to
    be, when it is beyond ``jump_m`` (a mocap body swap, thesis §7.5), else None."""
    if last is None:
        return None
    dt = min(max((new.rx_ns - last.rx_ns) / 1e9, 0.0), 1.0)
    vel = last.vel or (0.0, 0.0, 0.0)
    pred = tuple(last.pos[i] + vel[i] * dt for i in range(3))
    dist = math.dist(pred, new.pos)
    return dist if dist > jump_m else None


def stick_override(
    pilot: PilotInput, sent: Sticks | Sequence[Sticks] | None, deadband_us: float
) -> bool:
    """True when the pilot moved a stick beyond ``deadband_us``.

    * A ground joystick (``sent`` None): roll, pitch or yaw more than the deadband from
      centre (1500).
    * Sticks read back from the FC (MSP_RC; ``sent`` = the frames loadcam sent recently,
      newest last): while the FC flies loadcam's MSP channels, MSP_RC reads back those
      frames, and late (the FC's RX task refreshes them at its own pace, 33 Hz or less, so
      the echo may be several loops old). So the read-back is the pilot only when it is more
      than the deadband (roll, pitch, yaw or throttle) from *every* recent frame: matching
      any one of them, all four channels within the deadband, it is loadcam's own echo."""
    s = pilot.sticks
    if sent is None or (not isinstance(sent, Sticks) and not sent):
        return (
            max(abs(s.roll_us - 1500), abs(s.pitch_us - 1500), abs(s.yaw_us - 1500)) > deadband_us
        )
    frames = (sent,) if isinstance(sent, Sticks) else sent
    for ref in frames:
        moved = max(
            abs(s.roll_us - ref.roll_us),
            abs(s.pitch_us - ref.pitch_us),
            abs(s.yaw_us - ref.yaw_us),
            abs(s.throttle_us - ref.throttle_us),
        )
        if moved <= deadband_us:
            return False  # our own frame, read back
    return True


def failsafe_command(
    elapsed_s: float, hover_us: float, hold_s: float, descent_us: float
) -> AttitudeCommand:
    """Level attitude, no yaw rate, hover throttle for ``hold_s``, then ``descent_us`` below
    it (a slow descent); the laws' slew limits soften the change."""
    throttle = hover_us if elapsed_s < hold_s else hover_us - descent_us
    return AttitudeCommand(0.0, 0.0, 0.0, throttle)


# --------------------------------------------------------------------------- attitude check


@dataclass(frozen=True)
class AttitudeCheck:
    """Does the FC's attitude explain how the vehicle accelerates? Low-passed over ``tau``:
    the pose's velocity (its rate is the low-passed acceleration) and the acceleration the
    reported tilt gives (``(1 + mu) g tan tilt`` plus the cable's pull ``mu g sin swing``).
    ``over_s``: how long the difference has been above the bound."""

    v_n: float | None = None
    v_e: float = 0.0
    p_n: float = 0.0
    p_e: float = 0.0
    residual: float = 0.0  # m/s^2, the last difference's magnitude
    over_s: float = 0.0


def attitude_check(
    st: AttitudeCheck,
    vel_ne: tuple[float, float],
    predicted_ne: tuple[float, float],
    tau_s: float,
    bound_m_s2: float,
    dt: float,
) -> AttitudeCheck:
    """One step of the check (:class:`AttitudeCheck`). A wrong horizon in the FC (its
    estimate off: angle mode then holds the wrong attitude) or an FC that does not follow
    its commands shows as a lasting difference; wind and drag as a small one."""
    if st.v_n is None:
        return AttitudeCheck(vel_ne[0], vel_ne[1], predicted_ne[0], predicted_ne[1])
    k = dt / (tau_s + dt)
    a_n, a_e = (vel_ne[0] - st.v_n) / tau_s, (vel_ne[1] - st.v_e) / tau_s
    v_n, v_e = st.v_n + k * (vel_ne[0] - st.v_n), st.v_e + k * (vel_ne[1] - st.v_e)
    p_n = st.p_n + k * (predicted_ne[0] - st.p_n)
    p_e = st.p_e + k * (predicted_ne[1] - st.p_e)
    residual = math.hypot(a_n - p_n, a_e - p_e)
    over = st.over_s + dt if residual > bound_m_s2 else 0.0
    return AttitudeCheck(v_n, v_e, p_n, p_e, residual, over)
