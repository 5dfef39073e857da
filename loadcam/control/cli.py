"""``loadcam control``: the controller process. It wires real Zenoh, the MSP link and the
host clock to :class:`loadcam.control.loop.ControlLoop` and keeps its rate; SIGINT/SIGTERM
send a neutral, disarmed frame before the port is closed.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from pathlib import Path
from typing import Any

import zenoh

from loadcam import schema, watchdog
from loadcam.bus import topics
from loadcam.bus.session import Bus, BusError, add_bus_arguments, config_from_args, open_bus
from loadcam.config import Config, load_config
from loadcam.control.blackbox import BlackBox
from loadcam.control.loop import COMMAND_TOPICS, ControlLoop
from loadcam.errors import CliError
from loadcam.msp.client import client_from_config
from loadcam.msp.errors import MspError, MspUrlError
from loadcam.msp.pacing import LinkPacer
from loadcam.msp.transport import parse_url
from loadcam.timing import GcPauses, RateKeeper, StallMeter, freeze_heap, now_ns
from loadcam.types import Attitude

SHUTDOWN_FRAMES = 3
PROGRESS_S = 5.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="FILE", help="vehicle config (default: built-in)")
    parser.add_argument(
        "--fc",
        metavar="URL",
        help="flight controller: serial:///dev/ttyUSB0?baud=115200, tcp://HOST:PORT, sim "
        "(default: fc.url from the config)",
    )
    parser.add_argument(
        "--duration", type=float, metavar="S", help="stop after S seconds (default: run until ^C)"
    )
    parser.add_argument(
        "--blackbox", metavar="DIR", help="black-box folder (default: blackbox.dir)"
    )
    parser.add_argument("--no-blackbox", action="store_true", help="do not write a black box")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    add_bus_arguments(parser)


def run(args: argparse.Namespace) -> int:
    cfg = config_from_args(load_config(args.config), args)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CliError(f"--duration must be a number of seconds > 0, got {args.duration}")
    url = args.fc or cfg.fc.url
    try:
        parse_url(url)
    except MspUrlError as exc:
        raise CliError(str(exc)) from exc
    folder = (
        None
        if args.no_blackbox or not cfg.blackbox.enabled
        else (args.blackbox or cfg.blackbox.dir)
    )
    proc = ControlProcess(cfg, url, blackbox_dir=folder, quiet=args.quiet)
    stop = proc.request_stop
    previous = {s: signal.signal(s, lambda _n, _f: stop()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        proc.run(args.duration)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    if not proc.fc_answered():
        print(
            f"loadcam control: the FC at {url} never answered ({proc.fc_reason or 'no reply'})",
            file=sys.stderr,
        )
        return 1
    return 0


# --------------------------------------------------------------------------- the process


class BusPorts:
    """The loop's inputs and outputs on a real :class:`~loadcam.bus.session.Bus`."""

    STREAMS = ("vehicle/pose", "load", "control/manual")

    def __init__(self, bus: Bus) -> None:
        self.bus = bus
        self._slots = {t: bus.latest(t) for t in self.STREAMS}
        self._queues = {t: bus.queue(t, maxsize=32) for t in COMMAND_TOPICS}
        self._seen: dict[str, int] = {}

    def newest(self, topic: str) -> tuple[int, Any] | None:
        item = self._slots[topic].get_received()
        if item is None or item.msg is None or self._seen.get(topic) == item.t_rx_ns:
            return None
        self._seen[topic] = item.t_rx_ns
        return item.t_rx_ns, item.msg

    def drain(self, topic: str) -> list[tuple[int, Any]]:
        return [(r.t_rx_ns, r.msg) for r in self._queues[topic].drain() if r.msg is not None]

    def publish(self, topic: str, msg: schema.Message, t_ns: int) -> str:
        try:
            self.bus.publish(topic, msg, t_ns=t_ns)
        except (topics.MessageError, BusError, zenoh.ZError) as exc:
            return str(exc)
        return ""


