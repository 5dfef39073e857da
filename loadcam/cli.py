"""The ``loadcam`` command line (docs/design.md §6): one entry point, one module per sub-command.

Each sub-command module provides ``add_arguments(parser)`` and ``run(args) -> int``. Modules
are imported only when their sub-command runs, so ``loadcam --help`` and a sub-command's
start-up never pay for the others' imports. A :class:`CliError` (or a config error) becomes
a one-line reason on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import select
import sys
from collections.abc import Sequence

from loadcam import __version__
from loadcam.errors import CliError as CliError  # re-exported
from loadcam.errors import ConfigError

# name -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "track": ("loadcam.track.cli", "track the load in camera frames and publish it"),
    "control": ("loadcam.control.cli", "run the swing-free controller against a flight controller"),
    "fc-info": ("loadcam.msp.cli", "query a flight controller over MSP"),
    "monitor": ("loadcam.bus.monitor", "watch vehicles on the bus from a ground laptop"),
    "view": ("loadcam.view", "the live picture in a Rerun viewer: camera, swing, 3-D, modes"),
    "tune": ("loadcam.tune", "propose and apply HSV detection thresholds"),
    "calibrate": ("loadcam.calibrate", "calibrate a camera from chessboard images"),
    "record": ("loadcam.capture.record", "record frames from a source into a recording folder"),
    "render": ("loadcam.render.cli", "render synthetic scenes or recordings with ground truth"),
    "sim": ("loadcam.sim.cli", "fly the simulated drone with the real tracker and controller"),
    "demo": ("loadcam.sim.demo", "the built-in demonstration (the simulated step experiment)"),
    "replay": ("loadcam.control.replay", "summarise or plot a black-box log"),
    "train": ("loadcam.control.train", "fit the camera-free swing model from black-box logs"),
    "bench": ("loadcam.bench", "run the speed and accuracy benchmarks"),
    "doctor": ("loadcam.doctor", "check a vehicle's camera, FC link, bus and config"),
    "keys": ("loadcam.keys", "generate TLS keys and certificates for the ground link"),
    "gateway": ("loadcam.gateway", "run the drone's secured ground gateway (TLS, auth, ACL)"),
}
# Modules that register flight-controller URL schemes (loadcam.msp.transport.register_scheme),
# imported before a sub-command is built: the simulated FC's ``sim``.
URL_SCHEME_MODULES = ("loadcam.sim.fc",)


def _add(sub: argparse._SubParsersAction, name: str, module: str, help_text: str) -> None:
    parser = sub.add_parser(name, help=help_text, description=help_text)
    parser.set_defaults(_module=module)
    mod = importlib.import_module(module)
    mod.add_arguments(parser)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="loadcam",
        description="Vision-based slung-load tracking and swing-free control for multirotors.",
    )
    parser.add_argument("--version", action="version", version=f"loadcam {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    if only is None or only in SUBCOMMANDS:
        for module_name in URL_SCHEME_MODULES:
            importlib.import_module(module_name)
    for name, (module, help_text) in SUBCOMMANDS.items():
        if only is not None and name != only:
            # Listed in the top-level help without importing its module.
            sub.add_parser(name, help=help_text, add_help=False)
            continue
        _add(sub, name, module, help_text)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in args_list if not a.startswith("-")), None)
    only = command if command in SUBCOMMANDS else "__none__"
    try:
        parser = build_parser(only)
    except ModuleNotFoundError as exc:
        print(f"loadcam: sub-command {command!r} is not available: {exc}", file=sys.stderr)
        return 2
    args = parser.parse_args(args_list)
    if args.command is None:
        parser.print_help()
        return 2
    module = importlib.import_module(args._module)
    try:
        return int(module.run(args) or 0)
    except (CliError, ConfigError) as exc:
        print(f"loadcam {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"loadcam {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        if _stdout_closed():
            # The reader went away (`loadcam monitor | head`): stop quietly, as a shell tool
            # killed by SIGPIPE does (exit 128 + 13), and keep Python's shutdown flush quiet.
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 141
        print(f"loadcam {args.command}: the other end closed the connection", file=sys.stderr)
        return 1


def _stdout_closed() -> bool:
    """Whether stdout is a pipe (or socket) whose reader has gone."""
    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & (select.POLLERR | select.POLLHUP) for _, ev in poller.poll(0))
    except (OSError, ValueError):
        return True


if __name__ == "__main__":
    raise SystemExit(main())
