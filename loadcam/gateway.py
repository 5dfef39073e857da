"""``loadcam gateway`` (and ``python -m loadcam.gateway``, as the systemd unit runs it): the
drone's secured ground gateway, a Zenoh router with TLS, user/password authentication and
access control, built by :mod:`loadcam.bus.security` (docs/security.md)."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from collections.abc import Sequence

from loadcam import watchdog
from loadcam.bus.security import gateway_data, open_gateway
from loadcam.config import Config, ConfigError, load_config


def run_gateway(cfg: Config, stop: threading.Event, *, period_s: float = 1.0) -> int:
    """Hold the gateway open until ``stop`` is set, telling systemd it is alive."""
    session = open_gateway(cfg)
    try:
        watchdog.ready(f"gateway {cfg.security.ground_listen} -> {', '.join(cfg.bus.listen)}")
        print(
            f"gateway: listening {cfg.security.ground_listen}, local bus {', '.join(cfg.bus.listen)}",
            flush=True,
        )
        last = -1
        alive = watchdog.default().alive_period_s  # 0 without a systemd watchdog
        tick = min(period_s, alive / 2) if alive > 0 else period_s
        while not stop.wait(tick):
            peers = len(list(session.info.peers_zid()))
            if peers != last:
                watchdog.status(f"{peers} local peer(s) connected")
                last = peers
            watchdog.notify_alive()
    finally:
        watchdog.stopping()
        session.close()
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, metavar="FILE", help="vehicle config")
    parser.add_argument(
        "--print-config", action="store_true", help="print the Zenoh config and exit"
    )


def run(args: argparse.Namespace) -> int:
    """``loadcam gateway``; raises ConfigError on bad input."""
    cfg = load_config(args.config)
    if args.print_config:
        print(json.dumps(gateway_data(cfg), indent=2))
        return 0
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return run_gateway(cfg, stop)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m loadcam.gateway --config FILE``: run the drone's ground gateway."""
    parser = argparse.ArgumentParser(
        prog="python -m loadcam.gateway",
        description="run the drone's secured ground gateway (Zenoh router: TLS + auth + ACL)",
    )
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except ConfigError as exc:
        print(f"loadcam gateway: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
