"""The controller's inputs as small validated types, parsed from typed bus messages.

Every parser takes a message already checked by :func:`loadcam.bus.topics.decode` (types,
required fields, no NaN) and checks the ranges the controller relies on; a bad message
raises :class:`InputError` whose ``reason`` the process counts. Times: ``rx_ns``
is when the message arrived here (CLOCK_MONOTONIC), used for staleness, because a pose
source's clock may be another host's; ``t_capture_ns`` of a load is the tracker's clock on
this vehicle, used for latency compensation.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from loadcam.control.laws import Sticks, Vec3
from loadcam.control.trajectory import TrajectorySpec
from loadcam.schema import (
    REQUESTABLE_TRAJECTORIES,
    SELECTABLE_MODES,
    ArmCommand,
    Load,
    ManualCommand,
    Mode,
    ModeCommand,
    SetpointCommand,
    TrajectoryCommand,
    VehiclePose,
)


class InputError(ValueError):
    """A message the controller cannot use; ``reason`` is a short counter name."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


@dataclass(frozen=True)
class PoseSample:
    pos: Vec3
    vel: Vec3 | None
    yaw: float
    rx_ns: int
    t_ns: int | None = None  # the sender's stamp: its differences are free of network jitter


@dataclass(frozen=True)
class LoadSample:
    seq: int
    t_capture_ns: int
    valid: bool
    load_ned: Vec3 | None
    rx_ns: int


@dataclass(frozen=True)
class PilotInput:
    """Sticks and AUX channels (``aux[0]`` is channel 5) from the pilot's radio (MSP_RC) or
    a ground joystick (``control/manual``)."""

    sticks: Sticks
    aux: tuple[int, ...]
    rx_ns: int

    def channel(self, number: int) -> int | None:
        """The value of RC channel ``number`` (1-based) when it is an AUX channel we have."""
        i = number - 5
        return self.aux[i] if 0 <= i < len(self.aux) else None


@dataclass(frozen=True)
class ModeRequest:
    mode: Mode


@dataclass(frozen=True)
class SetpointRequest:
    pos: Vec3
    yaw: float | None


@dataclass(frozen=True)
class TrajectoryRequest:
    spec: TrajectorySpec


@dataclass(frozen=True)
class ArmRequest:
    arm: bool


Command = ModeRequest | SetpointRequest | TrajectoryRequest | ArmRequest


def _finite(v: tuple[float, ...], name: str, reason: str) -> Vec3:
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise InputError(reason, f"{name} must be [n, e, d] finite numbers, got {list(v)}")
    return (float(v[0]), float(v[1]), float(v[2]))


def parse_pose(msg: VehiclePose, rx_ns: int) -> PoseSample:
    pos = _finite(msg.pos_ned_m, "pos_ned_m", "bad_pose")
    vel = None if msg.vel_ned_m_s is None else _finite(msg.vel_ned_m_s, "vel_ned_m_s", "bad_pose")
    if max(abs(x) for x in pos) > 1e5:
        raise InputError("bad_pose", f"pos_ned_m out of range: {list(pos)}")
    return PoseSample(pos, vel, float(msg.yaw_rad), rx_ns, msg.t_ns or None)


def parse_load(msg: Load, rx_ns: int) -> LoadSample:
    load = None
    if msg.valid:
        if msg.load_ned_m is None:
            raise InputError("bad_load", "a valid load needs load_ned_m")
        load = _finite(msg.load_ned_m, "load_ned_m", "bad_load")
        if not load[2] > 0:
            raise InputError("bad_load", f"load_ned_m must hang below (d > 0), got {list(load)}")
    return LoadSample(msg.seq, msg.t_capture_ns, msg.valid, load, rx_ns)


def parse_mode(msg: ModeCommand) -> ModeRequest:
    if msg.mode not in SELECTABLE_MODES:
        names = ", ".join(SELECTABLE_MODES)
        raise InputError("unknown_mode", f"mode must be one of {names}, got {str(msg.mode)!r}")
    return ModeRequest(msg.mode)


def parse_setpoint(msg: SetpointCommand) -> SetpointRequest:
    pos = _finite(msg.pos_ned_m, "pos_ned_m", "bad_setpoint")
    return SetpointRequest(pos, None if msg.yaw_rad is None else float(msg.yaw_rad))


def parse_trajectory(msg: TrajectoryCommand) -> TrajectoryRequest:
    if msg.kind not in REQUESTABLE_TRAJECTORIES:
        names = ", ".join(REQUESTABLE_TRAJECTORIES)
        raise InputError("bad_trajectory", f"kind must be one of {names}, got {str(msg.kind)!r}")
    center = _finite(msg.center_ned_m, "center_ned_m", "bad_trajectory")
    yaw = 0.0 if msg.yaw_rad is None else float(msg.yaw_rad)
    try:
        spec = TrajectorySpec(
            msg.kind, center, float(msg.size_m), float(msg.period_s), yaw, swing_free=msg.swing_free
        )
    except ValueError as exc:
        raise InputError("bad_trajectory", str(exc)) from exc
    return TrajectoryRequest(spec)


def parse_arm(msg: ArmCommand) -> ArmRequest:
    return ArmRequest(msg.arm)


def _us(v: float, name: str) -> int:
    if not math.isfinite(v) or not 800 <= v <= 2200:
        raise InputError("bad_manual", f"rc_us.{name} must be in 800..2200 µs, got {v!r}")
    return round(min(max(v, 1000), 2000))


def parse_manual(msg: ManualCommand, rx_ns: int) -> PilotInput:
    rc = msg.rc_us
    sticks = Sticks(
        _us(rc.roll, "roll"),
        _us(rc.pitch, "pitch"),
        _us(rc.yaw, "yaw"),
        _us(rc.throttle, "throttle"),
    )
    if len(rc.aux) > 14:
        raise InputError("bad_manual", f"rc_us.aux must be up to 14 channels, got {len(rc.aux)}")
    aux = tuple(_us(v, f"aux[{i}]") for i, v in enumerate(rc.aux))
    return PilotInput(sticks, aux, rx_ns)


# topic -> the parser of a ground command, for the loops that drain the command queues
COMMAND_PARSERS: dict[str, Callable[[Any], Command]] = {
    "control/mode": parse_mode,
    "control/setpoint": parse_setpoint,
    "control/trajectory": parse_trajectory,
    "control/arm": parse_arm,
}
