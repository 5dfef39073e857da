"""``loadcam view``: the live picture on the ground laptop, in a Rerun viewer.

    loadcam view [--config ground.yaml] [--vehicle ID] --connect EP [--mask] [--save F.rrd]
    loadcam view --replay DIR|FILE.jsonl|LOG.csv [--save F.rrd]

Streams what the bus carries (live, also through the secured gateway with the ground
laptop's config), a ``monitor --record`` recording (its previews, when ``monitor --preview``
wrote them into the same folder, as ``<vehicle>-NNNNNN.jpg``) or a controller black-box
log to a Rerun viewer (``rerun-sdk``, which ships the viewer). Without ``--save`` it starts
the viewer; with ``--save FILE.rrd`` it writes a recording instead, to open later with
``rerun FILE.rrd`` or to share. Entities, per vehicle ``<id>/``:

* ``camera/image`` — the tracker's preview JPEG (it draws the HSV outline in yellow and the
  detection in it); ``camera/detection`` — the blob's centre and outline (a circle of the
  blob's area), green when valid, red when not; ``camera/roi`` — the window the tracker
  searches next while it tracks (``detect.roi_scale`` x the blob); ``camera/reason`` — the
  miss reason; ``camera/mask`` — with ``--mask``, the HSV mask of the preview with the
  config's ``detect`` thresholds;
* ``swing/north_deg``, ``swing/east_deg`` (``swing_rad`` of docs/design.md §3, in degrees),
  ``position/{north,east,height}_m`` and ``setpoint/{north,east,height}_m`` against time;
* ``world/vehicle``, ``world/cable``, ``world/load``, ``world/setpoint`` in 3-D (NED, z down);
* ``status/mode`` and ``status/flags`` — a line whenever they change.

Time is the ``time`` timeline: seconds since the first message (receive time live and for
a recording, the controller's clock for a black box).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from loadcam.bus import topics
from loadcam.bus.ground import Reach, RecordError, add_wait_argument, read_record
from loadcam.bus.session import add_bus_arguments, config_from_args, open_bus
from loadcam.config import Config, ConfigError, load_config, replace_section
from loadcam.control.blackbox import LogError, read_log
from loadcam.detect import threshold
from loadcam.errors import CliError
from loadcam.timing import now_ns

VALID_RGB = (40, 200, 40)
MISS_RGB = (230, 40, 40)
ROI_RGB = (80, 140, 255)
PREVIEW_NAME_RE = re.compile(r"^(?P<vid>[a-z0-9_-]+)-(?P<n>\d+)\.jpg$")


def _rr() -> Any:
    try:
        import rerun as rr
    except ModuleNotFoundError as exc:
        raise CliError(
            "loadcam view needs rerun-sdk: .venv/bin/pip install 'loadcam[view]' "
            "(or pip install rerun-sdk)"
        ) from exc
    return rr


def _get(msg: Any, name: str) -> Any:
    """A field of a typed message or of a plain dict (a black-box row, a replayed line)."""
    if isinstance(msg, dict):
        return msg.get(name)
    return getattr(msg, name, None)


@dataclass
class _Vehicle:
    pos_ned: list[float] | None = None
    load_ned: list[float] | None = None
    image_w: int = 0  # the last preview's width, px
    mode: str = ""
    flags: str = ""


@dataclass
class RerunSink:
    """Logs loadcam messages to one Rerun recording stream (the mapping in the module
    docstring). ``camera_width_px`` scales the tracker's full-frame pixels to the preview."""

    rec: Any
    cfg: Config = field(default_factory=Config)
    mask: bool = False
    vehicles: dict[str, _Vehicle] = field(default_factory=dict)
    t0_ns: int | None = None
    logged: int = 0

    def __post_init__(self) -> None:
        rr = _rr()
        self.rr = rr
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)

    def _v(self, vid: str) -> _Vehicle:
        if vid not in self.vehicles:
            self.vehicles[vid] = _Vehicle()
        return self.vehicles[vid]

    def at(self, t_ns: int) -> None:
        if self.t0_ns is None:
            self.t0_ns = t_ns
        self.rec.set_time("time", duration=(t_ns - self.t0_ns) / 1e9)

    def _scalar(self, path: str, value: Any) -> None:
        if isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value):
            self.rec.log(path, self.rr.Scalars([float(value)]))
            self.logged += 1

    def _world(self, vid: str) -> None:
        v = self.vehicles[vid]
        if v.pos_ned is None:
            return
        self.rec.log(f"{vid}/world/vehicle", self.rr.Points3D([v.pos_ned], radii=0.08))
        if v.load_ned is not None:
            load = [p + q for p, q in zip(v.pos_ned, v.load_ned)]
            self.rec.log(
                f"{vid}/world/load", self.rr.Points3D([load], radii=0.05, colors=[MISS_RGB])
            )
            self.rec.log(f"{vid}/world/cable", self.rr.LineStrips3D([[v.pos_ned, load]]))

    # ---- one method per kind of message

    def load(self, vid: str, msg: Any) -> None:
        v = self._v(vid)
        swing = _get(msg, "swing_rad")
        if swing is not None:
            self._scalar(f"{vid}/swing/north_deg", math.degrees(swing[0]))
            self._scalar(f"{vid}/swing/east_deg", math.degrees(swing[1]))
        load = _get(msg, "load_ned_m")
        if load is not None:
            v.load_ned = [float(x) for x in load]
            self._world(vid)
        valid = bool(_get(msg, "valid"))
        reason = _get(msg, "reason")
        if not valid:
            self.rec.log(f"{vid}/camera/reason", self.rr.TextLog(f"miss: {reason or 'lost'}"))
        pixel = _get(msg, "pixel")
        width = self.cfg.camera.image_size[0]
        scale = (v.image_w / width) if v.image_w else 1.0
        if pixel is None:
            self.rec.log(f"{vid}/camera/detection", self.rr.Clear(recursive=True))
            return
        u, w_ = float(pixel[0]) * scale, float(pixel[1]) * scale
        r = math.sqrt(max(float(_get(msg, "area_px") or 1.0), 1.0) / math.pi) * scale
        colour = VALID_RGB if valid else MISS_RGB
        circle = [
            [u + r * math.cos(a), w_ + r * math.sin(a)] for a in np.linspace(0, 2 * math.pi, 33)
        ]
        self.rec.log(
            f"{vid}/camera/detection/centre", self.rr.Points2D([[u, w_]], colors=[colour], radii=2)
        )
        self.rec.log(
            f"{vid}/camera/detection/outline", self.rr.LineStrips2D([circle], colors=[colour])
        )
        if valid and self.cfg.detect.roi:
            half = self.cfg.detect.roi_scale * r
            self.rec.log(
                f"{vid}/camera/roi",
                self.rr.Boxes2D(centers=[[u, w_]], half_sizes=[[half, half]], colors=[ROI_RGB]),
            )
        self.logged += 1

    def pose(self, vid: str, pos_ned: Any) -> None:
        if pos_ned is None:
            return
        v = self._v(vid)
        v.pos_ned = [float(x) for x in pos_ned]
        self._scalar(f"{vid}/position/north_m", v.pos_ned[0])
        self._scalar(f"{vid}/position/east_m", v.pos_ned[1])
        self._scalar(f"{vid}/position/height_m", -v.pos_ned[2])
        self._world(vid)

    def setpoint(self, vid: str, sp: Any) -> None:
        if sp is None:
            return
        self._scalar(f"{vid}/setpoint/north_m", sp[0])
        self._scalar(f"{vid}/setpoint/east_m", sp[1])
        self._scalar(f"{vid}/setpoint/height_m", -sp[2])
        self.rec.log(f"{vid}/world/setpoint", self.rr.Points3D([list(sp)], radii=0.04))

    def mode(self, vid: str, mode: Any, armed: Any, flags: Any) -> None:
        v = self._v(vid)
        text = f"{mode}{' ARMED' if armed else ''}"
        if mode and text != v.mode:
            v.mode = text
            self.rec.log(f"{vid}/status/mode", self.rr.TextLog(text))
        flag_text = ",".join(flags) if isinstance(flags, list | tuple) else str(flags or "")
        if flag_text != v.flags:
            v.flags = flag_text
            self.rec.log(f"{vid}/status/flags", self.rr.TextLog(flag_text or "-"))

    def state(self, vid: str, msg: Any) -> None:
        self.setpoint(vid, _get(msg, "setpoint_ned_m"))
        if _get(msg, "pose_ned_m") is not None and self._v(vid).pos_ned is None:
            self.pose(vid, _get(msg, "pose_ned_m"))
        mode = _get(msg, "mode")
        self.mode(vid, getattr(mode, "value", mode), _get(msg, "armed"), _get(msg, "flags"))

    def preview(self, vid: str, jpeg: bytes) -> None:
        v = self._v(vid)
        image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        if image is None:
            return
        v.image_w = int(image.shape[1])
        self.rec.log(
            f"{vid}/camera/image", self.rr.EncodedImage(contents=jpeg, media_type="image/jpeg")
        )
        if self.mask:
            mask = threshold(image, self.cfg.detect)
            self.rec.log(
                f"{vid}/camera/mask", self.rr.SegmentationImage((mask > 0).astype(np.uint8))
            )
        self.logged += 1

    def received(self, item: Any, jpeg: bytes | None = None) -> None:
        """One bus message (:class:`loadcam.bus.session.Received`)."""
        self.at(item.t_rx_ns)
        vid, topic, msg = item.vehicle_id, item.topic, item.msg
        if topic == "preview":
            payload = jpeg if jpeg is not None else item.payload
            if payload:
                self.preview(vid, payload)
        elif msg is None:
            return
        elif topic == "load":
            self.load(vid, msg)
        elif topic == "vehicle/pose":
            self.pose(vid, _get(msg, "pos_ned_m"))
        elif topic == "control/state":
            self.state(vid, msg)
        elif topic == "config/detect" and isinstance(msg, dict):
            self._detect_from(msg)

    def _detect_from(self, data: dict[str, Any]) -> None:
        """A tracker's ``config/detect``: the mask follows the thresholds it uses."""
        fields: dict[str, Any] = {k: data[k] for k in ("hsv_lo", "hsv_hi") if k in data}
        with contextlib.suppress(ConfigError):
            self.cfg = replace_section(self.cfg, "detect", fields)

    def blackbox_row(self, vid: str, row: dict[str, str]) -> None:
        """One row of a controller black box (``loadcam.control.blackbox.COLUMNS``)."""

        def num(c: str) -> float | None:
            try:
                v = float(row.get(c) or "nan")
            except ValueError:
                return None
            return v if math.isfinite(v) else None

        t = num("t_ns")
        if t is None:
            return
        self.at(int(t))
        pos = [num("pos_n"), num("pos_e"), num("pos_d")]
        if all(x is not None for x in pos):
            self.pose(vid, pos)
        sp = [num("sp_n"), num("sp_e"), num("sp_d")]
        if all(x is not None for x in sp):
            self.setpoint(vid, sp)
        sw = [num("swing_about_n_rad"), num("swing_about_e_rad")]
        load = [num("load_n"), num("load_e"), num("load_d")]
        if all(x is not None for x in sw):
            self._scalar(f"{vid}/swing/north_deg", math.degrees(sw[0]))  # type: ignore[arg-type]
            self._scalar(f"{vid}/swing/east_deg", math.degrees(sw[1]))  # type: ignore[arg-type]
        if all(x is not None for x in load):
            self._v(vid).load_ned = load  # type: ignore[assignment]
            self._world(vid)
        flags = [f for f in (row.get("flags") or "").split("|") if f]
        self.mode(vid, row.get("mode") or "", row.get("armed") == "1", flags)


