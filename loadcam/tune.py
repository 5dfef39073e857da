"""``loadcam tune``: propose HSV thresholds from a region of the load, try them, apply them.

Offline, on an image, a recording or a video::

    loadcam tune --source frames:recorded_frames/swing --roi 300,220,40,40 [--frame N]
                 [--sheet sheet.png] [--save config/drone.yaml]
    loadcam tune --source photo.png --pixel 320,240 [--radius 6]
    loadcam tune --source video:run.mp4 --hsv-lo 0,0,0 --hsv-hi 179,255,70 --sheet s.png

``--roi``/``--pixel`` take the pixels of the load in one frame and propose bounds
(:func:`loadcam.detect.tuning.propose_hsv`: robust percentiles with a margin; hue on the circle, so a red load
gives a wrapping range ``hsv_lo[0] > hsv_hi[0]``; hue left open for unsaturated loads and
saturation left open in the dark, where they are noise). The proposal (or explicit
``--hsv-lo/--hsv-hi``) is run through the real tracker over the recording, and the command
reports the detection rate it gives (and, on rendered recordings with truth, the rate on
frames where the load is visible and the false detections where it is not). ``--sheet``
writes a PNG contact sheet of mask overlays over sample frames.

Online, against a running tracker::

    loadcam tune --vehicle drone1 --connect tcp/192.168.1.10:7447 --hsv-lo ... --hsv-hi ...

puts the values on ``loadcam/<id>/config/detect``, waits for the tracker's acknowledgement
(its queryable answers with the values in force; a bounded ``--timeout``, else exit 2
"tracker did not answer") and prints the detection rate its ``status`` reports after the
change. ``--save FILE`` writes the values into a vehicle YAML by editing only the
``hsv_lo``/``hsv_hi`` lines (comments and other keys untouched), verified by re-parsing.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2

from loadcam.bus import topics
from loadcam.bus.session import add_bus_arguments, config_from_args, open_bus
from loadcam.capture import SourceError, open_source
from loadcam.config import Config, ConfigError, DetectConfig, load_config
from loadcam.detect.tuning import (
    HSV,
    contact_sheet,
    cord_misses,
    disc_pixels,
    evaluate,
    explain_rows,
    propose_hsv,
    propose_over_frames,
    region_pixels,
)
from loadcam.errors import CliError
from loadcam.timing import now_ns
from loadcam.track.pipeline import Tracker
from loadcam.types import Frame
from loadcam.yamledit import write_config_keys

_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")

# --------------------------------------------------------------------------- saving


def save_hsv(path: Path, hsv_lo: HSV, hsv_hi: HSV) -> None:
    """Write ``detect.hsv_lo``/``hsv_hi`` into a vehicle YAML by editing only those lines
    (:mod:`loadcam.yamledit`: comments and other keys kept; a new file holds just the
    detect section); verified by re-parsing. Raises ConfigError with the reason."""
    write_config_keys(path, "detect", {"hsv_lo": list(hsv_lo), "hsv_hi": list(hsv_hi)})


# --------------------------------------------------------------------------- online


def _rate_between(first: Any, last: Any) -> dict[str, Any] | None:
    """Detection rate over the frames between two status messages (from their counters),
    with the newer status's own state; None without status."""
    if first is None or last is None:
        return None
    a, b = first.msg.counters, last.msg.counters
    try:
        frames = int(b["frames"]) - int(a["frames"])
        detections = int(b["detections"]) - int(a["detections"])
    except (KeyError, TypeError, ValueError):
        frames, detections = 0, 0
    return {
        "frames": frames,
        "detections": detections,
        "rate": detections / frames if frames > 0 else None,
        "state": last.msg.state,
        "window_rate": last.msg.detection_rate,
    }


