"""Scenarios one after the other and their report: what ``loadcam sim`` and ``loadcam demo``
both run (their command modules only parse arguments and print)."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import signal
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import Any

from loadcam.config import Config
from loadcam.plot import PlotError
from loadcam.sim import report, runner
from loadcam.sim.fast import run_fast
from loadcam.sim.scenarios import CAMERA_OFF_BASELINES, COMPARISONS, SCENARIOS
from loadcam.sim.sitl import flight_summary


def _sigterm(_signum: int, _frame: FrameType | None) -> None:
    raise KeyboardInterrupt


@contextlib.contextmanager
def interrupt_on_sigterm() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt inside (so the runs tear their children down as on
    Ctrl-C); the old handler is back afterwards."""
    old = signal.signal(signal.SIGTERM, _sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def run_many(
    cfg: Config,
    names: list[str],
    out: Path,
    *,
    settle_s: float | None = None,
    after_s: float | None = None,
    plots: bool = True,
    announce: Callable[[str], None] | None = None,
    fast: bool = False,
    vision: str = "model",
    fc_spec: str = "sim",
    bus_port: int | None = None,
) -> dict[str, Any]:
    """Run the named scenarios one after the other (``fast``: :func:`loadcam.sim.fast.run_fast`,
    else :func:`loadcam.sim.runner.run_scenario`); returns the report."""
    status = runner.StatusLine()
    results: dict[str, Any] = {}
    for name in names:
        sc = SCENARIOS[name]
        if settle_s is not None:
            sc = dataclasses.replace(sc, settle_s=settle_s)
        if after_s is not None:
            sc = dataclasses.replace(sc, after_s=after_s)
        status.print(f"== scenario {name}: {sc.description}")
        if fast:
            results[name] = run_fast(cfg, sc, out / name, vision=vision, status=status)
        else:
            results[name] = runner.run_scenario(
                cfg,
                sc,
                out / name,
                status=status,
                announce=announce,
                fc_spec=fc_spec,
                bus_port=bus_port,
            )
    return build_report(cfg, names, out, results, plots=plots, fast=fast, vision=vision)


def build_report(
    cfg: Config,
    names: list[str],
    out: Path,
    results: dict[str, Any],
    *,
    plots: bool = True,
    fast: bool = False,
    vision: str = "model",
) -> dict[str, Any]:
    """The report of the runs in ``out`` (figures per scenario, comparisons, targets, plots)."""
    rep: dict[str, Any] = {
        "scenarios": results,
        "comparisons": report.comparisons(results, COMPARISONS),
        "cable_length_m": _one({f.get("cable_length_m") for f in results.values()})
        or cfg.load.cable_length_m,
        "load_mass_kg": cfg.load.mass_kg,
        "vehicle_and_load_mass_kg": cfg.control.mass_kg,
        "camera_fps": cfg.camera.fps,
        "camera_latency_ms": cfg.camera.latency_ms,
        "out_dir": str(out),
        "driver": f"fast ({vision} vision, simulated clock)" if fast else "realtime (processes)",
        "fc": _flown_by(out, names),
    }
    flown = {n: flight_summary(out / n) for n in names}
    if any(flown.values()):
        rep["firmware_in_the_loop"] = {n: f for n, f in flown.items() if f}
    camera_off = report.camera_off_report(out, names, CAMERA_OFF_BASELINES)
    if camera_off:
        rep["camera_off"] = camera_off
    rep["targets"] = report.targets(rep) + report.camera_off_targets(camera_off)
    if plots:
        pngs: list[str] = []
        try:
            for name in names:
                pngs += [str(p) for p in report.plot_runs({name: out / name}, out / name)]
            for pair, (a, b) in COMPARISONS.items():
                if a in results and b in results:
                    runs = {"swing-free": out / a, "no swing-free": out / b}
                    pngs += [str(p) for p in report.plot_runs(runs, out / f"compare_{pair}")]
        except PlotError as exc:
            rep["plots_skipped"] = str(exc)
        rep["plots"] = pngs
    return rep


def _flown_by(out: Path, names: list[str]) -> str:
    """Which flight controller flew the runs (from their scenario.json)."""
    seen = set()
    for name in names:
        try:
            fc = json.loads((out / name / "scenario.json").read_text(encoding="utf-8")).get("fc")
        except (OSError, ValueError):
            continue
        if not isinstance(fc, dict):
            seen.add("sim: loadcam's simulated FC (angle-mode model)")
        elif fc.get("kind") == "betaflight-sitl":
            seen.add(
                f"betaflight-sitl: {fc.get('variant', '?')} {fc.get('fc_version', '?')} "
                f"(MSP API {fc.get('api_version', '?')}), rigid-body QUADX"
            )
        else:
            seen.add(f"sim: {fc.get('what', 'loadcam simulated FC')}")
    return "; ".join(sorted(seen)) or "unknown"


def _one(values: set[Any]) -> Any:
    """The value when all runs agree on it, else None."""
    return next(iter(values)) if len(values) == 1 else None