# --------------------------------------------------------------------------- sources


def replay_items(path: Path) -> Iterator[tuple[Any, bytes | None]]:
    """The messages of a ``monitor --record`` file or folder, each with its preview JPEG
    when ``monitor --preview`` saved them beside it (the n-th preview of a vehicle is
    ``<vehicle>-<n>.jpg``)."""

    files = sorted(path.glob("monitor-*.jsonl")) if path.is_dir() else [path]
    if not files:
        raise CliError(f"--replay {path}: no monitor-*.jsonl recording in the folder")
    folder = path if path.is_dir() else path.parent
    previews: dict[str, int] = {}
    for f in files:
        for item in read_record(f):
            if isinstance(item, str):
                print(f"view: {item} (skipped)", file=sys.stderr)
                continue
            jpeg = None
            if item.topic == "preview":
                n = previews.get(item.vehicle_id, 0)
                previews[item.vehicle_id] = n + 1
                candidate = folder / f"{item.vehicle_id}-{n:06d}.jpg"
                jpeg = candidate.read_bytes() if candidate.is_file() else None
            yield item, jpeg


def _is_blackbox(path: Path) -> bool:
    """A controller black box: a CSV whose header starts like every release's."""
    try:
        with path.open(encoding="utf-8", errors="replace") as f:
            return f.readline().startswith("t_ns,mode,armed,pos_n,")
    except OSError:
        return False


