"""The one table of Zenoh topics (docs/design.md), after openpilot's ``cereal/services.py``.

Every key is ``loadcam/<vehicle_id>/<topic>``; each JSON topic points at its message type in
:mod:`loadcam.schema`. :func:`decode` returns that type or raises :class:`MessageError`
whose ``reason`` the caller counts; :func:`encode` writes one (schema 1).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from typing import Any

import msgspec

from loadcam import schema
from loadcam.config import Config
from loadcam.errors import MessageError as MessageError  # re-exported
from loadcam.schema import SCHEMA, Message
from loadcam.timing import now_ns

PREFIX = "loadcam"
VEHICLE_ID_RE = re.compile(r"^[a-z0-9_-]+$")


@dataclass(frozen=True)
class Topic:
    name: str
    rate_hz: float  # expected rate; 0 = on demand (never stale)
    # The message type; None for a JSON object checked elsewhere (config/detect: the config).
    type: type[Message] | None = None
    json: bool = True  # False: binary payload (camera frames, preview JPEG)
    rate_key: str = ""  # the config key that sets the rate ("section.key"), if one does

    @property
    def required(self) -> tuple[str, ...]:
        return () if self.type is None else schema.required_fields(self.type)

    def stale_after_s(self, periods: float = 3.0) -> float:
        """How old the newest message may be before a consumer calls it stale."""
        return math.inf if self.rate_hz <= 0 else periods / self.rate_hz


TOPICS: dict[str, Topic] = {
    t.name: t
    for t in (
        Topic("load", 30.0, schema.Load, rate_key="camera.fps"),
        Topic("status", 2.0, schema.Status, rate_key="bus.status_hz"),
        Topic("preview", 0.0, json=False),
        Topic("vehicle/attitude", 100.0, schema.VehicleAttitude, rate_key="control.rate_hz"),
        Topic("vehicle/pose", 100.0, schema.VehiclePose),
        Topic("sim/truth", 100.0, schema.SimTruth),
        Topic("control/state", 20.0, schema.ControlState, rate_key="control.state_hz"),
        Topic("control/mode", 0.0, schema.ModeCommand),
        Topic("control/setpoint", 0.0, schema.SetpointCommand),
        Topic("control/trajectory", 0.0, schema.TrajectoryCommand),
        Topic("control/arm", 0.0, schema.ArmCommand),
        Topic("control/manual", 20.0, schema.ManualCommand),
        Topic("config/detect", 0.0),
        Topic("camera/frame", 30.0, json=False, rate_key="camera.fps"),
    )
}


def rates(cfg: Config) -> dict[str, float]:
    """Each streamed topic's expected rate under ``cfg`` (the table's where no key sets it)."""
    out = {}
    for name, t in TOPICS.items():
        rate = t.rate_hz
        if t.rate_key:
            section, key = t.rate_key.split(".")
            rate = float(getattr(getattr(cfg, section), key))
        out[name] = rate
    return out


def stale_after_s(topic: str, cfg: Config | None = None, periods: float = 3.0) -> float:
    """How old ``topic``'s newest message may be before it is stale (``periods`` periods)."""
    rate = TOPICS[topic].rate_hz if cfg is None else rates(cfg)[topic]
    return math.inf if rate <= 0 else periods / rate


def key_for(vehicle_id: str, topic: str) -> str:
    if not VEHICLE_ID_RE.match(vehicle_id):
        raise ValueError(f"vehicle id must match [a-z0-9_-]+, got {vehicle_id!r}")
    if topic not in TOPICS:
        raise ValueError(f"unknown topic {topic!r} (known: {', '.join(TOPICS)})")
    return f"{PREFIX}/{vehicle_id}/{topic}"


def parse_key(key: str) -> tuple[str, str]:
    """``loadcam/<id>/<topic>`` -> (id, topic); raises MessageError for other keys."""
    parts = key.split("/", 2)
    if len(parts) != 3 or parts[0] != PREFIX:
        raise MessageError("bad_key", f"not a loadcam key: {key!r}")
    vid, topic = parts[1], parts[2]
    if not VEHICLE_ID_RE.match(vid):
        raise MessageError("bad_vehicle_id", f"vehicle id {vid!r} does not match [a-z0-9_-]+")
    if topic not in TOPICS:
        raise MessageError("unknown_topic", f"unknown topic {topic!r}")
    return vid, topic


