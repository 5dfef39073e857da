"""``loadcam replay LOG.csv [...] [--plot out.png] [--json]``: summarise a black-box log.

Per flight mode: time spent, swing RMS and peak (degrees, the magnitude of the controller's
swing estimate), and tracking RMS (m, the distance between the pose and the effective
setpoint). Where the swing estimate came from (``swing_source``: vision, model — with
which camera-free estimator — or none, :mod:`loadcam.estimate`): time per source and every
change. ``--plot`` draws position and setpoint, swing (the model's stretches marked), and
RC over time, shaded by mode. Several files (a rotated log) are read in order as one flight.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from loadcam import plot
from loadcam.control.blackbox import Log, LogError, number, read_log
from loadcam.errors import CliError
from loadcam.plot import PlotError

MAX_GAP_S = 0.5  # a longer gap between rows (a restart) does not count as time in a mode


@dataclass
class ModeSummary:
    mode: str
    time_s: float = 0.0
    rows: int = 0
    swing_rms_deg: float = math.nan
    swing_peak_deg: float = math.nan
    tracking_rms_m: float = math.nan
    _swing_sq: float = field(default=0.0, repr=False)
    _swing_n: int = field(default=0, repr=False)
    _track_sq: float = field(default=0.0, repr=False)
    _track_n: int = field(default=0, repr=False)

    def public(self) -> dict[str, Any]:
        d = asdict(self)
        return {
            k: (None if isinstance(v, float) and math.isnan(v) else v)
            for k, v in d.items()
            if not k.startswith("_")
        }


def summarise(rows: list[dict[str, str]]) -> dict[str, ModeSummary]:
    """Per-mode figures, in the order the modes first appear."""
    out: dict[str, ModeSummary] = {}
    prev_t: float | None = None
    for row in rows:
        mode = row.get("mode", "") or "?"
        s = out.setdefault(mode, ModeSummary(mode))
        t = number(row, "t_ns") / 1e9
        if prev_t is not None and 0 <= t - prev_t <= MAX_GAP_S:
            s.time_s += t - prev_t
        prev_t = t
        s.rows += 1
        sw = math.hypot(number(row, "swing_about_n_rad"), number(row, "swing_about_e_rad"))
        if math.isfinite(sw):
            deg = math.degrees(sw)
            s._swing_sq += deg * deg
            s._swing_n += 1
            s.swing_peak_deg = deg if math.isnan(s.swing_peak_deg) else max(s.swing_peak_deg, deg)
        pos = [number(row, c) for c in ("pos_n", "pos_e", "pos_d")]
        sp = [number(row, c) for c in ("sp_n", "sp_e", "sp_d")]
        err = math.dist(pos, sp)
        if math.isfinite(err):
            s._track_sq += err * err
            s._track_n += 1
    for s in out.values():
        if s._swing_n:
            s.swing_rms_deg = math.sqrt(s._swing_sq / s._swing_n)
        if s._track_n:
            s.tracking_rms_m = math.sqrt(s._track_sq / s._track_n)
    return out


@dataclass
class SourceSummary:
    """Time per swing source (``model:physics``, ``model:esn`` for the model) and changes."""

    time_s: dict[str, float] = field(default_factory=dict)
    changes: list[tuple[int, str, str]] = field(default_factory=list)  # (t_ns, old, new)


def _source(row: dict[str, str]) -> str:
    src = row.get("swing_source", "")
    if src == "model" and row.get("swing_model"):
        return f"model:{row['swing_model']}"
    return src


def swing_sources(rows: list[dict[str, str]]) -> SourceSummary | None:
    """Where the swing estimate came from, or None for a log without ``swing_source``."""
    if not rows or "swing_source" not in rows[0]:
        return None
    out = SourceSummary()
    prev_t: float | None = None
    prev = ""
    for row in rows:
        src = _source(row) or "?"
        t = number(row, "t_ns") / 1e9
        if prev_t is not None and 0 <= t - prev_t <= MAX_GAP_S:
            out.time_s[prev] = out.time_s.get(prev, 0.0) + t - prev_t
        if prev and src != prev:
            out.changes.append((int(number(row, "t_ns")), prev, src))
        out.time_s.setdefault(src, 0.0)
        prev_t, prev = t, src
    return out


def source_line(sources: SourceSummary) -> str:
    return "swing source: " + ", ".join(f"{k} {v:.1f} s" for k, v in sources.time_s.items())


@dataclass
class PendulumSummary:
    """The pendulum the controller identified (the last estimate of the log), the cable
    length its gains used, and whether the config's length was flagged as off."""

    length_m: float
    length_sd_m: float
    damping_ratio: float
    ready: bool
    cable_used_m: float
    mismatch_flagged: bool


def pendulum_summary(rows: list[dict[str, str]]) -> PendulumSummary | None:
    """The last identified pendulum in the log (a ready estimate preferred), or None."""
    last: dict[str, str] | None = None
    for row in rows:
        if not row.get("pend_length_m"):
            continue
        if last is None or row.get("pend_ready") == "1" or last.get("pend_ready") != "1":
            last = row
    if last is None:
        return None
    flagged = any("cable_mismatch" in (r.get("flags") or "") for r in rows)
    return PendulumSummary(
        number(last, "pend_length_m"),
        number(last, "pend_length_sd_m"),
        number(last, "pend_damping"),
        last.get("pend_ready") == "1",
        number(last, "cable_used_m"),
        flagged,
    )