class ControlProcess:
    """The controller's process: the bus, the MSP client, the black box and the rate."""

    def __init__(
        self,
        cfg: Config,
        fc_url: str,
        *,
        blackbox_dir: str | Path | None = None,
        quiet: bool = False,
        log: Any = None,
    ) -> None:
        self.cfg = cfg
        self.quiet = quiet
        self._log = log or sys.stderr
        self.bus = open_bus(cfg)
        self.ports = BusPorts(self.bus)
        self.fc = client_from_config(cfg, fc_url)
        self.fc_url = fc_url
        box = cfg.blackbox
        blackbox = (
            BlackBox(
                blackbox_dir,
                max_bytes=box.max_bytes,
                flush_s=box.flush_s,
                keep_files=box.keep_files,
            )
            if blackbox_dir
            else None
        )
        self.loop = ControlLoop(
            cfg, self.ports, self.ports, self.fc, now_ns,
            blackbox=blackbox, say=self.say, fc_name=fc_url,
        )  # fmt: skip
        self._stop = False
        self._fc_said = "up"
        self.fc_reason = ""

    # what tests and the progress line look at
    @property
    def state(self) -> Any:
        return self.loop.state

    @property
    def attitude(self) -> Attitude | None:
        return self.loop.attitude

    @property
    def counters(self) -> Any:
        return self.loop.counters

    def request_stop(self) -> None:
        self._stop = True

    def say(self, text: str) -> None:
        if not self.quiet:
            print(f"control: {text}", file=self._log, flush=True)

    def _bus_counters(self) -> dict[str, Any]:
        return {"bus": self.bus.counters.snapshot()}

    def run(self, duration_s: float | None = None) -> None:
        c, loop = self.cfg.control, self.loop
        keeper = RateKeeper(c.rate_hz)
        # The loop follows what the MSP link delivers instead of overrunning it (pacing.py).
        loop.pacer = pacer = LinkPacer(c.rate_hz)
        overruns_before = 0
        start = now_ns()
        end = None if duration_s is None else start + int(duration_s * 1e9)
        next_progress = start + int(PROGRESS_S * 1e9)
        self.say(
            f"running at {c.rate_hz:g} Hz, FC {self.fc_url}, vehicle {self.cfg.vehicle.id}, "
            f"mode {loop.state.mode} (disarmed)"
            + (f", black box {loop.blackbox.path}" if loop.blackbox else "")
        )
        if loop.step_cfg.estimate is not None:
            self.say(loop.step_cfg.estimate.describe())
        watchdog.ready(f"loadcam control {self.cfg.vehicle.id}: {c.rate_hz:g} Hz, FC {self.fc_url}")
        # Start-up is done: what is alive now stays (no full collection walks it mid-flight);
        # the collector's pauses and the causes of long RC gaps go into the status counters.
        freeze_heap()
        loop.gc = GcPauses()
        loop.stalls = stalls = StallMeter()
        try:
            while not self._stop and (end is None or now_ns() < end):
                stalls.sample()
                now = now_ns()
                out = loop.tick(now, self._bus_counters)
                t_sent = now_ns()  # the tick's time is almost all the MSP cycle's
                if loop.link_ok and pacer.update((t_sent - now) / 1e9, t_sent / 1e9):
                    overruns_before += keeper.overruns
                    keeper = RateKeeper(pacer.rate_hz)
                    self.say(f"loop {pacer.text()}")
                loop.overruns = overruns_before + keeper.overruns
                self._say_fc_link()
                if now >= next_progress:
                    next_progress = now + int(PROGRESS_S * 1e9)
                    line = (
                        f"mode {out.mode}{' ARMED' if out.armed else ''}, {loop.fps:.0f} Hz "
                        f"({pacer.text()}), overruns {loop.overruns}, FC {self.fc.link_state}, "
                        "flags "
                        f"{','.join(out.flags) or '-'}"
                    )
                    self.say(f"{(now - start) / 1e9:.0f} s: {line}")
                    watchdog.status(line)
                watchdog.notify_alive()  # a stalled loop stops these and gets restarted
                keeper.keep_time()
        finally:
            loop.gc.close()
            self.shutdown()

    def _say_fc_link(self) -> None:
        """One line when the FC link goes down or comes up (the reason, at once)."""
        state = self.fc.link_state
        if state == self._fc_said or state == "reconnecting":
            return
        if state == "up":
            self.say(f"FC {self.fc_url}: link up")
        else:
            self.fc_reason = self.fc.last_error
            self.say(f"FC {self.fc_url}: {self.fc_reason}; retrying")
        self._fc_said = state

    def fc_answered(self) -> bool:
        """Whether the FC sent any reply during the run."""
        return self.fc.counters.get("frames_rx", 0) > 0

    def shutdown(self) -> None:
        """A neutral, disarmed frame, then close everything."""
        watchdog.stopping("loadcam control: disarming and closing the FC link")
        loop = self.loop
        safe = loop.disarm_frame()
        sent = 0
        for _ in range(SHUTDOWN_FRAMES):
            try:
                self.fc.set_raw_rc(safe)
                sent += 1
            except MspError as exc:
                loop.last_error = f"MSP at shutdown: {exc}"
            time.sleep(0.01)
        self.say(f"stopped after {loop.loops} loops; sent {sent} disarm frame(s)")
        loop.stopping = True
        loop.fps, loop.overruns = 0.0, 0
        loop.publish("status", loop.status_message(self._bus_counters()), now_ns())
        self.fc.close()
        if loop.blackbox is not None:
            loop.blackbox.close()
        self.bus.close()
