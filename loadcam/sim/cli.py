"""``loadcam sim``: fly the simulated drone with the real tracker and controller.

    loadcam sim --scenario NAME|all|A,B [--config FILE] [--report-json PATH] [--out DIR]
                [--realtime|--fast [--vision model|render]] [--cable-length M]
                [--settle-s S] [--after-s S] [--no-plots]

Each scenario (``loadcam.sim.scenarios``) runs in real time with its own simulator, its own
``loadcam track`` and ``loadcam control`` processes and its own loopback ports, in
``OUT/<scenario>/`` (config, logs of both processes, the controller's black box, the
simulator's truth and tracker logs). The report (printed, and as JSON with
``--report-json``) is recomputed from those logs; PNGs of the top view and of the swing
against time go to ``OUT`` (one per scenario, one per with/without pair).

``--realtime`` (the default) is the real thing: three processes, Zenoh, MSP over TCP, the
host clock. The CI pair (``step`` and ``step_no_swing_free``, shortened) takes 30-45 s.

``--fast`` cannot run those processes faster than real time (they keep time with the host's
monotonic clock: rate keepers, staleness checks, the flight controller's RX timeouts), so it
runs the same code in one process on a simulated clock instead (:mod:`loadcam.sim.fast`):
the same world, scenario script, simulated flight controller (real MSP bytes) and
``controller_step``; vision ``--vision render`` (renderer + tracker pipeline, the default)
or ``model`` (truth + 0.3° noise); both a few times faster than real time (measured:
a 12 s step in 3-4 s on this machine). It is for gain and cable-length
studies; its report says which driver made it.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

from loadcam.config import Config, ConfigError, load_config, replace_section
from loadcam.errors import CliError
from loadcam.output import command_prefix, write_report_json
from loadcam.sim import attitude, report, runner, sweep
from loadcam.sim import sitl as bf
from loadcam.sim.batch import build_report, interrupt_on_sigterm, run_many
from loadcam.sim.scenarios import SCENARIOS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario",
        default="step",
        metavar="NAME",
        help=f"scenario, 'all', or a comma-separated list: {', '.join(SCENARIOS)} (default step)",
    )
    parser.add_argument("--config", metavar="FILE", help="vehicle config (default: built-in)")
    parser.add_argument("--report-json", metavar="PATH", help="write the report as JSON to PATH")
    parser.add_argument(
        "--out",
        default="sim_out",
        metavar="DIR",
        help="folder for logs and plots (default sim_out)",
    )
    speed = parser.add_mutually_exclusive_group()
    speed.add_argument("--realtime", action="store_true", help="run in real time (the default)")
    speed.add_argument(
        "--fast",
        action="store_true",
        help="in one process on a simulated clock: the same code, not the processes "
        "(the processes keep host time; see loadcam/sim/README.md)",
    )
    parser.add_argument(
        "--vision",
        choices=("model", "render"),
        default=None,
        help="--fast only: renderer + tracker pipeline (render, default) or truth + noise (model)",
    )
    parser.add_argument(
        "--cable-length", type=float, metavar="M", help="override load.cable_length_m"
    )
    parser.add_argument(
        "--cable-error",
        type=float,
        metavar="F",
        help="fly a cable (1 + F) times as long as the config says (sim.cable_length_m): "
        "-0.2 = the config is 25 %% too long",
    )
    parser.add_argument("--settle-s", type=float, metavar="S", help="hover before the manoeuvre")
    parser.add_argument(
        "--after-s", type=float, metavar="S", help="hold after the manoeuvre (>= 5 s)"
    )
    parser.add_argument(
        "--fc",
        default="sim",
        metavar="FC",
        help="the flight controller that flies: sim (loadcam's angle-mode model, default) or "
        "betaflight-sitl[:PATH] (the real firmware's SITL build: PATH or "
        "$LOADCAM_BETAFLIGHT_SITL; real time only; loadcam/sim/sitl.py)",
    )
    parser.add_argument(
        "--sweep",
        metavar="AXES",
        help="sweep the step and figure-of-eight pairs over all or some of cable, error, "
        "mass, latency, fps, gust (loadcam/sim/sweep.py); writes OUT/sweep.csv, .md, .png",
    )
    parser.add_argument(
        "--attitude-response",
        action="store_true",
        help="fly no scenario: stick steps in ANGLE mode on the angle-mode model and, with "
        "--fc betaflight-sitl, on the firmware; prints delay, rise, overshoot, settling and "
        "a fitted second order for each (loadcam/sim/attitude.py)",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument(
        "--recompute",
        action="store_true",
        help="run nothing: rebuild the report and plots from the logs already in --out",
    )


def scenario_list(text: str) -> list[str]:
    names = list(SCENARIOS) if text == "all" else [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise CliError("--scenario needs a name, a comma-separated list or 'all'")
    for n in names:
        if n not in SCENARIOS:
            raise CliError(f"unknown scenario {n!r} (known: {', '.join(SCENARIOS)}, all)")
    return names


def config_from_args(args: argparse.Namespace) -> Config:

    cfg = load_config(args.config)
    if args.cable_length is not None:
        try:
            cfg = replace_section(cfg, "load", {"cable_length_m": args.cable_length})
        except ConfigError as exc:
            raise CliError(f"--cable-length: {exc}") from exc
    if args.cable_error is not None:
        if not -0.9 <= args.cable_error <= 5.0:
            raise CliError(f"--cable-error must be in -0.9..5, got {args.cable_error}")
        true_m = cfg.load.cable_length_m * (1.0 + args.cable_error)
        try:
            cfg = replace_section(cfg, "sim", {"cable_length_m": true_m})
        except ConfigError as exc:
            raise CliError(f"--cable-error: {exc}") from exc
    return cfg


def run(args: argparse.Namespace) -> int:
    if args.after_s is not None and args.after_s < 5.0:
        raise CliError(
            f"--after-s must be >= 5 (the residual swing is measured 5 s after), got {args.after_s}"
        )
    if args.settle_s is not None and not 0.0 <= args.settle_s <= 600.0:
        raise CliError(f"--settle-s must be in 0..600, got {args.settle_s}")
    if args.vision is not None and not args.fast:
        raise CliError(
            f"--vision {args.vision} needs --fast (a real-time run always renders the camera "
            "and runs the real tracker)"
        )
    vision = args.vision or "render"
    names = scenario_list(args.scenario)
    cfg = config_from_args(args)
    if args.fc != "sim" and not args.fc.startswith("betaflight-sitl"):
        raise CliError(f"--fc must be sim or betaflight-sitl[:PATH], got {args.fc!r}")
    if args.fc != "sim" and args.fast:
        raise CliError(
            "--fc betaflight-sitl runs in real time only (the firmware keeps its own clock)"
        )
    out = Path(args.out)
    if args.attitude_response:
        return _attitude_response(args, cfg, out)
    if args.sweep:
        return _run_sweep(args, cfg, out)
    if not args.recompute:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CliError(f"cannot create --out {out}: {exc.strerror or exc}") from exc
    if args.recompute:
        have = [n for n in names if (out / n / "scenario.json").is_file()]
        if not have:
            raise CliError(f"--recompute: no scenario logs of {', '.join(names)} in {out}")
        try:
            results = {n: report.scenario_figures(out / n) for n in have}
        except (OSError, ValueError, KeyError) as exc:
            raise CliError(f"--recompute: cannot read the logs in {out}: {exc}") from exc
        rep = build_report(cfg, have, out, results, plots=not args.no_plots)
        rep["driver"] = "recomputed from the logs"
        return _print_report(rep, args.report_json)
    try:
        with interrupt_on_sigterm():
            rep = run_many(
                cfg,
                names,
                out,
                settle_s=args.settle_s,
                after_s=args.after_s,
                plots=not args.no_plots,
                announce=lambda text: print(text, file=sys.stderr, flush=True),
                fast=args.fast,
                vision=vision,
                fc_spec=args.fc,
            )
    except runner.SimError as exc:
        print(f"loadcam sim: {exc}", file=sys.stderr)
        return 1
    return _print_report(rep, args.report_json)


def _attitude_response(args: argparse.Namespace, cfg: Config, out: Path) -> int:
    plan = attitude.default_plan()
    rows = {"sim model": attitude.run_model(cfg, plan)}
    info: dict[str, Any] = {}
    if args.fc != "sim":
        try:
            binary = bf.find_binary(args.fc)
            rows["betaflight-sitl"], info = attitude.run_firmware(
                cfg, binary, out / "attitude-response" / "sitl", plan
            )
        except bf.SitlError as exc:
            print(f"loadcam sim: {exc}", file=sys.stderr)
            return 1
    print(attitude.table(rows))
    rep = {
        "attitude_response": {
            name: {"median": attitude.summary(fits), "steps": [dataclasses.asdict(f) for f in fits]}
            for name, fits in rows.items()
        },
        **({"firmware_bridge": info.get("bridge")} if info else {}),
    }
    if args.report_json:
        write_report_json(args.report_json, rep)
    return 0


def _run_sweep(args: argparse.Namespace, cfg: Config, out: Path) -> int:
    try:
        axes = sweep.axes_list(args.sweep)
    except ValueError as exc:
        raise CliError(str(exc)) from exc

    def point(point_cfg: Config, folder: Path) -> dict[str, Any]:
        return run_many(
            point_cfg,
            list(sweep.SCENARIOS),
            folder,
            settle_s=args.settle_s,
            after_s=args.after_s,
            plots=False,
            fast=args.fast,
            vision=args.vision,
        )

    try:
        rows = sweep.run_sweep(cfg, axes, out, point, plots=not args.no_plots)
    except runner.SimError as exc:
        print(f"loadcam sim: {exc}", file=sys.stderr)
        return 1
    print(sweep.markdown(rows), end="")
    print(
        f"wrote {out / 'sweep.csv'}, {out / 'sweep.md'}"
        + ("" if args.no_plots else f", {out / 'sweep.png'}")
    )
    return 0


def _print_report(rep: dict[str, Any], report_json: str | None) -> int:
    """The report, its legend and where the outputs are; the JSON too with --report-json."""
    print(report.format_report(rep))
    print(report.format_legend(rep))
    print(report.describe_outputs(rep, command_prefix()))
    if report_json:
        write_report_json(report_json, rep)
    return 0
