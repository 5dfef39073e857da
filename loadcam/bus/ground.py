"""What the ground tools (``loadcam monitor``, ``loadcam view``) share: the recording format
of ``monitor --record`` and the check that a ``--connect`` endpoint answered.

A recording is JSON lines ``{"key", "t_rx_ns", "msg"}`` (binary topics: ``"msg": null`` and
``"bytes": n``); :func:`read_record` yields each as a :class:`Received` with the typed
message, a bad line as its one-line reason, and raises :class:`RecordError` when the file
is not a recording at all.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import zenoh

from loadcam.bus import topics
from loadcam.bus.session import Received
from loadcam.timing import now_ns

DEFAULT_WAIT_S = 10.0


def record_line(item: Received) -> dict[str, Any]:
    """One received message in the recording format."""
    msg = None if item.msg is None else topics.wire_dict(item.topic, item.msg)
    line: dict[str, Any] = {"key": item.key, "t_rx_ns": item.t_rx_ns, "msg": msg}
    if item.msg is None:
        line["bytes"] = len(item.payload or b"")
    return line


class RecordError(ValueError):
    """A file that is not a ``monitor --record`` recording (the whole file, not one line)."""


def _record_item(text: bytes) -> Received:
    line = json.loads(text.decode("utf-8"))
    if not isinstance(line, dict):
        raise ValueError(f"a line must be a JSON object, got {type(line).__name__}")
    missing = [k for k in ("key", "t_rx_ns") if k not in line]
    if missing:
        raise ValueError(f"no {' or '.join(repr(k) for k in missing)} field")
    vid, topic = topics.parse_key(str(line["key"]))
    t_rx = line["t_rx_ns"]
    if not isinstance(t_rx, int) or isinstance(t_rx, bool):
        raise ValueError("t_rx_ns must be an integer")
    return Received(str(line["key"]), vid, topic, t_rx, line.get("msg"))


def read_record(path: Path) -> Iterator[Received | str]:
    """The messages of a recording, in order; a bad line yields its one-line reason.
    Raises :class:`RecordError` when the first line is not a record at all (a wrong file)."""
    shaped = 0  # lines that are records, whether or not their message checks out
    with path.open("rb") as f:
        for n, text in enumerate(f, 1):
            if not text.strip():
                continue
            try:
                item = _record_item(text)
            except UnicodeDecodeError:
                reason = "not UTF-8 text"
            except json.JSONDecodeError as exc:
                reason = f"not a JSON line ({exc.msg} at column {exc.colno})"
            except (ValueError, TypeError, topics.MessageError) as exc:
                reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            else:
                shaped += 1
                try:
                    if item.msg is not None:
                        item = dataclasses.replace(item, msg=topics.from_json(item.topic, item.msg))
                except (ValueError, TypeError, topics.MessageError) as exc:
                    yield f"{path}:{n}: {exc}"
                    continue
                yield item
                continue
            if shaped == 0:
                raise RecordError(
                    f"{path} is not a `loadcam monitor --record` recording (line {n}: {reason})"
                )
            yield f"{path}:{n}: {reason}"


def add_wait_argument(parser: argparse.ArgumentParser) -> None:
    """``--wait S`` of the ground tools (monitor, view): how long a --connect may go unanswered."""
    parser.add_argument(
        "--wait",
        type=float,
        default=DEFAULT_WAIT_S,
        metavar="S",
        help="with --connect: give up (exit 1) when no Zenoh peer or router answers within "
        f"S seconds (default {DEFAULT_WAIT_S:g}; 0 = keep trying for ever)",
    )


def zenoh_neighbours(bus: Any) -> int:
    """Zenoh peers and routers the bus's session is connected to right now."""
    try:
        info = bus.session.info
        return len(list(info.peers_zid())) + len(list(info.routers_zid()))
    except zenoh.ZError:  # a session closing under us
        return 0


class Reach:
    """Did a ``--connect`` endpoint answer within ``wait_s``? Checked twice a second."""

    def __init__(self, bus: Any, endpoints: list[str], wait_s: float) -> None:
        self.bus, self.endpoints = bus, endpoints
        self.deadline = now_ns() + int(wait_s * 1e9) if endpoints and wait_s > 0 else None
        self.wait_s = wait_s
        self.reached = not endpoints
        self._next = 0

    def failed(self, now: int) -> str | None:
        """None while reached or still in time; else the one-line reason to give up."""
        if self.reached or self.deadline is None or now < self._next:
            return None
        self._next = now + 500_000_000
        if zenoh_neighbours(self.bus) > 0:
            self.reached = True
            return None
        if now < self.deadline:
            return None
        return (
            f"nothing answered at {', '.join(self.endpoints)} within {self.wait_s:g} s "
            "(is the vehicle's loadcam or gateway running, and the address right? "
            "--wait 0 keeps trying)"
        )
