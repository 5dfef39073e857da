"""The simulator's own black box: the truth and tracker logs (CSV) a run writes, which
the report (:mod:`loadcam.sim.report`) reads back.

``truth.csv``: one row per ``sim.truth_rate_hz`` tick of simulated time: the run's clock
``t_s`` (host time since the start, the controller's clock: the script, the phases and the
references use it), simulated time ``t_sim_s`` (behind ``t_s`` by the pauses the world made
for a stalled process), host time ``t_ns`` (CLOCK_MONOTONIC, the clock the camera frames
are stamped with), scenario
``phase`` (setup, settle, manoeuvre, after, disarm), flags, the vehicle's position and velocity
(NED m, m/s), the load vector (attachment -> load, NED m), swing angles (rad, docs/design.md §3;
``swing_deg`` = the cable's angle from the vertical), attitude (rad), thrust and cable
tension (N), the RC the flight controller acts on (µs, internal order) and the
scenario's reference position (NED m), and how far the physics was behind the host clock
when the row was written (``lag_ms``, real time only). ``track.csv``: one row per ``load`` message the
tracker published (capture time, validity, swing estimate). ``scenario.json``: the
scenario, cable length, pendulum period and the manoeuvre's start and end (simulated s).
The report's figures cover the log up to ``t_stop_s``, where the scenario disarms.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

TRUTH_COLUMNS = (
    "t_s",
    "t_sim_s",
    "t_ns",
    "phase",
    "armed",
    "failsafe",
    "held",
    "slack",
    "camera_on",
    "qn",
    "qe",
    "qd",
    "vqn",
    "vqe",
    "vqd",
    "ln",
    "le",
    "ld",
    "swing_n_rad",
    "swing_e_rad",
    "swing_deg",
    "roll",
    "pitch",
    "yaw",
    "thrust_n",
    "tension_n",
    "rc_roll",
    "rc_pitch",
    "rc_yaw",
    "rc_throttle",
    "ref_n",
    "ref_e",
    "ref_d",
    "lag_ms",
)
TRACK_COLUMNS = (
    "t_rx_ns",
    "seq",
    "t_capture_ns",
    "valid",
    "swing_n_rad",
    "swing_e_rad",
    "latency_ms",
)
TEXT_COLUMNS = ("phase",)


class CsvLog:
    """A CSV log with a header row, flushed at least every ``flush_s``."""

    def __init__(self, path: Path, columns: Sequence[str], flush_s: float = 0.5) -> None:
        self.path = path
        self.columns = tuple(columns)
        self._file: IO[str] = path.open("w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file)
        self._writer.writerow(self.columns)
        self._flush_s = flush_s
        self._last_flush = time.monotonic()
        self.rows = 0

    def write(self, row: Mapping[str, Any]) -> None:
        self._writer.writerow([_cell(row.get(c, "")) for c in self.columns])
        self.rows += 1
        now = time.monotonic()
        if now - self._last_flush >= self._flush_s:
            self._file.flush()
            self._last_flush = now

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()


def _cell(v: Any) -> Any:
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float):
        return f"{v:.6g}" if abs(v) < 1e6 else repr(v)
    return v


def read_log(path: Path) -> dict[str, np.ndarray]:
    """Columns of a CSV log as arrays (floats; text columns as str arrays). A torn last
    line (the writer killed mid-row) is skipped."""
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            raise ValueError(f"{path}: empty log (no header row)")
        rows = [r for r in reader if len(r) == len(header)]
    out: dict[str, np.ndarray] = {}
    for i, name in enumerate(header):
        values = [r[i] for r in rows]
        if name in TEXT_COLUMNS:
            out[name] = np.array(values, dtype=str)
        else:
            out[name] = np.array([float(v) if v != "" else math.nan for v in values])
    return out
