"""The wire messages, one typed definition per topic (docs/design.md, "Topics and schema").

Each JSON topic has one frozen :class:`msgspec.Struct`; units are in the field names.
Fields without a default are required on the wire; a field with a default (``None``) may be
absent, and is left out of the JSON when it has no value (``control/state`` writes every
field, ``null`` included). Field order is the JSON's order. :func:`loadcam.bus.topics.decode`
returns these types and :func:`loadcam.bus.topics.encode` writes them (schema 1).
"""

from __future__ import annotations

import enum
from typing import Any

import msgspec

SCHEMA = 1

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


class Mode(enum.StrEnum):
    """The controller's flight modes; all but ``failsafe`` can be selected (``control/mode``)."""

    MANUAL = "manual"
    POSITION_HOLD = "position_hold"
    SWING_FREE_LOITER = "swing_free_loiter"
    SWING_FREE_TRAJECTORY = "swing_free_trajectory"
    FAILSAFE = "failsafe"  # entered by the controller itself when its inputs are lost


SELECTABLE_MODES: tuple[Mode, ...] = tuple(m for m in Mode if m is not Mode.FAILSAFE)


class TrajectoryKind(enum.StrEnum):
    """Reference trajectories; the ground may request ``REQUESTABLE_TRAJECTORIES``."""

    CIRCLE = "circle"
    FIGURE8 = "figure8"
    STEP = "step"
    HOVER = "hover"  # internal: hold the centre
    POINT = "point"  # internal: a smooth move to the centre


REQUESTABLE_TRAJECTORIES = (TrajectoryKind.CIRCLE, TrajectoryKind.FIGURE8, TrajectoryKind.STEP)


class Message(msgspec.Struct, frozen=True, kw_only=True, omit_defaults=True):
    """Every message carries ``t_ns`` (the sender's CLOCK_MONOTONIC, ns); 0 = stamp at send."""

    t_ns: int = 0


class Load(Message, frozen=True, kw_only=True, omit_defaults=True):
    """``load`` (track, every frame). ``swing_rad`` is [about north, about east]."""

    seq: int
    t_capture_ns: int
    valid: bool
    pixel: Vec2 | None
    area_px: float  # 0 when no blob was measured
    # 0..1: the probability that the detection is right (its load direction within 1 deg),
    # calibrated from the detector's score of the chosen blob (docs/vision.md); 0 on a miss;
    # absent from older trackers
    confidence: float | None = None
    load_ned_m: Vec3 | None
    swing_rad: Vec2 | None
    latency_ms: float
    reason: str | None = None  # "ok" or why the frame gave no load
    attitude_stale: bool | None = None
    roi: bool | None = None
    gimbal_rad: Vec2 | None = None


class Status(Message, frozen=True, kw_only=True, omit_defaults=True):
    """``status`` (track and control, ``bus.status_hz``): health, counters, the last error."""

    process: str
    state: str
    fps: float
    # track
    detection_rate: float | None = None
    latency_ms: dict[str, Any] | None = None  # end-to-end (capture to publish) p50/p99
    processing_ms: dict[str, Any] | None = None
    drops: dict[str, int] | None = None
    source: dict[str, Any] | None = None
    peers: int | None = None  # Zenoh peers and routers connected
    attitude: dict[str, Any] | None = None
    # both
    counters: dict[str, Any]
    last_error: str | None
    # control
    overruns: int | None = None
    rate_hz: float | None = None  # the loop's rate now: below configured when the MSP link
    rate_hz_configured: float | None = None  # cannot deliver it (loadcam/msp/pacing.py)
    paced_by_link: str | None = None  # e.g. "paced to 42 Hz of 100 (link delivers 47 cycles/s)"
    link_state: str | None = None
    mode: Mode | None = None
    armed: bool | None = None
    fc_armed: bool | None = None
    fc_arming_disabled: list[str] | None = None
    last_event: str | None = None