def _finite_json(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, list | tuple):
        return all(_finite_json(v) for v in value)
    if isinstance(value, dict):
        return all(_finite_json(v) for v in value.values())
    return True


def _typed(topic: str, fields: dict[str, Any], as_type: type[Message] | None = None) -> Any:
    """``fields`` as the topic's message type (or ``as_type``, a subclass of it that carries
    extra fields); MessageError (missing_field, bad_type)."""
    cls = TOPICS[topic].type
    if as_type is not None:
        if cls is None or not issubclass(as_type, cls):
            raise TypeError(f"{as_type.__name__} is not a {topic} message type")
        cls = as_type
    if cls is None:
        return fields
    try:
        return msgspec.convert(fields, cls)
    except msgspec.ValidationError as exc:
        reason = "missing_field" if "missing required field" in str(exc) else "bad_type"
        raise MessageError(reason, f"{topic}: {exc}") from exc


def message(topic: str, fields: dict[str, Any]) -> Any:
    """Build ``topic``'s typed message from plain fields (ground tools, scenario scripts),
    checked as :func:`decode` checks a received one."""
    if not _finite_json(fields):
        raise MessageError("not_finite", f"{topic} message has NaN or infinity")
    return _typed(topic, fields)


def wire_dict(
    topic: str, msg: Message | dict[str, Any], *, t_ns: int | None = None
) -> dict[str, Any]:
    """What :func:`encode` writes, as plain JSON values: ``schema`` and ``t_ns`` first. A
    dict is checked into the topic's type first (:func:`message`)."""
    spec = TOPICS[topic]
    if isinstance(msg, dict):
        msg = message(topic, msg)
    if spec.type is not None and not isinstance(msg, spec.type):
        raise MessageError("bad_type", f"{topic} needs a {spec.type.__name__}, got {type(msg)}")
    fields = schema.to_dict(msg) if isinstance(msg, Message) else dict(msg)
    stamp = fields.pop("t_ns", 0)
    fields.pop("schema", None)
    return {"schema": SCHEMA, "t_ns": t_ns if t_ns is not None else stamp or now_ns(), **fields}


def encode(topic: str, msg: Message | dict[str, Any], *, t_ns: int | None = None) -> bytes:
    """One message as UTF-8 JSON (:func:`wire_dict`); refuses NaN, a missing field and a
    message of another topic's type."""
    out = wire_dict(topic, msg, t_ns=t_ns)
    try:
        return json.dumps(out, separators=(",", ":"), allow_nan=False).encode()
    except ValueError as exc:
        raise MessageError("not_finite", f"{topic} message has NaN or infinity") from exc


def decode(topic: str, payload: bytes | str, as_type: type[Message] | None = None) -> Any:
    """Parse and check one message into the topic's type (:func:`from_json`)."""
    try:
        msg = json.loads(payload)
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise MessageError("bad_json", f"{topic}: {exc}") from exc
    return from_json(topic, msg, as_type)


def from_json(topic: str, msg: Any, as_type: type[Message] | None = None) -> Any:
    """Check one parsed JSON message into the topic's type (a dict for ``config/detect``);
    raises MessageError (reason: not_object, bad_schema, missing_field, not_finite,
    bad_type)."""
    if not isinstance(msg, dict):
        raise MessageError("not_object", f"{topic}: payload is {type(msg).__name__}, not an object")
    if msg.get("schema") != SCHEMA:
        raise MessageError(
            "bad_schema", f"{topic}: schema {msg.get('schema')!r}, expected {SCHEMA}"
        )
    if not isinstance(msg.get("t_ns"), int) or isinstance(msg.get("t_ns"), bool):
        raise MessageError("missing_field", f"{topic}: t_ns must be an integer")
    if not _finite_json(msg):
        raise MessageError("not_finite", f"{topic}: NaN or infinity in message")
    return _typed(topic, msg, as_type)