def apply_online(
    bus: Any, vehicle_id: str, hsv_lo: HSV, hsv_hi: HSV, *, timeout_s: float, watch_s: float
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Put the bounds to a running tracker, wait for its acknowledgement (its queryable
    shows them in force), then measure the detection rate over the frames of the next
    ``watch_s`` seconds from its status counters. Returns (reply, rate or None)."""
    deadline = now_ns() + int(timeout_s * 1e9)
    status = bus.latest("status", vehicle_id=vehicle_id)
    replies: list[dict[str, Any]] = []
    while not replies and now_ns() < deadline:
        replies = bus.get("config/detect", vehicle_id=vehicle_id, timeout_s=0.5)
    if not replies:
        raise CliError(f"tracker did not answer on {topics.key_for(vehicle_id, 'config/detect')}")
    sent = {"hsv_lo": list(hsv_lo), "hsv_hi": list(hsv_hi)}
    next_put = 0
    while now_ns() < deadline:
        if now_ns() >= next_put:
            bus.publish("config/detect", sent, vehicle_id=vehicle_id)
            next_put = now_ns() + 1_000_000_000
        for reply in bus.get("config/detect", vehicle_id=vehicle_id, timeout_s=0.5):
            if reply.get("hsv_lo") == sent["hsv_lo"] and reply.get("hsv_hi") == sent["hsv_hi"]:
                end = now_ns() + int(watch_s * 1e9)
                # The first status after the change, then the newest within watch_s.
                first = status.wait(watch_s, newer_than=status.count)
                last = first
                while last is not None and now_ns() < end:
                    nxt = status.wait((end - now_ns()) / 1e9, newer_than=status.count)
                    if nxt is None:
                        break
                    last = nxt
                return reply, _rate_between(first, last)
    last = status.get()
    why = f" (tracker says: {last['last_error']})" if last and last.get("last_error") else ""
    raise CliError(f"tracker did not acknowledge hsv {sent['hsv_lo']}..{sent['hsv_hi']}{why}")


# --------------------------------------------------------------------------- the command


def _ints(text: str, n: int, what: str) -> list[int]:
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [int(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != n:
        raise argparse.ArgumentTypeError(
            f"{what} must be {n} comma-separated integers, got {text!r}"
        )
    return values


def _floats(text: str, n: int, what: str) -> list[float]:
    try:
        values = [float(p) for p in text.split(",")]
    except ValueError:
        values = []
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(
            f"{what} must be {n} comma-separated numbers, got {text!r}"
        )
    return values


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config", metavar="FILE", help="vehicle config (default: the recording's)"
    )
    parser.add_argument(
        "--source", metavar="SRC", help="an image file, frames:DIR or video:PATH (offline)"
    )
    parser.add_argument(
        "--roi", type=lambda t: _ints(t, 4, "--roi"), metavar="X,Y,W,H", help="region of the load"
    )
    parser.add_argument(
        "--pixel",
        type=lambda t: _floats(t, 2, "--pixel"),
        metavar="U,V",
        help="a pixel on the load",
    )
    parser.add_argument(
        "--radius", type=float, default=5.0, metavar="PX", help="--pixel disc radius"
    )
    parser.add_argument(
        "--frame", type=int, default=0, metavar="N", help="frame index for --roi/--pixel"
    )
    parser.add_argument(
        "--hsv-lo",
        type=lambda t: _ints(t, 3, "--hsv-lo"),
        metavar="H,S,V",
        help="try this lower bound",
    )
    parser.add_argument(
        "--hsv-hi",
        type=lambda t: _ints(t, 3, "--hsv-hi"),
        metavar="H,S,V",
        help="try this upper bound",
    )
    parser.add_argument(
        "--sheet", metavar="PATH", help="write a contact sheet PNG of mask overlays"
    )
    parser.add_argument("--samples", type=int, default=8, metavar="N", help="frames on the sheet")
    parser.add_argument("--max-frames", type=int, metavar="N", help="evaluate at most N frames")
    parser.add_argument(
        "--whole",
        action="store_true",
        help="re-propose from the load's pixels in every frame it was found (the whole "
        "exposure range) and print the margin",
    )
    parser.add_argument(
        "--explain",
        action="store_true",
        help="for every missed frame: which gate rejected the closest blob, by how much",
    )
    parser.add_argument("--save", metavar="FILE", help="write hsv_lo/hsv_hi into this vehicle YAML")
    parser.add_argument(
        "--timeout",
        type=float,
        default=5.0,
        metavar="S",
        help="online: wait this long for the tracker",
    )
    parser.add_argument(
        "--watch", type=float, default=3.0, metavar="S", help="online: watch status this long after"
    )
    add_bus_arguments(parser)


def _load_frames(spec: str, cfg: Config, max_frames: int | None) -> tuple[list[Any], Path | None]:
    if spec.lower().endswith(_IMAGE_SUFFIXES) and ":" not in spec.split("/")[0]:
        image = cv2.imread(spec, cv2.IMREAD_COLOR)
        if image is None:
            raise CliError(f"--source {spec}: cannot read the image")
        return [Frame(image, 0, now_ns(), source=spec)], None
    if spec.startswith(("camera:", "zenoh:", "sim")):
        raise CliError(f"--source {spec}: tune works offline on an image, frames:DIR or video:PATH")
    try:
        source = open_source(spec, cfg)
    except SourceError as exc:
        raise CliError(str(exc)) from exc
    frames: list[Any] = []
    try:
        for frame in source:
            frames.append(frame)
            if max_frames is not None and len(frames) >= max_frames:
                break
    finally:
        source.close()
    if not frames:
        raise CliError(f"--source {spec}: no frames")
    return frames, source.config_path


def _with_hsv(cfg: Config, hsv_lo: Any, hsv_hi: Any) -> Config:
    """``cfg`` with these detection thresholds; a bad pair is the user's one-line error."""
    try:
        detect = replace(cfg.detect, hsv_lo=list(hsv_lo), hsv_hi=list(hsv_hi))
    except ConfigError as exc:
        raise CliError(str(exc)) from exc
    return replace(cfg, detect=detect)


# --explain advises load.cable_visible: false when at least this share of the misses with a
# rejected blob fell for want of a cord (and at least _CORD_ADVICE_MIN of them).
_CORD_ADVICE_SHARE, _CORD_ADVICE_MIN = 0.3, 3


def _cord_advice(cfg: Config, frames: list[Any], results: list[Any]) -> None:
    """When many misses fell for want of a cord seen, say so, and what the recording gives
    with ``load.cable_visible: false`` (the detector then takes no evidence from the cord):
    a camera that does not see the cable, or a ``load.cable_rgb`` that is not its colour."""
    if not cfg.load.cable_visible:
        return
    cord, misses = cord_misses(results)
    if cord < _CORD_ADVICE_MIN or cord < _CORD_ADVICE_SHARE * misses:
        return
    r, g, b = cfg.load.cable_rgb
    print(
        f"tune: {cord} of the {misses} misses fell for want of a cord seen running into or "
        f"across the load (load.cable_rgb {r} {g} {b}, load.cable_visible true)"
    )
    off = replace(cfg, load=replace(cfg.load, cable_visible=False))
    tracker = Tracker(off)
    without, _ = evaluate(frames, tracker.process)
    print(f"tune: with load.cable_visible: false: {without.summary()}")
    print(
        "tune: if the camera does not see the cable (a line thinner than a pixel, one drawn "
        "out of the frame), set load.cable_visible: false; if it does, set load.cable_rgb to "
        "its colour as the camera sees it"
    )


def run(args: argparse.Namespace) -> int:

    if (args.hsv_lo is None) != (args.hsv_hi is None):
        raise CliError("give both --hsv-lo and --hsv-hi")
    if args.roi is not None and args.pixel is not None:
        raise CliError("give --roi or --pixel, not both")
    if args.max_frames is not None and args.max_frames <= 0:
        raise CliError(f"--max-frames must be > 0, got {args.max_frames}")
    if args.samples <= 0:
        raise CliError(f"--samples must be > 0, got {args.samples}")
    online = bool(args.connect)
    if args.source is None and not online:
        raise CliError("give --source (offline) or --vehicle ID --connect ENDPOINT (online)")
    if (args.roi is not None or args.pixel is not None) and args.source is None:
        raise CliError("--roi/--pixel need --source")
    if args.hsv_lo is not None:  # checked before any frame is read
        try:
            DetectConfig(hsv_lo=list(args.hsv_lo), hsv_hi=list(args.hsv_hi))
        except ConfigError as exc:
            raise CliError(str(exc)) from exc
    if online and args.hsv_lo is None and args.roi is None and args.pixel is None:
        # Sending the config's thresholds would silently revert what was just set live.
        raise CliError(
            "online tuning needs the thresholds to send: --hsv-lo/--hsv-hi, or --source with "
            "--roi/--pixel to propose them (the config's values are not sent by default)"
        )
    base = load_config(args.config) if args.config else None
    frames: list[Any] = []
    cfg = base or Config()
    if args.source is not None:
        frames, config_path = _load_frames(args.source, cfg, args.max_frames)
        if base is None and config_path is not None:
            cfg = load_config(config_path)
            print(f"tune: using the recording's config {config_path}", file=sys.stderr)

    hsv_lo, hsv_hi = cfg.detect.hsv_lo, cfg.detect.hsv_hi
    if args.roi is not None or args.pixel is not None:
        if not 0 <= args.frame < len(frames):
            raise CliError(f"--frame {args.frame}: the source has frames 0..{len(frames) - 1}")
        image = frames[args.frame].image
        try:
            if args.roi is not None:
                x, y, w, h = args.roi
                if w <= 0 or h <= 0:
                    raise ValueError(f"--roi width and height must be > 0, got {w}x{h}")
                px = region_pixels(image, (x, y, w, h))
            else:
                px = disc_pixels(image, args.pixel[0], args.pixel[1], args.radius)
            hsv_lo, hsv_hi = propose_hsv(px)
        except ValueError as exc:
            raise CliError(str(exc)) from exc
        wrap = " (hue wraps)" if hsv_lo[0] > hsv_hi[0] else ""
        print(f"tune: proposed from {len(px)} pixels: hsv_lo {hsv_lo} hsv_hi {hsv_hi}{wrap}")
    if args.hsv_lo is not None:
        hsv_lo, hsv_hi = args.hsv_lo, args.hsv_hi
    cfg = _with_hsv(cfg, hsv_lo, hsv_hi)

    if frames:
        print(
            f"tune: evaluating hsv_lo {hsv_lo} hsv_hi {hsv_hi} on {len(frames)} frames...",
            file=sys.stderr,
            flush=True,
        )
        tracker = Tracker(cfg)
        results: list[Any] = []

        def process(frame: Any) -> Any:
            msg = tracker.process(frame)
            results.append(tracker.last_result)
            return msg

        ev, msgs = evaluate(frames, process)
        print(f"tune: {ev.summary()}")
        if args.whole:
            proposal = propose_over_frames(frames, msgs, (list(hsv_lo), list(hsv_hi)))
            if proposal is None:
                raise CliError("--whole: the load was found in no frame; give --roi/--pixel")
            print(f"tune: proposed {proposal.summary()}")
            hsv_lo, hsv_hi = proposal.hsv_lo, proposal.hsv_hi
            cfg = _with_hsv(cfg, hsv_lo, hsv_hi)
            results.clear()
            tracker = Tracker(cfg)
            ev, msgs = evaluate(frames, process)
            print(f"tune: with them: {ev.summary()}")
        if args.explain:
            lines, tally = explain_rows(frames, results, cfg.detect)
            for line in lines:
                print(f"tune: {line}")
            if tally:
                text = ", ".join(
                    f"{k} {v}" for k, v in sorted(tally.items(), key=lambda kv: -kv[1])
                )
                print(f"tune: misses by gate: {text}")
            else:
                print("tune: no miss had a rejected blob (nothing in the HSV range, or no miss)")
            _cord_advice(cfg, frames, results)
        if args.sheet:
            sheet = contact_sheet(frames, msgs, cfg.detect, samples=args.samples)
            if not cv2.imwrite(args.sheet, sheet):
                raise CliError(f"--sheet {args.sheet}: cannot write the PNG")
            print(f"tune: wrote contact sheet {args.sheet} ({sheet.shape[1]}x{sheet.shape[0]})")

    if online:
        bus_cfg = config_from_args(cfg, args)
        vid = bus_cfg.vehicle.id
        bus = open_bus(bus_cfg)
        try:
            reply, status = apply_online(
                bus, vid, list(hsv_lo), list(hsv_hi), timeout_s=args.timeout, watch_s=args.watch
            )
        except CliError as exc:  # no tracker there, or it refused: not bad input
            print(f"loadcam tune: {exc}", file=sys.stderr)
            return 1
        finally:
            bus.close()
        print(f"tune: {vid} acknowledged hsv_lo {reply['hsv_lo']} hsv_hi {reply['hsv_hi']}")
        if status is None:
            print(f"tune: no status from {vid} within {args.watch:g} s")
        elif status["rate"] is None:
            print(f"tune: {vid} processed no frames since the change (state {status['state']})")
        else:
            print(
                f"tune: {vid} detection rate after the change: {100.0 * status['rate']:.1f}% "
                f"({status['detections']}/{status['frames']} frames, state {status['state']})"
            )

    if args.save:
        save_hsv(Path(args.save), list(hsv_lo), list(hsv_hi))
        print(f"tune: saved hsv_lo {hsv_lo} hsv_hi {hsv_hi} to {args.save}")
    return 0
