"""``loadcam demo`` (what ``make demo`` runs): the thesis' step experiment (§7.5.1, fig 7.28)
in real time, with and without swing-free control, in well under a minute.

The simulated drone carries a 15 % load on a 1 m cable at 1.8 m; the real ``loadcam
track`` sees it through a simulated 30 fps camera with 40 ms latency and the real ``loadcam
control`` flies it over MSP. The status line shows the run; the report at the end compares
the residual swing 5 s after the step; plots and logs go to ``--out`` (default
``demo_out``). Every run's simulator listens on one fixed Zenoh endpoint
(``tcp/127.0.0.1:7450``, ``--port``), so one ``loadcam monitor`` started from another terminal
(the demo prints the command) follows both runs. Under the report: what each column means,
where the plots are and what each shows, and the commands to look again.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from loadcam.config import load_config
from loadcam.errors import CliError
from loadcam.output import command_prefix, write_report_json
from loadcam.sim import report, runner
from loadcam.sim.batch import interrupt_on_sigterm, run_many

DEMO_SCENARIOS = ["step", "step_no_swing_free"]
SETTLE_S = 2.0
AFTER_S = 8.0
DEMO_PORT = 7450

STATUS_LEGEND = (
    "status line: t = the run's clock, the phase, swing = cable angle from the vertical, "
    "pos = vehicle (north, east, height) m, mode = the controller's, fc = the simulated "
    "flight controller, frames = camera frames rendered, loads = tracker messages received, "
    "lag = how far the physics is behind the host clock"
)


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
    parser.add_argument(
        "--port",
        type=int,
        default=DEMO_PORT,
        metavar="N",
        help=f"the simulator's Zenoh port on 127.0.0.1, the same for every run so one monitor "
        f"follows them (default {DEMO_PORT}; 0 = a free port per run)",
    )


def run(args: argparse.Namespace) -> int:
    if not 0 <= args.port <= 65535:
        raise CliError(f"--port must be in 0..65535, got {args.port}")
    cfg = load_config(args.config)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create --out {out}: {exc.strerror or exc}") from exc
    say = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    cmd = command_prefix()
    port = args.port or None
    if port is not None and not runner.port_free(port):
        say(f"loadcam demo: port {port} is in use: each run takes a free port instead")
        port = None
    say(
        "loadcam demo: a 1 m step at 1.8 m height with a "
        f"{cfg.load.cable_length_m:g} m cable, first with swing-free control, then without "
        "(under a minute: each run takes off, hovers, steps and holds)"
    )
    if port is not None:
        endpoint = f"tcp/127.0.0.1:{port}"
        say(
            f"watch both runs from another terminal: {cmd} monitor --connect {endpoint} "
            f"--listen none --wait 0   (or the picture: {cmd} view --connect {endpoint} "
            "--listen none --wait 0)"
        )
    say(STATUS_LEGEND)
    try:
        with interrupt_on_sigterm():
            rep = run_many(
                cfg,
                DEMO_SCENARIOS,
                out,
                settle_s=SETTLE_S,
                after_s=AFTER_S,
                plots=not args.no_plots,
                announce=say,
                bus_port=port,
            )
    except runner.SimError as exc:
        print(f"loadcam demo: {exc}", file=sys.stderr)
        return 1
    print(report.format_report(rep))
    print(report.format_legend(rep))
    print(report.describe_outputs(rep, cmd))
    if args.report_json:
        write_report_json(args.report_json, rep)
    return 0
