"""``loadcam sim --sweep AXES``: the swing-free figures over the conditions a user flies in.

One axis at a time, the others at the config's values, each point flies the step and the
figure-of-eight with and without swing-free control (``loadcam.sim.scenarios``) and keeps
their with/without ratios, the swing settling time and what the controller identified:

* ``cable``: cable length 0.5, 1, 2, 3 m (the config right);
* ``error``: the config's cable length wrong by -20, -10, +10, +20 % (the true cable is
  ``load.cable_length_m``; the config says ``(1 + e)`` times it);
* ``mass``: load mass 5, 15, 30 % of the vehicle (the config right);
* ``latency``: camera latency 20, 60, 120 ms;
* ``fps``: camera frame rate 15, 30, 60 fps;
* ``gust``: gusts of 0, 0.5, 1.0 m/s standard deviation (``sim.gust_sigma_m_s``, 2 s
  correlation).

Writes ``OUT/sweep.csv`` (one row per point), ``OUT/sweep.md`` (the same as a table) and
``OUT/sweep.png`` (one panel per axis: step residual and figure-of-eight RMS ratios against
the swept value, the issue's targets as lines); every run's logs stay in
``OUT/<axis>_<value>/``. Meant for ``--fast`` (a point takes ~30-60 s of one core with
``--vision model``); in real time it takes ~4 min a point.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from loadcam import plot as lp
from loadcam.config import Config, replace_section

SCENARIOS = ("step", "step_no_swing_free", "figure8", "figure8_no_swing_free")
STEP_TARGET, STEP_TARGET_WRONG, FIGURE8_TARGET = 0.10, 0.15, 0.35


@dataclass(frozen=True)
class Axis:
    name: str
    label: str
    values: tuple[float, ...]
    apply: Callable[[Config, float], Config]


def _cable(cfg: Config, v: float) -> Config:
    return replace_section(cfg, "load", {"cable_length_m": v})


def _error(cfg: Config, v: float) -> Config:
    """The config says (1 + v) times the true cable (``load.cable_length_m`` is the truth)."""
    true_m = cfg.load.cable_length_m
    cfg = replace_section(cfg, "sim", {"cable_length_m": true_m})
    return replace_section(cfg, "load", {"cable_length_m": true_m * (1.0 + v)})


def _mass(cfg: Config, v: float) -> Config:
    vehicle = cfg.control.mass_kg - cfg.load.mass_kg
    load = v * vehicle
    cfg = replace_section(cfg, "load", {"mass_kg": load})
    return replace_section(cfg, "control", {"mass_kg": vehicle + load})


def _latency(cfg: Config, v: float) -> Config:
    return replace_section(cfg, "camera", {"latency_ms": v})


def _fps(cfg: Config, v: float) -> Config:
    return replace_section(cfg, "camera", {"fps": v})


def _gust(cfg: Config, v: float) -> Config:
    return replace_section(cfg, "sim", {"gust_sigma_m_s": v})


AXES: dict[str, Axis] = {
    a.name: a
    for a in (
        Axis("cable", "cable length (m)", (0.5, 1.0, 2.0, 3.0), _cable),
        Axis("error", "config's cable length error", (-0.2, -0.1, 0.1, 0.2), _error),
        Axis("mass", "load mass / vehicle mass", (0.05, 0.15, 0.30), _mass),
        Axis("latency", "camera latency (ms)", (20.0, 60.0, 120.0), _latency),
        Axis("fps", "camera frame rate (fps)", (15.0, 30.0, 60.0), _fps),
        Axis("gust", "gust std (m/s)", (0.0, 0.5, 1.0), _gust),
    )
}

COLUMNS = (
    "axis",
    "value",
    "step_ratio",
    "step_settling_s",
    "figure8_ratio",
    "figure8_tracking_m",
    "identified_length_m",
    "true_length_m",
    "config_length_m",
    "host_stalls",
)


def axes_list(text: str) -> list[str]:
    """The axes named in ``text`` ('all' or comma-separated); ValueError naming the known."""
    names = list(AXES) if text == "all" else [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in AXES]
    if bad or not names:
        raise ValueError(f"--sweep takes all or some of {', '.join(AXES)}; got {text!r}")
    return names


def point_row(axis: str, value: float, rep: dict[str, Any]) -> dict[str, Any]:
    """One row of the table from a run's report (``loadcam.sim.batch.run_many``)."""
    sc, comp = rep["scenarios"], rep["comparisons"]
    step, f8 = sc.get("step", {}), sc.get("figure8", {})
    # the identifier's estimate from the run without swing-free control (the load swings
    # longest there), else from the swing-free step
    ident = next(
        (
            sc[n].get("pendulum_length_m")
            for n in ("step_no_swing_free", "figure8_no_swing_free", "step")
            if n in sc and sc[n].get("pendulum_length_m") is not None
        ),
        None,
    )
    stalls = sum(int(f.get("sim_pauses") or 0) for f in sc.values())
    return {
        "axis": axis,
        "value": value,
        "step_ratio": comp.get("step", {}).get("residual_swing_ratio"),
        "step_settling_s": step.get("settling_s"),
        "figure8_ratio": comp.get("figure8", {}).get("rms_swing_ratio"),
        "figure8_tracking_m": f8.get("tracking_rms_m"),
        "identified_length_m": ident,
        "true_length_m": step.get("true_cable_length_m"),
        "config_length_m": step.get("cable_length_m"),
        "host_stalls": stalls,
    }


