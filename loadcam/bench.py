"""``loadcam bench``: speed and accuracy benchmarks, each reported as a ratio against a
baseline measured in the same run (machines here are shared and noisy, so absolute times
mean little and tests never assert them).

Each benchmark is a module ``loadcam.benchmarks.<name>`` with ``run(quick: bool) -> dict``
that prints its progress and figures and returns them as plain data.
"""

from __future__ import annotations

import argparse
import importlib
import platform
import sys

from loadcam.errors import CliError
from loadcam.output import write_report_json

BENCHMARKS: dict[str, str] = {
    "vision": "detection speed (full frame vs a plain six-step baseline, ROI) and geometry cost",
    "accuracy": "swing-angle accuracy and detection recall on synthetic scenes and recordings",
    "msp": "MSP round trips and control cycles per second over a pty and TCP loopback",
    "bus": "frame-in to message-received latency across processes over Zenoh",
    "render": "synthetic renderer and geometry speed against naive numpy baselines",
    "control": "controller_step cost against the bare position law",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "names",
        nargs="*",
        metavar="NAME",
        help=f"benchmarks to run (default: all): {', '.join(BENCHMARKS)}",
    )
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (a smoke run)")
    parser.add_argument(
        "--seed",
        type=int,
        metavar="N",
        help="accuracy: the variation set's seed (default 2026; docs/vision.md says which "
        "seeds are for tuning and which are held out)",
    )
    parser.add_argument(
        "--report-json", metavar="PATH", help="also write all figures to PATH as JSON"
    )
    # `--json PATH` of earlier releases (elsewhere --json means JSON on stdout): hidden alias.
    parser.add_argument("--json", dest="report_json", metavar="PATH", help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:

    names = args.names or list(BENCHMARKS)
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        raise CliError(f"unknown benchmark {unknown[0]!r} (known: {', '.join(BENCHMARKS)})")
    results: dict[str, object] = {
        "machine": {"python": sys.version.split()[0], "platform": platform.platform()}
    }
    seed = getattr(args, "seed", None)
    if seed is not None and names != ["accuracy"]:
        raise CliError("--seed is the accuracy benchmark's: run `loadcam bench accuracy --seed N`")
    for name in names:
        print(f"== bench {name}: {BENCHMARKS[name]}", flush=True)
        module = importlib.import_module(f"loadcam.benchmarks.{name}")
        if seed is not None:
            results[name] = module.run(quick=args.quick, seed=seed)
        else:
            results[name] = module.run(quick=args.quick)
    if args.report_json:
        write_report_json(args.report_json, results)
    return 0
