"""``loadcam monitor``: every vehicle heard on the bus, as a live table (ground laptop).

    loadcam monitor [--config FILE] [--vehicle ID] [--connect tcp/HOST:PORT] [--listen ...]
                    [--json] [--preview DIR] [--record DIR] [--duration S]
    loadcam monitor --replay FILE        # the table from a recorded stream

Subscribes to ``loadcam/*/**`` (or ``loadcam/ID/**``) and keeps, per vehicle, the newest
message of each topic (:class:`Fleet`, fed in the caller's thread from the bus queue). The
table (:func:`render_table`, plain text; redrawn twice a second with ANSI clear-screen on a
terminal, printed once a second otherwise) shows the detection state, swing angles (deg),
load vector (m), tracker fps and latency, the controller's mode and RC output, the cable
length it identified in flight (``~`` still settling, ``!`` off the config by more than
``control.cable_warn_fraction``), and ``STALE`` when a vehicle has gone quiet for longer than 3 status periods.

``--json`` prints one line per message instead of the table; ``--record DIR`` writes every
message received to ``DIR/monitor-<time>.jsonl`` as ``{"key", "t_rx_ns", "msg"}`` (binary
topics: ``"msg": null`` and ``"bytes": n``); ``--preview DIR`` saves the tracker's preview
JPEGs as ``DIR/<vehicle>-<n>.jpg``. ``--replay FILE`` reads such a recording and prints the
table as it stood at the end of it (the clock is the recorded receive time).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from loadcam.bus import topics
from loadcam.bus.ground import DEFAULT_WAIT_S as DEFAULT_WAIT_S
from loadcam.bus.ground import (
    Reach,
    RecordError,
    add_wait_argument,
    read_record,
    record_line,
)
from loadcam.bus.session import Received, add_bus_arguments, config_from_args, open_bus
from loadcam.config import load_config
from loadcam.errors import CliError
from loadcam.timing import now_ns

STALE_AFTER_S = topics.TOPICS["status"].stale_after_s()  # 3 status periods
CLEAR = "\x1b[H\x1b[2J"


@dataclass
class VehicleView:
    """What the monitor knows about one vehicle: the newest message per topic (and per
    process for ``status``) and when it arrived."""

    vehicle_id: str
    latest: dict[str, dict[str, Any]] = field(default_factory=dict)
    t_rx_ns: dict[str, int] = field(default_factory=dict)
    status: dict[str, dict[str, Any]] = field(default_factory=dict)  # by process
    counts: dict[str, int] = field(default_factory=dict)
    last_rx_ns: int = 0

    def add(self, item: Received) -> None:
        self.counts[item.topic] = self.counts.get(item.topic, 0) + 1
        self.t_rx_ns[item.topic] = item.t_rx_ns
        self.last_rx_ns = max(self.last_rx_ns, item.t_rx_ns)
        if item.msg is None:
            return
        msg = topics.wire_dict(item.topic, item.msg)  # the table reads plain JSON values
        self.latest[item.topic] = msg
        if item.topic == "status":
            self.status[str(msg.get("process", "?"))] = msg


class Fleet:
    """Every vehicle heard, by id."""

    def __init__(self) -> None:
        self.vehicles: dict[str, VehicleView] = {}
        self.messages = 0

    def add(self, item: Received) -> None:
        view = self.vehicles.get(item.vehicle_id)
        if view is None:
            view = self.vehicles[item.vehicle_id] = VehicleView(item.vehicle_id)
        view.add(item)
        self.messages += 1


# --------------------------------------------------------------------------- the table


def _num(v: Any, fmt: str, scale: float = 1.0) -> str:
    if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v):
        return format(v * scale, fmt)
    return "-"


def _vec(v: Any, fmt: str, scale: float = 1.0) -> str:
    if isinstance(v, list) and v:
        return " ".join(_num(x, fmt, scale) for x in v)
    return "-"


def _rc(rc: Any) -> str:
    if isinstance(rc, dict):
        parts = [
            f"{name[0].upper()}{_num(rc.get(name), '.0f')}"
            for name in ("roll", "pitch", "yaw", "throttle")
            if name in rc
        ]
        return " ".join(parts) or "-"
    if isinstance(rc, list):
        return " ".join(_num(x, ".0f") for x in rc[:4])
    return "-"


COLUMNS = (
    ("vehicle", 10),
    ("detect", 8),
    ("swing N/E deg", 14),
    ("load n e d m", 18),
    ("fps", 6),
    ("lat ms p50/p99", 15),
    ("track", 11),
    ("mode", 21),
    ("rc us", 24),
    ("cable id m", 12),
    ("heard", 12),
)


def vehicle_row(view: VehicleView, now_ns: int, stale_after_s: float = STALE_AFTER_S) -> list[str]:
    load = view.latest.get("load", {})
    track = view.status.get("track", {})
    control = view.status.get("control", {})
    state = view.latest.get("control/state", {})
    if "load" not in view.latest:
        detect = "-"
    elif load.get("valid"):
        detect = "tracked"
    else:
        detect = str(load.get("reason", "lost"))[:8]
    lat = track.get("latency_ms") if isinstance(track.get("latency_ms"), dict) else {}
    latency = f"{_num(lat.get('p50'), '.1f')}/{_num(lat.get('p99'), '.1f')}" if lat else "-"
    if not latency.strip("-/"):
        latency = _num(load.get("latency_ms"), ".1f") if load else "-"
    mode = state.get("mode") or control.get("mode") or "-"
    if state.get("armed") or control.get("armed"):
        mode = f"{mode}*"
    age_s = (now_ns - view.last_rx_ns) / 1e9
    heard = f"STALE {age_s:.0f}s" if age_s > stale_after_s else f"{age_s:.1f}s ago"
    return [
        view.vehicle_id,
        detect,
        _vec(load.get("swing_rad"), "+.1f", 180.0 / math.pi),
        _vec(load.get("load_ned_m"), "+.2f"),
        _num(track.get("fps"), ".1f"),
        latency,
        str(track.get("state", "-")),
        str(mode),
        _rc(state.get("rc_us")),
        _pendulum(state),
        heard,
    ]


def _pendulum(state: dict[str, Any]) -> str:
    """The cable length the controller identified in flight: ``1.02`` settled, ``~1.02``
    still settling, ``!0.81`` off the configured length (flag ``cable_mismatch``)."""
    pend = state.get("pendulum")
    if not isinstance(pend, dict) or not isinstance(pend.get("length_m"), int | float):
        return "-"
    mark = "!" if "cable_mismatch" in (state.get("flags") or ()) else ""
    mark += "" if pend.get("ready") else "~"
    return f"{mark}{pend['length_m']:.2f}"


def render_table(
    fleet: Fleet, now_ns: int, *, footer: str = "", stale_after_s: float = STALE_AFTER_S
) -> str:
    """The fleet table; a vehicle unheard for ``stale_after_s`` (3 status periods) is STALE."""
    """The whole table as plain text (one line per vehicle, sorted by id)."""
    header = "  ".join(name.ljust(width) for name, width in COLUMNS).rstrip()
    lines = [header, "-" * len(header)]
    for vid in sorted(fleet.vehicles):
        cells = vehicle_row(fleet.vehicles[vid], now_ns, stale_after_s)
        lines.append("  ".join(c[:w].ljust(w) for c, (_, w) in zip(cells, COLUMNS)).rstrip())
    if not fleet.vehicles:
        lines.append("(no vehicle heard yet)")
    if footer:
        lines.append(footer)
    return "\n".join(lines)


# --------------------------------------------------------------------------- records


def replay(path: Path, out: IO[str] = sys.stdout, *, json_lines: bool = False) -> Fleet:
    """Feed a recording through a Fleet and print the table as of its last message."""
    fleet = Fleet()
    bad = 0
    last_t = 0
    for item in read_record(path):
        if isinstance(item, str):
            bad += 1
            print(f"monitor: {item} (skipped)", file=sys.stderr)
            continue
        fleet.add(item)
        last_t = max(last_t, item.t_rx_ns)
        if json_lines:
            print(json.dumps(record_line(item), separators=(",", ":")), file=out)
    if not json_lines:
        footer = f"{fleet.messages} messages replayed from {path}, {bad} bad lines skipped"
        print(render_table(fleet, last_t, footer=footer), file=out)
    return fleet


# --------------------------------------------------------------------------- the command


def add_arguments(parser: argparse.ArgumentParser) -> None:

    parser.add_argument("--config", metavar="FILE", help="config with the bus section (ground)")
    parser.add_argument("--json", action="store_true", help="one JSON line per message")
    parser.add_argument("--preview", metavar="DIR", help="save preview JPEGs into DIR")
    parser.add_argument("--record", metavar="DIR", help="record every message as JSON lines")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    parser.add_argument("--replay", metavar="FILE", help="render the table from a recording")
    add_wait_argument(parser)
    add_bus_arguments(parser)


def _iter_live(q: Any, end_ns: int | None) -> Iterable[Received | None]:
    """Messages from the queue, with None every 0.1 s of silence (time to redraw)."""

    while end_ns is None or now_ns() < end_ns:
        yield q.get(0.1)


def run(args: argparse.Namespace) -> int:

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CliError(f"--duration must be > 0 seconds, got {args.duration}")
    if not (math.isfinite(args.wait) and args.wait >= 0):
        raise CliError(f"--wait must be >= 0 seconds, got {args.wait}")
    if args.replay:
        path = Path(args.replay)
        if not path.is_file():
            raise CliError(f"--replay {path}: no such file")
        try:
            replay(path, json_lines=args.json)
        except RecordError as exc:
            raise CliError(str(exc)) from exc
        except OSError as exc:
            raise CliError(f"--replay {path}: {exc.strerror or exc}") from exc
        return 0
    preview_dir = _out_dir(args.preview, "--preview")
    record_dir = _out_dir(args.record, "--record")
    cfg = config_from_args(load_config(args.config), args)
    bus = open_bus(cfg)
    stale_s = topics.stale_after_s("status", cfg)  # the fleet's bus.status_hz
    pattern = f"{topics.PREFIX}/{args.vehicle or '*'}/**"
    record: IO[str] | None = None
    try:
        q = bus.subscribe_pattern(pattern)
        if record_dir is not None:
            path = record_dir / f"monitor-{time.strftime('%Y%m%d-%H%M%S')}.jsonl"
            record = path.open("w", encoding="utf-8")
            print(f"monitor: recording to {path}", file=sys.stderr)
        where = ", ".join(cfg.bus.connect) or "local peers"
        print(f"monitor: listening to {pattern} via {where}", file=sys.stderr, flush=True)
        fleet = Fleet()
        tty = sys.stdout.isatty()
        redraw_ns = int((0.5 if tty else 1.0) * 1e9)
        next_draw = now_ns() + redraw_ns
        previews: dict[str, int] = {}
        end = None if args.duration is None else now_ns() + int(args.duration * 1e9)
        reach = Reach(bus, list(cfg.bus.connect), args.wait)
        try:
            for item in _iter_live(q, end):
                why = reach.failed(now_ns())
                if why is not None:
                    print(f"loadcam monitor: {why}", file=sys.stderr, flush=True)
                    return 1
                if item is not None:
                    fleet.add(item)
                    line = record_line(item)
                    if record is not None:
                        record.write(json.dumps(line, separators=(",", ":")) + "\n")
                    if args.json:
                        print(json.dumps(line, separators=(",", ":")), flush=True)
                    if preview_dir is not None and item.topic == "preview" and item.payload:
                        n = previews.get(item.vehicle_id, 0)
                        (preview_dir / f"{item.vehicle_id}-{n:06d}.jpg").write_bytes(item.payload)
                        previews[item.vehicle_id] = n + 1
                now = now_ns()
                # no empty table while a --connect endpoint has not answered yet
                if not args.json and reach.reached and now >= next_draw:
                    next_draw = now + redraw_ns
                    _draw(fleet, now, bus.counters.snapshot(), tty, stale_s)
        except KeyboardInterrupt:
            pass
        if not args.json:
            _draw(fleet, now_ns(), bus.counters.snapshot(), False, stale_s)
    finally:
        if record is not None:
            record.close()
        bus.close()
    return 0


def _draw(
    fleet: Fleet, now: int, counters: dict[str, Any], tty: bool, stale_after_s: float
) -> None:
    dropped = ", ".join(f"{k} {v}" for k, v in sorted(counters["dropped"].items())) or "none"
    footer = f"{fleet.messages} messages; dropped: {dropped}"
    text = render_table(fleet, now, footer=footer, stale_after_s=stale_after_s)
    print((CLEAR + text) if tty else text + "\n", flush=True)


def _out_dir(value: str | None, flag: str) -> Path | None:

    if not value:
        return None
    path = Path(value)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"{flag} {path}: {exc.strerror or exc}") from exc
    return path