def _cell(v: Any) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def markdown(rows: Sequence[dict[str, Any]]) -> str:
    head = "| " + " | ".join(COLUMNS) + " |"
    sep = "|" + "---|" * len(COLUMNS)
    body = ["| " + " | ".join(_cell(r.get(c)) for c in COLUMNS) + " |" for r in rows]
    return "\n".join([head, sep, *body]) + "\n"


def plot(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    plt = lp.pyplot()
    names = list(dict.fromkeys(r["axis"] for r in rows))
    fig, axes = plt.subplots(1, len(names), figsize=(3.6 * len(names), 3.4), squeeze=False)
    for ax, name in zip(axes[0], names):
        pts = [r for r in rows if r["axis"] == name]
        x = [r["value"] for r in pts]
        for key, label, style in (
            ("step_ratio", "step residual ratio", "o-"),
            ("figure8_ratio", "figure-8 RMS ratio", "s-"),
        ):
            y = [math.nan if r[key] is None else r[key] for r in pts]
            ax.plot(x, y, style, label=label)
        step_target = STEP_TARGET_WRONG if name == "error" else STEP_TARGET
        ax.axhline(step_target, color="C0", ls=":", lw=0.8)
        ax.axhline(FIGURE8_TARGET, color="C1", ls=":", lw=0.8)
        ax.set_xlabel(AXES[name].label)
        ax.set_ylim(bottom=0)
        ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel("with / without swing-free")
    axes[0][0].legend(loc="upper left", fontsize="small")
    fig.tight_layout()
    return lp.save(fig, path, dpi=90)


def run_sweep(
    cfg: Config,
    names: Sequence[str],
    out: Path,
    run_point: Callable[[Config, Path], dict[str, Any]],
    say: Callable[[str], None] = print,
    plots: bool = True,
) -> list[dict[str, Any]]:
    """Fly every point of the named axes (``run_point(cfg, folder) -> report``), write the
    table, the CSV and the plot; returns the rows."""
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    for name in names:
        axis = AXES[name]
        for value in axis.values:
            point_cfg = axis.apply(cfg, value)
            folder = out / f"{name}_{value:g}"
            say(f"== sweep {name} = {value:g}")
            rows.append(point_row(name, value, run_point(point_cfg, folder)))
            with (out / "sweep.csv").open("w", newline="", encoding="utf-8") as f:
                w = csv.DictWriter(f, fieldnames=COLUMNS)
                w.writeheader()
                w.writerows(rows)
            (out / "sweep.md").write_text(markdown(rows), encoding="utf-8")
    if plots:
        try:
            plot(rows, out / "sweep.png")
        except lp.PlotError as exc:
            say(f"sweep plot skipped: {exc}")
    return rows
