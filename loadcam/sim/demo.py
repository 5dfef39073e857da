"""``loadcam demo`` (what ``make demo`` runs): the thesis' step experiment (§7.5.1, fig 7.28)
in real time, with and without swing-free control, in well under a minute.

The simulated drone carries a 15 % load on a 1 m cable at 1.8 m; the real ``loadcam
track`` sees it through a simulated 30 fps camera with 40 ms latency and the real ``loadcam
control`` flies it over MSP. The status line shows the run; the report at the end compares
the residual swing 5 s after the step; plots and logs go to ``--out`` (default
``demo_out``). Attach ``loadcam monitor`` from another terminal with the command printed at
the start of each run.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

from loadcam.errors import CliError

DEMO_SCENARIOS = ["step", "step_no_swing_free"]
SETTLE_S = 2.0
AFTER_S = 8.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="FILE", help="vehicle config (default: built-in)")
    parser.add_argument(
        "--out",
        default="demo_out",
        metavar="DIR",
        help="folder for logs and plots (default demo_out)",
    )
    parser.add_argument("--report-json", metavar="PATH", help="also write the report as JSON")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")


def run(args: argparse.Namespace) -> int:
    from loadcam.config import load_config
    from loadcam.sim import report, runner
    from loadcam.sim.cli import _sigterm, run_many

    cfg = load_config(args.config)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create --out {out}: {exc.strerror or exc}") from exc
    print(
        "loadcam demo: a 1 m step at 1.8 m height with a "
        f"{cfg.load.cable_length_m:g} m cable, first with swing-free control, then without "
        "(under a minute: each run takes off, hovers, steps and holds)",
        file=sys.stderr,
        flush=True,
    )
    old = signal.signal(signal.SIGTERM, _sigterm)
    try:
        rep = run_many(
            cfg,
            DEMO_SCENARIOS,
            out,
            settle_s=SETTLE_S,
            after_s=AFTER_S,
            plots=not args.no_plots,
            announce=lambda text: print(text, file=sys.stderr, flush=True),
        )
    except runner.SimError as exc:
        print(f"loadcam demo: {exc}", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, old)
    print(report.format_report(rep))
    if rep.get("plots"):
        print("plots: " + ", ".join(rep["plots"]))
    if args.report_json:
        Path(args.report_json).write_text(json.dumps(rep, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.report_json}")
    return 0
