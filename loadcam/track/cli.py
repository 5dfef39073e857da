"""``loadcam track``: frames from a source -> :class:`Tracker` -> sinks.

    loadcam track [--config FILE] --source SRC [--jsonl PATH|-] [--no-bus] [--max-frames N]
                  [--wait S]

Sinks receive every ``load`` message as a dict: ``--jsonl`` writes each as one line, the
exact bytes of the bus message (``loadcam.bus.topics.encode("load", ...)``). Without
``--config`` a recording's own ``config.yaml`` is used when it has one, else the defaults.
On a finite source every frame is processed and the command exits 0 (2 when not one frame
could be read). A live camera runs until stopped: it is reopened whenever it fails, but one
that never gives a first frame within ``--wait`` stops the tracker with exit 1. Progress goes to stderr
once a second, a summary at the end.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import IO

from loadcam.bus.session import add_bus_arguments, config_from_args
from loadcam.bus.topics import encode
from loadcam.capture import SPEC_FORMS, FrameSource, SourceError, open_source
from loadcam.config import Config, load_config, replace_section
from loadcam.errors import CliError
from loadcam.schema import Load
from loadcam.timing import now_ns
from loadcam.track.pipeline import Tracker
from loadcam.track.service import open_bus_source, run_on_bus

Sink = Callable[[Load], None]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config",
        metavar="FILE",
        help="vehicle config (default: the recording's config.yaml, else built-in defaults)",
    )
    parser.add_argument(
        "--source", required=True, metavar="SRC", help=f"frame source: {', '.join(SPEC_FORMS)}"
    )
    parser.add_argument(
        "--jsonl",
        metavar="PATH",
        help="write every load message as one JSON line to PATH ('-' = stdout)",
    )
    parser.add_argument(
        "--no-bus", action="store_true", help="do not publish on Zenoh (offline run)"
    )
    parser.add_argument("--max-frames", type=int, metavar="N", help="stop after N frames")
    parser.add_argument(
        "--wait",
        type=float,
        metavar="S",
        help="a camera that gives no first frame within S seconds stops the tracker (exit 1); "
        "after its first frame a camera is reopened for ever. Overrides "
        "capture.first_frame_timeout_s (default 10; 0 = keep trying, never stop by itself)",
    )

    add_bus_arguments(parser)


class JsonlSink:
    """Each ``load`` message as one line: the same bytes the bus carries."""

    def __init__(self, target: str) -> None:
        self._own = target != "-"
        if self._own:
            Path(target).parent.mkdir(parents=True, exist_ok=True)  # as every output path
        # Closed in close(): the sink lives as long as the run.
        self._out: IO[bytes] = Path(target).open("wb") if self._own else sys.stdout.buffer  # noqa: SIM115
        self.lines = 0

    def __call__(self, msg: Load) -> None:
        self._out.write(encode("load", msg) + b"\n")
        self.lines += 1

    def close(self) -> None:
        if self._own:
            self._out.close()
        else:
            self._out.flush()


class Progress:
    """One stderr line a second (frames, fps, detection rate) and the final summary."""

    def __init__(self, tracker: Tracker, source: FrameSource, stream: IO[str] = sys.stderr) -> None:
        self.tracker, self.source, self.stream = tracker, source, stream
        self.t0 = self._last = now_ns()
        self._last_frames = 0

    def _line(self, prefix: str, fps: float) -> str:
        t = self.tracker
        n = max(t.frames, 1)
        return (
            f"{prefix}{t.frames} frames, {fps:.1f} fps, detected {100.0 * t.detections / n:.1f}%, "
            f"valid {100.0 * t.valid / n:.1f}%, source {self.source.state}"
        )

    def tick(self) -> None:
        now = now_ns()
        if now - self._last >= 1_000_000_000:
            fps = (self.tracker.frames - self._last_frames) * 1e9 / (now - self._last)
            self._last, self._last_frames = now, self.tracker.frames
            print(self._line("track: ", fps), file=self.stream, flush=True)

    def summary(self) -> None:
        t = self.tracker
        elapsed = max(now_ns() - self.t0, 1)
        print(self._line("track: done: ", t.frames * 1e9 / elapsed), file=self.stream)
        misses = ", ".join(f"{k} {v}" for k, v in sorted(t.misses.items())) or "none"
        errors = ", ".join(f"{k} {v}" for k, v in sorted(self.source.errors.items())) or "none"
        print(
            f"track: misses: {misses}; bad inputs skipped: {errors}", file=self.stream, flush=True
        )
        if t.gate_misses:
            gates = ", ".join(f"{k} {v}" for k, v in t.gate_misses.most_common())
            print(
                f"track: closest blob of a missed frame rejected by: {gates} "
                "(loadcam tune --explain shows by how much)",
                file=self.stream,
                flush=True,
            )


def run_loop(
    source: FrameSource,
    tracker: Tracker,
    sinks: list[Sink],
    *,
    max_frames: int | None = None,
    progress: Progress | None = None,
) -> int:
    """Process frames until the source ends (or ``max_frames``); returns the frame count."""
    n = 0
    for frame in source:
        msg = tracker.process(frame)
        for sink in sinks:
            sink(msg)
        n += 1
        if progress is not None:
            progress.tick()
        if max_frames is not None and n >= max_frames:
            break
    return n


def _config(args: argparse.Namespace, source: FrameSource) -> Config:
    if args.config:
        return load_config(args.config)
    if source.config_path is not None:
        print(f"track: using the recording's config {source.config_path}", file=sys.stderr)
        return load_config(source.config_path)
    return Config()


def _with_wait(cfg: Config, wait_s: float | None) -> Config:
    if wait_s is None:
        return cfg
    return replace_section(cfg, "capture", {"first_frame_timeout_s": wait_s})


def run(args: argparse.Namespace) -> int:

    if args.max_frames is not None and args.max_frames <= 0:
        raise CliError(f"--max-frames must be > 0, got {args.max_frames}")
    if args.wait is not None and not (args.wait >= 0 and args.wait < float("inf")):
        raise CliError(f"--wait must be >= 0 seconds, got {args.wait}")
    base = _with_wait(load_config(args.config) if args.config else Config(), args.wait)
    bus = None

    try:
        if not args.no_bus and args.source.startswith("zenoh:"):
            # One Zenoh session for the frames in and the messages out.

            bus, source = open_bus_source(args.source, config_from_args(base, args))
        else:
            # --listen/--connect/--vehicle also reach a zenoh: source under --no-bus.
            source = open_source(args.source, config_from_args(base, args))
    except SourceError as exc:
        raise CliError(str(exc)) from exc
    sinks: list[Sink] = []
    jsonl: JsonlSink | None = None
    try:
        cfg = _with_wait(_config(args, source), args.wait)
        tracker = Tracker(cfg, live=source.live)
        if args.jsonl:
            try:
                jsonl = JsonlSink(args.jsonl)
            except OSError as exc:
                raise CliError(f"cannot write --jsonl {args.jsonl}: {exc.strerror or exc}") from exc
            sinks.append(jsonl)
        progress = Progress(tracker, source)
        try:
            if args.no_bus:
                run_loop(source, tracker, sinks, max_frames=args.max_frames, progress=progress)
            else:
                run_on_bus(
                    config_from_args(cfg, args),
                    source,
                    tracker,
                    sinks,
                    max_frames=args.max_frames,
                    progress=progress,
                    bus=bus,
                )
        except BrokenPipeError:
            # The reader of --jsonl - went away (e.g. `| head`): stop quietly.
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            jsonl = None
        except SourceError as exc:  # a live source that never delivered (no camera there)
            print(f"loadcam track: {exc}", file=sys.stderr, flush=True)
            return 1
        progress.summary()
        if tracker.frames == 0 and not source.live and sum(source.errors.values()):
            errors = ", ".join(f"{k} {v}" for k, v in sorted(source.errors.items()))
            raise CliError(f"no readable frame in {args.source} ({errors})")
    finally:
        if jsonl is not None:
            jsonl.close()
        source.close()
    return 0
