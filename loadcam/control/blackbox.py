"""The controller's black box: one CSV row per loop, readable after a crash.

Format: a header row, then one row per control step with the columns of :data:`COLUMNS`
(monotonic time ns, mode, armed, pose with its velocity and stamp, attitude, the last load
vector, the swing estimate and its source — ``vision``, ``model`` (with which camera-free
estimator and its predicted error, :mod:`loadcam.estimate`) or ``none`` —, the effective
setpoint, the RC sent, flags and mode-change events). Numbers are plain
decimal, missing values empty, flags and events ``|``-separated.

Crash safety: every row goes to the file in one ``write`` of a whole line, and the file is
flushed to the OS at least every ``blackbox.flush_s``, so a process killed with SIGKILL
loses at most the last ``flush_s`` of rows and may leave one torn last line; the reader
(:func:`read_log`) drops such a line and says so. Files rotate at ``blackbox.max_bytes``
(``control-<start>-<pid>-<n>.csv``, each with its header); the oldest beyond
``blackbox.keep_files`` are deleted.
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from loadcam.control.inputs import PoseSample
    from loadcam.control.laws import Vec3
    from loadcam.control.step import Outputs
    from loadcam.types import Attitude

COLUMNS: tuple[str, ...] = (
    "t_ns",
    "mode",
    "armed",
    "pos_n",
    "pos_e",
    "pos_d",
    "yaw_rad",
    "vel_n",
    "vel_e",
    "vel_d",
    "pose_t_ns",
    "roll_rad",
    "pitch_rad",
    "att_yaw_rad",
    "load_n",
    "load_e",
    "load_d",
    "swing_about_n_rad",  # docs/design.md §3's swing_rad[0]: atan2(e, d)
    "swing_about_e_rad",  # swing_rad[1]: atan2(n, d)
    "swing_rate_about_n_rad_s",
    "swing_rate_about_e_rad_s",
    "swing_age_s",
    "swing_source",
    "swing_model",
    "swing_error_rad",
    "phys_n_rad",
    "phys_e_rad",
    "phys_error_rad",
    "esn_n_rad",
    "esn_e_rad",
    "esn_error_rad",
    "sp_n",
    "sp_e",
    "sp_d",
    "rc_roll",
    "rc_pitch",
    "rc_yaw",
    "rc_throttle",
    "rc_aux",
    "flags",
    "events",
    # the pendulum identified in flight (loadcam.control.pendulum) and the length in use
    "pend_length_m",
    "pend_length_sd_m",
    "pend_damping",
    "pend_ready",
    "cable_used_m",
)
HEADER = ",".join(COLUMNS) + "\n"


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.6g}"
    s = str(v)
    if any(c in s for c in ',"\n\r'):
        return '"' + s.replace('"', '""').replace("\n", " ").replace("\r", " ") + '"'
    return s


def format_row(row: dict[str, Any]) -> str:
    """One CSV line (with its newline) for a row dict keyed by :data:`COLUMNS`."""
    return ",".join(_cell(row.get(c)) for c in COLUMNS) + "\n"


def make_row(
    now_ns: int,
    out: Outputs,
    pose: PoseSample | None,
    attitude: Attitude | None,
    load_ned: Vec3 | None,
) -> dict[str, Any]:
    """The row for one controller step (what :meth:`BlackBox.write` takes)."""
    est, sp = out.swing, out.setpoint
    row: dict[str, Any] = {
        "t_ns": now_ns,
        "mode": out.mode,
        "armed": out.armed,
        "flags": "|".join(out.flags),
        "events": "|".join(f"{e.kind}:{e.old}>{e.new}:{e.cause}" for e in out.events),
        "rc_roll": out.sticks.roll_us,
        "rc_pitch": out.sticks.pitch_us,
        "rc_yaw": out.sticks.yaw_us,
        "rc_throttle": out.sticks.throttle_us,
        "rc_aux": " ".join(f"{k}={v}" for k, v in sorted(out.aux.items())),
    }
    if pose is not None:
        row.update(pos_n=pose.pos[0], pos_e=pose.pos[1], pos_d=pose.pos[2], yaw_rad=pose.yaw)
        row["pose_t_ns"] = pose.t_ns if pose.t_ns is not None else pose.rx_ns
        if pose.vel is not None:
            row.update(vel_n=pose.vel[0], vel_e=pose.vel[1], vel_d=pose.vel[2])
    if attitude is not None:
        row.update(roll_rad=attitude.roll, pitch_rad=attitude.pitch, att_yaw_rad=attitude.yaw)
    if load_ned is not None:
        row.update(load_n=load_ned[0], load_e=load_ned[1], load_d=load_ned[2])
    if est is not None:
        row.update(
            # the estimator's angle_n = atan2(n, d) is the tilt about east, and so on
            swing_about_n_rad=est.angle_e,
            swing_about_e_rad=est.angle_n,
            swing_rate_about_n_rad_s=est.rate_e,
            swing_rate_about_e_rad_s=est.rate_n,
            swing_age_s=est.age_s,
        )
    if sp is not None:
        row.update(sp_n=sp[0], sp_e=sp[1], sp_d=sp[2])
    row["swing_source"] = out.swing_source
    choice = out.swing_choice
    if choice is not None:
        if choice.source == "model":
            row.update(swing_model=choice.model, swing_error_rad=choice.predicted_error_rad)
        if choice.physics is not None:
            row.update(zip(("phys_n_rad", "phys_e_rad", "phys_error_rad"), choice.physics))
        if choice.esn is not None:
            row.update(zip(("esn_n_rad", "esn_e_rad", "esn_error_rad"), choice.esn))
    pend = out.pendulum
    if pend is not None:
        row.update(
            pend_length_m=pend.length_m,
            pend_length_sd_m=pend.length_sd_m,
            pend_damping=pend.damping_ratio,
            pend_ready=pend.ready,
        )
    if out.cable_length_m > 0:
        row["cable_used_m"] = out.cable_length_m
    return row


class BlackBox:
    """Writes rows to rotating CSV files in ``folder``."""

    def __init__(
        self,
        folder: str | Path,
        *,
        max_bytes: int = 50_000_000,
        flush_s: float = 0.5,
        keep_files: int = 20,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.max_bytes = max_bytes
        self.flush_s = flush_s
        self.keep_files = keep_files
        self._clock = clock
        self._stem = f"control-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
        self._index = 0
        self._file: io.TextIOWrapper | None = None
        self._bytes = 0
        self._last_flush = clock()
        self.rows = 0
        self.files: list[Path] = []
        self._open_next()

    @property
    def path(self) -> Path:
        return self.files[-1]

    def _open_next(self) -> None:
        if self._file is not None:
            self._file.close()
        self._index += 1
        path = self.folder / f"{self._stem}-{self._index:03d}.csv"
        # line-buffering off: rows are batched and flushed on the flush_s period
        self._file = open(path, "w", encoding="utf-8", newline="")  # noqa: SIM115
        self._file.write(HEADER)
        self._file.flush()
        self._bytes = len(HEADER)
        self.files.append(path)
        self._prune()

    def _prune(self) -> None:
        logs = sorted(self.folder.glob("control-*.csv"), key=lambda p: p.stat().st_mtime)
        for old in logs[: max(0, len(logs) - self.keep_files)]:
            if old not in self.files[-1:]:
                old.unlink(missing_ok=True)

    def write(self, row: dict[str, Any]) -> None:
        assert self._file is not None
        line = format_row(row)
        if self._bytes + len(line) > self.max_bytes and self._bytes > len(HEADER):
            self._open_next()
        self._file.write(line)
        self._bytes += len(line)
        self.rows += 1
        now = self._clock()
        if now - self._last_flush >= self.flush_s:
            self._file.flush()
            self._last_flush = now

    def flush(self) -> None:
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.flush()
            self._file.close()
            self._file = None


# --------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class Log:
    path: Path
    columns: tuple[str, ...]
    rows: list[dict[str, str]]
    torn_lines: int  # incomplete lines dropped (a crash mid-write leaves at most one)


class LogError(ValueError):
    """A file that is not a black-box log (the reason says why)."""


def read_log(path: str | Path) -> Log:
    """Parse a black-box CSV; a torn last line (no newline, or too few cells) is dropped
    and counted, a bad header or a bad line in the middle raises :class:`LogError`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise LogError(f"cannot read {p}: {exc.strerror or exc}") from exc
    if not text:
        raise LogError(f"{p} is empty (not a black-box log)")
    lines = text.split("\n")
    torn = 0
    if lines[-1] == "":
        lines.pop()
    elif lines:
        lines.pop()  # no newline at the end: the write was cut short
        torn += 1
    if not lines:
        raise LogError(f"{p} has no complete header line")
    reader = csv.reader(lines)
    header = tuple(next(reader))
    if "t_ns" not in header or "mode" not in header:
        raise LogError(f"{p} is not a black-box log: header is {','.join(header)[:80]!r}")
    rows: list[dict[str, str]] = []
    parsed = list(reader)
    for i, cells in enumerate(parsed):
        if len(cells) != len(header):
            if i == len(parsed) - 1:
                torn += 1
                continue
            raise LogError(f"{p}: line {i + 2} has {len(cells)} cells, expected {len(header)}")
        rows.append(dict(zip(header, cells)))
    return Log(p, header, rows, torn)


def number(row: dict[str, str], column: str) -> float:
    """A numeric cell, NaN when empty."""
    v = row.get(column, "")
    return float(v) if v else math.nan