class VehicleAttitude(Message, frozen=True, kw_only=True, omit_defaults=True):
    """``vehicle/attitude`` (control, FC rate): loadcam's convention (pitch nose up)."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float


class VehiclePose(Message, frozen=True, kw_only=True, omit_defaults=True):
    """``vehicle/pose`` (a pose source, >= 20 Hz)."""

    pos_ned_m: Vec3
    vel_ned_m_s: Vec3 | None = None
    yaw_rad: float
    source: str | None = None


class SimTruth(Message, frozen=True, kw_only=True, omit_defaults=True):
    """``sim/truth`` (the simulator, physics rate)."""

    t_sim_s: float
    vehicle_pos_ned_m: Vec3
    vehicle_vel_ned_m_s: Vec3 | None = None
    load_ned_m: Vec3
    load_pos_ned_m: Vec3 | None = None
    swing_rad: Vec2
    swing_deg: float | None = None
    attitude_rad: Vec3 | None = None
    thrust_n: float | None = None
    tension_n: float | None = None
    slack: bool | None = None
    rc_us: list[int | float] | None = None  # roll, pitch, yaw, throttle
    armed: bool | None = None
    failsafe: bool | None = None
    held: bool | None = None
    phase: str | None = None
    camera_on: bool | None = None
    ref_ned_m: Vec3 | None = None


class ControlState(Message, frozen=True, kw_only=True, omit_defaults=False):
    """``control/state`` (control, ``control.state_hz`` and on every mode or arm event).
    Every field is written, ``null`` included (readers index it)."""

    mode: Mode
    armed: bool | None = None
    setpoint_ned_m: Vec3 | None
    rc_us: dict[str, Any]  # roll, pitch, yaw, throttle µs and aux {"<channel>": µs}
    flags: list[str] | None = None
    swing: dict[str, Any] | None = None
    swing_offset_m: Vec2 | None = None  # [n, e] the swing damping moves the setpoint by
    swing_source: str | None = None  # vision | model | none (loadcam.estimate.fallback)
    events: list[dict[str, Any]] | None = None
    last_event: str | None = None
    pose_ned_m: Vec3 | None = None
    fc_armed: bool | None = None
    # the pendulum identified in flight (loadcam.control.pendulum.state_fields): length_m,
    # length_sd_m, damping_ratio, swing_s, ready, config_length_m, used_length_m
    pendulum: dict[str, Any] | None = None


class ModeCommand(Message, frozen=True, kw_only=True, omit_defaults=True):
    """``control/mode`` (ground)."""

    mode: Mode


class SetpointCommand(Message, frozen=True, kw_only=True, omit_defaults=True):
    """``control/setpoint`` (ground): the point held in the hold modes."""

    pos_ned_m: Vec3
    yaw_rad: float | None = None


class TrajectoryCommand(Message, frozen=True, kw_only=True, omit_defaults=True):
    """``control/trajectory`` (ground)."""

    kind: TrajectoryKind
    center_ned_m: Vec3
    size_m: float
    period_s: float
    swing_free: bool
    yaw_rad: float | None = None


class ArmCommand(Message, frozen=True, kw_only=True, omit_defaults=True):
    """``control/arm`` (ground); the controller never arms by itself."""

    arm: bool


class SticksUs(msgspec.Struct, frozen=True, kw_only=True, omit_defaults=True):
    """RC sticks and AUX channels (``aux[0]`` is channel 5), PWM µs."""

    roll: int | float
    pitch: int | float
    yaw: int | float
    throttle: int | float
    aux: tuple[int | float, ...] = ()


class ManualCommand(Message, frozen=True, kw_only=True, omit_defaults=True):
    """``control/manual`` (a ground joystick, >= 20 Hz while used)."""

    rc_us: SticksUs


def _plain(obj: Any) -> Any:
    """A numpy scalar (or anything with ``.item()``) as the Python number it holds."""
    if hasattr(obj, "item"):
        return obj.item()
    raise NotImplementedError(f"{type(obj).__name__} is not a JSON value")


def _lists(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [_lists(v) for v in value]
    if isinstance(value, dict):
        return {k: _lists(v) for k, v in value.items()}
    return value


def to_dict(msg: msgspec.Struct) -> dict[str, Any]:
    """The message as plain JSON values, as ``json.loads`` of the wire gives them (arrays as
    lists; without ``schema``)."""
    out: dict[str, Any] = _lists(msgspec.to_builtins(msg, enc_hook=_plain))
    return out


def required_fields(cls: type[msgspec.Struct]) -> tuple[str, ...]:
    """The fields a message of ``cls`` must carry (those without a default)."""
    return tuple(
        f.name
        for f in msgspec.structs.fields(cls)
        if f.default is msgspec.NODEFAULT and f.default_factory is msgspec.NODEFAULT
    )
