"""Record what a :class:`~loadcam.control.loop.ControlLoop` reads, and replay it.

A recording is JSON lines, one per tick: ``t_ns``; ``streams`` (topic -> ``[rx_ns, msg]``,
the messages the loop took that tick); ``commands`` (topic -> ``[[rx_ns, msg], …]``);
``fc`` (the FC's replies in call order, ``[method, payload hex]``: the MSP payload bytes);
``rc`` (the RC frame the loop sent: roll, pitch, yaw, throttle, aux…). The black box does
not carry the ground's commands, the pilot's sticks or the FC's replies, so the
controller's replay golden (``tests/golden/control_replay.jsonl``) is one of these.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import IO, Any

from loadcam.bus import topics
from loadcam.config import Config
from loadcam.control.loop import ControlLoop, FcLink, LoopInputs, LoopOutputs
from loadcam.msp import messages as msp
from loadcam.msp.errors import MspError

# FC method -> the reply type whose payload is recorded
_REPLIES: dict[str, Any] = {
    "cycle": msp.MspAttitude,
    "status": msp.Status,
    "rc": msp.Rc,
    "raw_gps": msp.RawGps,
    "altitude": msp.Altitude,
}


@dataclass
class _Tick:
    streams: dict[str, Any] = field(default_factory=dict)
    commands: dict[str, Any] = field(default_factory=dict)
    fc: list[list[Any]] = field(default_factory=list)
    rc: list[int] | None = None


class Recorder:
    """Wraps a loop's inputs and FC link; :meth:`end_tick` writes the tick's line."""

    def __init__(self, inputs: LoopInputs, fc: FcLink, out: IO[str]) -> None:
        self._inputs, self._fc, self._out = inputs, fc, out
        self._tick = _Tick()
        self._link = fc.link_state  # at the start of the tick being recorded
        self.inputs = _RecordingInputs(self)
        self.fc = _RecordingFc(self)

    def end_tick(self, t_ns: int) -> None:
        t = self._tick
        line = {
            "t_ns": t_ns,
            "link": self._link,
            "streams": t.streams,
            "commands": t.commands,
            "fc": t.fc,
            "rc": t.rc,
        }
        self._out.write(json.dumps(line, separators=(",", ":")) + "\n")
        self._tick = _Tick()
        self._link = self._fc.link_state


def _wire(topic: str, msg: Any) -> dict[str, Any]:
    return topics.wire_dict(topic, msg)


class _RecordingInputs:
    def __init__(self, rec: Recorder) -> None:
        self._rec = rec

    def newest(self, topic: str) -> tuple[int, Any] | None:
        got = self._rec._inputs.newest(topic)
        if got is not None:
            self._rec._tick.streams[topic] = [got[0], _wire(topic, got[1])]
        return got

    def drain(self, topic: str) -> list[tuple[int, Any]]:
        got = self._rec._inputs.drain(topic)
        if got:
            self._rec._tick.commands[topic] = [[rx, _wire(topic, m)] for rx, m in got]
        return got


class _RecordingFc:
    def __init__(self, rec: Recorder) -> None:
        self._rec = rec

    @property
    def link_state(self) -> str:
        return self._rec._fc.link_state

    @property
    def counters(self) -> dict[str, int]:
        return self._rec._fc.counters

    def _call(self, method: str, *args: Any) -> Any:
        reply = getattr(self._rec._fc, method)(*args)
        self._rec._tick.fc.append([method, reply.encode().hex()])
        return reply

    def cycle(self, rc: msp.RcCommand) -> msp.MspAttitude:
        self._rec._tick.rc = list(rc.internal())
        result: msp.MspAttitude = self._call("cycle", rc)
        return result

    def status(self) -> msp.Status:
        result: msp.Status = self._call("status")
        return result

    def rc(self) -> msp.Rc:
        result: msp.Rc = self._call("rc")
        return result

    def raw_gps(self) -> msp.RawGps:
        result: msp.RawGps = self._call("raw_gps")
        return result

    def altitude(self) -> msp.Altitude:
        result: msp.Altitude = self._call("altitude")
        return result

    def read_many(self, commands: Iterable[int]) -> dict[int, bytes]:
        got = self._rec._fc.read_many(commands)
        self._rec._tick.fc.append(["read_many", {str(k): v.hex() for k, v in got.items()}])
        return got

    def set_raw_rc(self, rc: msp.RcCommand) -> None:
        self._rec._fc.set_raw_rc(rc)


def read(lines: Iterable[str]) -> list[dict[str, Any]]:
    return [json.loads(line) for line in lines if line.strip()]


class ReplayInputs:
    def __init__(self) -> None:
        self.tick: dict[str, Any] = {}

    def newest(self, topic: str) -> tuple[int, Any] | None:
        got = self.tick["streams"].get(topic)
        return None if got is None else (got[0], topics.from_json(topic, got[1]))

    def drain(self, topic: str) -> list[tuple[int, Any]]:
        return [(rx, topics.from_json(topic, m)) for rx, m in self.tick["commands"].get(topic, [])]


class ReplayFc:
    def __init__(self) -> None:
        self.link_state = "up"
        self.counters: dict[str, int] = {}
        self.replies: Iterator[list[Any]] = iter(())
        self.sent: list[int] | None = None

    def _next(self, method: str) -> Any:
        got = next(self.replies, None)
        if got is None or got[0] != method:
            raise MspError(f"replay: the recording has {got and got[0]!r} where {method} was asked")
        return _REPLIES[method].decode(bytes.fromhex(got[1]))

    def cycle(self, rc: msp.RcCommand) -> msp.MspAttitude:
        self.sent = list(rc.internal())
        result: msp.MspAttitude = self._next("cycle")
        return result

    def status(self) -> msp.Status:
        result: msp.Status = self._next("status")
        return result

    def rc(self) -> msp.Rc:
        result: msp.Rc = self._next("rc")
        return result

    def raw_gps(self) -> msp.RawGps:
        result: msp.RawGps = self._next("raw_gps")
        return result

    def altitude(self) -> msp.Altitude:
        result: msp.Altitude = self._next("altitude")
        return result

    def read_many(self, commands: Iterable[int]) -> dict[int, bytes]:
        got = next(self.replies, None)
        if got is None or got[0] != "read_many":
            raise MspError(
                f"replay: the recording has {got and got[0]!r} where read_many was asked"
            )
        return {int(k): bytes.fromhex(v) for k, v in got[1].items()}

    def set_raw_rc(self, rc: msp.RcCommand) -> None:
        return None


class _Discard:
    def publish(self, topic: str, msg: Any, t_ns: int) -> str:
        return ""


def replay(
    cfg: Config,
    ticks: list[dict[str, Any]],
    outputs: LoopOutputs | None = None,
    *,
    inputs: ReplayInputs | None = None,
    fc: ReplayFc | None = None,
    recorder: Recorder | None = None,
) -> list[Any]:
    """Feed a recording through a fresh :class:`ControlLoop`; the RC frame of every tick.
    With ``recorder`` (built on ``inputs`` and ``fc``) the replay is recorded again."""
    inputs, fc = inputs or ReplayInputs(), fc or ReplayFc()
    if ticks:
        fc.link_state = ticks[0]["link"]
        if recorder is not None:
            recorder._link = fc.link_state
    loop_in: LoopInputs = inputs if recorder is None else recorder.inputs
    loop_fc: FcLink = fc if recorder is None else recorder.fc
    loop = ControlLoop(cfg, loop_in, outputs or _Discard(), loop_fc, lambda: 0)
    out: list[Any] = []
    for tick in ticks:
        inputs.tick, fc.replies, fc.sent = tick, iter(tick["fc"]), None
        fc.link_state = tick["link"]
        if recorder is not None:
            recorder._link = fc.link_state
        loop.tick(tick["t_ns"])
        if recorder is not None:
            recorder.end_tick(tick["t_ns"])
        out.append(fc.sent)
    return out