def replay_blackbox(sink: RerunSink, paths: Iterable[Path], vid: str) -> int:

    rows = 0
    for p in paths:
        try:
            log = read_log(p)
        except LogError as exc:
            raise CliError(str(exc)) from exc
        for row in log.rows:
            sink.blackbox_row(vid, row)
            rows += 1
    return rows


# --------------------------------------------------------------------------- the command


def add_arguments(parser: argparse.ArgumentParser) -> None:

    parser.add_argument("--config", metavar="FILE", help="config with the bus section (ground)")
    parser.add_argument(
        "--replay",
        metavar="PATH",
        help="a `monitor --record` folder or .jsonl file, or a black-box CSV, instead of the bus",
    )
    parser.add_argument(
        "--save", metavar="FILE.rrd", help="write a Rerun recording instead of starting the viewer"
    )
    parser.add_argument(
        "--mask", action="store_true", help="also show the HSV mask of each preview"
    )
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    add_wait_argument(parser)
    add_bus_arguments(parser)


class ViewerError(Exception):
    """The Rerun viewer could not be started (no display, no viewer binary): exit 1."""


def _open_recording(args: argparse.Namespace) -> Any:
    rr = _rr()
    rec = rr.RecordingStream("loadcam")
    if args.save:
        path = Path(args.save)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CliError(f"--save {path}: {exc.strerror or exc}") from exc
        rec.save(str(path))
    else:
        # The viewer ships in the rerun-sdk wheel, beside this interpreter (.venv/bin/rerun),
        # which need not be on PATH.
        bin_dir = str(Path(sys.executable).parent)
        if bin_dir not in os.environ.get("PATH", "").split(os.pathsep):
            os.environ["PATH"] = bin_dir + os.pathsep + os.environ.get("PATH", "")
        if sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        ):
            raise ViewerError(
                "no display for the Rerun viewer (DISPLAY and WAYLAND_DISPLAY are unset); "
                "write a recording with --save FILE.rrd and open it where a display is "
                "(rerun FILE.rrd)"
            )
        try:
            rec.spawn()
        except Exception as exc:  # rerun raises its own error types for a viewer that fails
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ViewerError(
                f"cannot start the Rerun viewer ({first}); write a recording with "
                "--save FILE.rrd and open it where a display is (rerun FILE.rrd)"
            ) from exc
    return rec


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except RuntimeError as exc:  # the SDK's sink to a viewer that went away
        print(
            f"loadcam view: the Rerun viewer is gone: {str(exc).splitlines()[0]}", file=sys.stderr
        )
        return 1
    except ViewerError as exc:
        print(f"loadcam view: {exc}", file=sys.stderr)
        return 1