def pendulum_line(p: PendulumSummary) -> str:
    text = (
        f"pendulum identified: L = {p.length_m:.3f} ± {p.length_sd_m:.3f} m, "
        f"damping ratio {p.damping_ratio:.3f}" + ("" if p.ready else " (not settled yet)")
    )
    if math.isfinite(p.cable_used_m):
        text += f"; gains used L = {p.cable_used_m:.3f} m"
    if p.mismatch_flagged:
        text += "; WARNING: differs from load.cable_length_m by more than cable_warn_fraction"
    return text


def _fmt(v: float, spec: str) -> str:
    return "-" if math.isnan(v) else format(v, spec)


def table(summary: dict[str, ModeSummary]) -> str:
    lines = [
        f"{'mode':<22} {'time s':>8} {'rows':>7} {'swing RMS °':>12} {'swing peak °':>13} {'track RMS m':>12}"
    ]
    for s in summary.values():
        lines.append(
            f"{s.mode:<22} {s.time_s:>8.1f} {s.rows:>7d} {_fmt(s.swing_rms_deg, '12.2f'):>12} "
            f"{_fmt(s.swing_peak_deg, '13.2f'):>13} {_fmt(s.tracking_rms_m, '12.3f'):>12}"
        )
    return "\n".join(lines)


# The setpoint the position law flies to: the reference plus the swing-damping offset
# (eqs 7.34-7.35), so in swing-free modes it leads the vehicle while the load swings.
SP_NORTH = "setpoint north (ref + swing offset)"
SP_EAST = "setpoint east (ref + swing offset)"


def plot_log(rows: list[dict[str, str]], path: str | Path, title: str = "") -> Path:

    t0 = number(rows[0], "t_ns")
    t = [(number(r, "t_ns") - t0) / 1e9 for r in rows]
    modes = [r.get("mode", "") for r in rows]
    fig, axes = plot.time_figure(4, title)
    col = lambda c: [number(r, c) for r in rows]  # noqa: E731
    plot.lines(
        axes[0],
        t,
        {
            "north": col("pos_n"),
            SP_NORTH: col("sp_n"),
            "east": col("pos_e"),
            SP_EAST: col("sp_e"),
        },
        ylabel="position (m)",
        styles={SP_NORTH: "--", SP_EAST: "--"},
    )
    plot.lines(
        axes[1],
        t,
        {"height": [-v for v in col("pos_d")], "setpoint height": [-v for v in col("sp_d")]},
        ylabel="height (m)",
        styles={"setpoint height": "--"},
    )
    on_model = [r.get("swing_source") == "model" for r in rows]
    swing_lines = {
        "swing about north": plot.degrees(col("swing_about_n_rad")),
        "swing about east": plot.degrees(col("swing_about_e_rad")),
    }
    if any(on_model):
        swing_lines["on the model (no vision)"] = [
            v if m else math.nan for v, m in zip(plot.degrees(col("swing_about_n_rad")), on_model)
        ]
    plot.lines(axes[2], t, swing_lines, ylabel="swing (°)")
    plot.lines(
        axes[3],
        t,
        {k: col(f"rc_{k}") for k in ("roll", "pitch", "yaw", "throttle")},
        ylabel="RC (µs)",
    )
    for ax in axes:
        plot.shade_spans(ax, t, modes)
    axes[0].legend(loc="upper right", fontsize="small", ncol=2)
    return plot.save(fig, path)


# --------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "logs", nargs="+", metavar="LOG.csv", help="black-box log file(s), in order"
    )
    parser.add_argument("--plot", metavar="PNG", help="also draw position, swing and RC over time")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:

    logs: list[Log] = []
    for name in args.logs:
        try:
            logs.append(read_log(name))
        except LogError as exc:
            raise CliError(str(exc)) from exc
    rows = [r for log in logs for r in log.rows]
    if not rows:
        raise CliError(f"{args.logs[0]}: no rows to summarise")
    torn = sum(log.torn_lines for log in logs)
    summary = summarise(rows)
    sources = swing_sources(rows)
    events = [(r["t_ns"], r["events"]) for r in rows if r.get("events")]
    pend = pendulum_summary(rows)
    if args.json:
        print(
            json.dumps(
                {
                    "files": [str(log.path) for log in logs],
                    "rows": len(rows),
                    "torn_lines": torn,
                    "modes": [s.public() for s in summary.values()],
                    "pendulum": None if pend is None else asdict(pend),
                    "events": [{"t_ns": int(t), "events": e.split("|")} for t, e in events],
                    "swing_sources_s": sources.time_s if sources else None,
                    "swing_source_changes": [
                        {"t_ns": t, "old": a, "new": b} for t, a, b in sources.changes
                    ]
                    if sources
                    else None,
                },
                indent=2,
            )
        )
    else:
        print(
            f"{len(rows)} rows from {len(logs)} file(s)"
            + (f"; {torn} torn line(s) dropped (crash)" if torn else "")
        )
        print(table(summary))
        if pend is not None:
            print(pendulum_line(pend))
        t0 = number(rows[0], "t_ns")
        for t, e in events:
            print(f"  {(int(t) - t0) / 1e9:8.2f} s  {e.replace('|', ', ')}")
        if sources is not None:
            print(source_line(sources))
            for ts, a, b in sources.changes:
                print(f"  {(ts - t0) / 1e9:8.2f} s  swing source {a} > {b}")
    if args.plot:
        try:
            path = plot_log(rows, args.plot, title=Path(args.logs[0]).name)
        except PlotError as exc:
            raise CliError(str(exc)) from exc
        print(f"wrote {path}")
    return 0