def _run(args: argparse.Namespace) -> int:

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CliError(f"--duration must be > 0 seconds, got {args.duration}")
    if not (math.isfinite(args.wait) and args.wait >= 0):
        raise CliError(f"--wait must be >= 0 seconds, got {args.wait}")
    if args.save and not args.save.endswith(".rrd"):
        raise CliError(f"--save {args.save}: a Rerun recording's name ends in .rrd")
    cfg = config_from_args(load_config(args.config), args)
    if args.replay:
        path = Path(args.replay)
        if not path.exists():
            raise CliError(f"--replay {path}: no such file or folder")
        blackbox = path.is_file() and _is_blackbox(path)
        items = None if blackbox else replay_items(path)
        if items is not None:
            try:
                first = next(items, None)
            except RecordError as exc:
                raise CliError(
                    f"{exc}; nor a black-box log (loadcam control's control-*.csv)"
                ) from exc
        rec = _open_recording(args)
        sink = RerunSink(rec, cfg, mask=args.mask)
        if blackbox:
            n = replay_blackbox(sink, [path], cfg.vehicle.id)
            what = f"{n} black-box rows"
        else:
            n = 0
            assert items is not None
            for item, jpeg in ([first] if first is not None else []) + list(items):
                sink.received(item, jpeg)
                n += 1
            what = f"{n} messages"
        rec.flush()
        where = args.save or "the viewer"
        print(f"view: {what} from {path} to {where}", file=sys.stderr)
        return 0
    return _live(args, cfg)


def _live(args: argparse.Namespace, cfg: Config) -> int:

    bus = open_bus(cfg)
    pattern = f"{topics.PREFIX}/{args.vehicle or '*'}/**"
    try:
        q = bus.subscribe_pattern(pattern)
        rec = _open_recording(args)
        sink = RerunSink(rec, cfg, mask=args.mask)
        where = ", ".join(cfg.bus.connect) or "local peers"
        print(f"view: {pattern} via {where} to {args.save or 'the viewer'}", file=sys.stderr)
        reach = Reach(bus, list(cfg.bus.connect), args.wait)
        end = None if args.duration is None else now_ns() + int(args.duration * 1e9)
        try:
            while end is None or now_ns() < end:
                why = reach.failed(now_ns())
                if why is not None:
                    print(f"loadcam view: {why}", file=sys.stderr, flush=True)
                    return 1
                item = q.get(0.1)
                if item is not None:
                    sink.received(item)
        except KeyboardInterrupt:
            pass
        rec.flush()
        print(f"view: {sink.logged} entities logged", file=sys.stderr)
    finally:
        bus.close()
    return 0
