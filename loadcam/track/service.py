"""The tracker on the bus: ``load`` per frame, ``status``, ``preview``, attitude in, live
``detect`` settings (docs/design.md §3).

:class:`TrackLoop` is the loop body (outputs and clock handed in; tests run it alone);
:class:`TrackService` wires it to a :class:`loadcam.bus.session.Bus`:

* every frame's ``load`` message is published (the message the pipeline returns);
* ``vehicle/attitude`` is kept as a short history (the Zenoh callback only appends) and
  interpolated to each frame's capture time (:func:`interpolate_attitude`: per angle, yaw
  and the others wrapped to the shorter way round). A frame that carries its own attitude
  (recordings, the simulated camera) keeps it. When the history has nothing within
  ``stale_periods`` periods of the topic's rate (3 × 10 ms) of the capture time, the
  tracker assumes level and the message says ``attitude_stale: true``;
* ``status`` at ``bus.status_hz`` from a service thread, so it keeps coming while no frames
  arrive: process ``track``, ``state`` (``starting``, ``running``, ``no_frames``,
  ``reconnecting``, ``ended``, ``stopped``), fps, detection rate, end-to-end latency and
  processing time p50/p99 (ms), drops by reason, the source's state and counters, the
  bus counters, the ``config/detect`` tally and ``last_error``;
* ``preview``: a small JPEG (``PREVIEW_WIDTH`` px wide) with the HSV mask outline and the
  detection drawn, at ``bus.preview_hz``, only while someone subscribes (Zenoh matching
  status on the preview publisher);
* ``config/detect``: puts are queued by the callback and applied by the service thread
  through :func:`loadcam.config.replace_section` (a bad one changes nothing, is counted as
  ``rejected`` and its reason becomes ``last_error``); the queryable on the same key answers
  with the ``detect`` section in force (JSON, the form a put takes); a query that carries a
  payload applies it first and gets an error reply when it is rejected.

Tracker state is shared by the frame loop and the service thread under one lock; nothing
else is shared. Under systemd (``Type=notify``) the service thread sends ``READY=1`` at
start, ``STATUS=`` with the status, ``WATCHDOG=1`` keep-alives while the frame loop is not
stuck on one frame (waiting for the camera is not stuck) and ``STOPPING=1`` at the end
(:mod:`loadcam.watchdog`; all no-ops without ``NOTIFY_SOCKET``).
"""

from __future__ import annotations

import bisect
import collections
import math
import threading
from collections.abc import Callable, Iterable, Sequence
from typing import Any, Protocol

import cv2
import numpy as np
import zenoh

from loadcam import watchdog
from loadcam.bus import topics
from loadcam.bus.session import Bus, Received, open_bus
from loadcam.capture.zenoh_source import open_zenoh_source
from loadcam.config import Config, ConfigError, DetectConfig, replace_section, to_dict
from loadcam.detect import threshold
from loadcam.schema import Load, Status, VehicleAttitude
from loadcam.timing import now_ns
from loadcam.track.pipeline import Tracker
from loadcam.types import Attitude, Frame

PREVIEW_WIDTH = 320
PREVIEW_JPEG_QUALITY = 70
NO_FRAMES_AFTER_S = 1.0
STUCK_AFTER_S = 5.0  # one frame in the tracker longer than this: stop the watchdog keep-alives
_WINDOW = 300  # frames kept for fps, detection rate and latency percentiles
_HISTORY = 256  # attitude samples kept (2.5 s at 100 Hz)
_SERVICE_TICK_S = 0.02

Sink = Callable[[Load], None]
AttitudeSample = tuple[int, float, float, float]  # t_ns, roll, pitch, yaw


# --------------------------------------------------------------------------- attitude


def _wrap(a: float) -> float:
    """An angle in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _lerp_angle(a: float, b: float, f: float) -> float:
    return _wrap(a + _wrap(b - a) * f)


def interpolate_attitude(
    samples: Sequence[AttitudeSample], t_ns: int, max_gap_ns: int
) -> Attitude | None:
    """The attitude at ``t_ns`` from time-ordered samples, or None (stale).

    Between two samples no further apart than ``max_gap_ns``: per-angle linear
    interpolation the shorter way round (yaw wraps at ±pi). Otherwise the nearest sample if
    it is within ``max_gap_ns`` of ``t_ns``; else None."""
    if not samples:
        return None
    times = [s[0] for s in samples]
    i = bisect.bisect_left(times, t_ns)
    if i < len(samples) and times[i] == t_ns:
        return Attitude(samples[i][1], samples[i][2], samples[i][3])
    before = samples[i - 1] if i > 0 else None
    after = samples[i] if i < len(samples) else None
    if before is not None and after is not None and after[0] - before[0] <= max_gap_ns:
        f = (t_ns - before[0]) / (after[0] - before[0])
        return Attitude(*(_lerp_angle(before[k], after[k], f) for k in (1, 2, 3)))
    near = min(
        (s for s in (before, after) if s is not None),
        key=lambda s: abs(s[0] - t_ns),
    )
    if abs(near[0] - t_ns) <= max_gap_ns:
        return Attitude(near[1], near[2], near[3])
    return None


class AttitudeHistory:
    """Recent ``vehicle/attitude`` samples (by their ``t_ns``), fed by a Zenoh callback."""

    def __init__(self, *, maxlen: int = _HISTORY, stale_periods: float = 3.0) -> None:
        spec = topics.TOPICS["vehicle/attitude"]
        self.max_gap_ns = int(spec.stale_after_s(stale_periods) * 1e9)
        self._samples: collections.deque[AttitudeSample] = collections.deque(maxlen=maxlen)
        self._lock = threading.Lock()
        self.received = 0
        self.out_of_order = 0

    def add(self, t_ns: int, roll: float, pitch: float, yaw: float) -> None:
        with self._lock:
            if self._samples and t_ns <= self._samples[-1][0]:
                self.out_of_order += 1
                return
            self._samples.append((t_ns, roll, pitch, yaw))
            self.received += 1

    def add_received(self, item: Received) -> None:
        """The Zenoh callback (hand-over only): the message is already validated."""
        m = item.msg
        if isinstance(m, VehicleAttitude):
            self.add(m.t_ns, m.roll_rad, m.pitch_rad, m.yaw_rad)

    def at(self, t_ns: int) -> Attitude | None:
        """Interpolated attitude at ``t_ns``, None when stale or never received."""
        with self._lock:
            samples = list(self._samples)
        return interpolate_attitude(samples, t_ns, self.max_gap_ns)

    def newest_ns(self) -> int | None:
        with self._lock:
            return self._samples[-1][0] if self._samples else None


# --------------------------------------------------------------------------- preview


def render_preview(
    image: np.ndarray,
    params: DetectConfig,
    msg: Load,
    *,
    width: int = PREVIEW_WIDTH,
    quality: int = PREVIEW_JPEG_QUALITY,
) -> bytes:
    """A small JPEG of ``image`` with the HSV mask outline (yellow) and the detection
    (green circle and cross when valid) drawn on it."""

    h, w = image.shape[:2]
    scale = width / float(w)
    small = cv2.resize(image, (width, max(1, round(h * scale))), interpolation=cv2.INTER_AREA)
    mask = threshold(small, params)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(small, contours, -1, (0, 255, 255), 1)
    pixel = msg.pixel
    if pixel is not None:
        u, v = float(pixel[0]) * scale, float(pixel[1]) * scale
        r = max(3, round(math.sqrt(max(float(msg.area_px), 1.0) / math.pi) * scale))
        colour = (0, 255, 0) if msg.valid else (0, 0, 255)
        centre = (round(u), round(v))
        cv2.circle(small, centre, r, colour, 1, cv2.LINE_AA)
        cv2.drawMarker(small, centre, colour, cv2.MARKER_CROSS, 8, 1)
    label = f"#{msg.seq} {'ok' if msg.valid else msg.reason or 'miss'}"
    cv2.putText(small, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1)
    ok, jpeg = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError("preview: JPEG encoding failed")
    return jpeg.tobytes()


# --------------------------------------------------------------------------- statistics


def percentile(values: Iterable[float], q: float) -> float | None:
    """The ``q`` (0..100) percentile, nearest rank; None for no values."""
    data = sorted(values)
    if not data:
        return None
    k = max(0, min(len(data) - 1, math.ceil(q / 100.0 * len(data)) - 1))
    return data[k]


class FrameStats:
    """The last frames' arrival times, validity, latency and processing time."""

    def __init__(self, window: int = _WINDOW) -> None:
        self._lock = threading.Lock()
        self._t: collections.deque[int] = collections.deque(maxlen=window)
        self._valid: collections.deque[bool] = collections.deque(maxlen=window)
        self._latency: collections.deque[float] = collections.deque(maxlen=window)
        self._proc: collections.deque[float] = collections.deque(maxlen=window)
        self.frames = 0
        self.last_frame_ns: int | None = None

    def add(self, t_ns: int, valid: bool, latency_ms: float, processing_ms: float) -> None:
        with self._lock:
            self._t.append(t_ns)
            self._valid.append(valid)
            self._latency.append(latency_ms)
            self._proc.append(processing_ms)
            self.frames += 1
            self.last_frame_ns = t_ns

    def summary(self, now: int, fps_window_s: float = 2.0) -> dict[str, Any]:
        with self._lock:
            t = list(self._t)
            valid = list(self._valid)
            lat = list(self._latency)
            proc = list(self._proc)
        recent = [x for x in t if now - x <= fps_window_s * 1e9]
        fps = 0.0
        if len(recent) >= 2 and recent[-1] > recent[0]:
            fps = (len(recent) - 1) * 1e9 / (recent[-1] - recent[0])
        if recent and now - recent[-1] > fps_window_s * 1e9 / 2:
            fps = 0.0

        def pct(values: list[float]) -> dict[str, float | None]:
            return {"p50": percentile(values, 50), "p99": percentile(values, 99)}

        return {
            "fps": fps,
            "detection_rate": (sum(valid) / len(valid)) if valid else None,
            "latency_ms": pct(lat),
            "processing_ms": pct(proc),
        }


# --------------------------------------------------------------------------- the service


class TrackOutputs(Protocol):
    def publish(self, topic: str, msg: Any, t_ns: int | None = None) -> str:
        """Send one message; "" or why it was not sent."""
        ...

    def put_raw(self, topic: str, payload: bytes) -> None: ...


class TrackLoop:
    """The tracker's loop body with its outputs and clock handed in: each frame through the
    :class:`Tracker` and out as ``load`` (and a preview when due), the status, live
    ``detect`` settings. :class:`TrackService` wires it to the bus; tests run it alone."""

    def __init__(
        self,
        cfg: Config,
        tracker: Tracker,
        outputs: TrackOutputs,
        source: Any = None,
        *,
        clock: Callable[[], int] = now_ns,
        status_hz: float | None = None,
        preview_hz: float | None = None,
        preview_wanted: Callable[[], bool] = lambda: False,
        bus_counters: Callable[[], dict[str, Any]] = lambda: {"dropped": {}},
    ) -> None:
        self.cfg = cfg
        self.tracker = tracker
        self.outputs = outputs
        self.source = source
        self.clock = clock
        self.status_period_ns = int(1e9 / (status_hz or cfg.bus.status_hz))
        rate = cfg.bus.preview_hz if preview_hz is None else preview_hz
        self.preview_period_ns = int(1e9 / rate) if rate > 0 else 0
        self.stats = FrameStats()
        self.attitude = AttitudeHistory()
        self.counters: collections.Counter[str] = collections.Counter()
        self.last_error = ""
        self.state = "starting"
        self._lock = threading.Lock()  # the tracker and self.cfg
        self._last_preview_ns = 0
        self._peers = 0
        self._handling_since_ns = 0
        self._preview_wanted = preview_wanted
        self._bus_counters = bus_counters

    # ---- frames (the caller's thread)

    def attitude_for(self, frame: Frame) -> tuple[Attitude | None, bool]:
        """(attitude, stale) to hand the tracker for ``frame``."""
        if frame.attitude is not None:
            return None, False  # the frame's own attitude (the tracker uses it)
        att = self.attitude.at(frame.t_capture_ns)
        if att is None:
            self.counters["attitude_stale"] += 1
            return None, True
        return att, False

    def handle(self, frame: Frame) -> Load:
        """Process one frame and publish its ``load`` message (and a preview when due)."""
        self._handling_since_ns = self.clock()
        try:
            return self._handle(frame)
        finally:
            self._handling_since_ns = 0

    def _handle(self, frame: Frame) -> Load:
        att, stale = self.attitude_for(frame)
        t0 = self.clock()
        with self._lock:
            msg = self.tracker.process(frame, att, attitude_stale=stale)
            params = self.tracker.detect_cfg
        t1 = self.clock()
        why = self.outputs.publish("load", msg, t1)
        if why:
            self._error("load_not_sent", f"load #{frame.seq}: {why}")
        self.stats.add(t1, msg.valid, float(msg.latency_ms), (t1 - t0) / 1e6)
        wanted = self.preview_period_ns > 0 and self._preview_wanted()
        if wanted and t1 - self._last_preview_ns >= self.preview_period_ns:
            self._last_preview_ns = t1
            try:
                self.outputs.put_raw("preview", render_preview(frame.image, params, msg))
                self.counters["previews"] += 1
            except (ValueError, cv2.error) as exc:
                self._error("preview_failed", str(exc))
        return msg

    def detect_reply(self) -> bytes:
        """The ``detect`` section in force, as a ``config/detect`` message."""
        with self._lock:
            section = to_dict(self.cfg.detect)
        return topics.encode("config/detect", section)

    def apply_detect(self, msg: dict[str, Any]) -> str:
        """Apply a ``config/detect`` message; returns "" or the reason it was rejected."""
        fields = {k: v for k, v in msg.items() if k not in ("schema", "t_ns")}
        with self._lock:
            try:
                new = replace_section(self.cfg, "detect", fields)
            except (ConfigError, TypeError, ValueError) as exc:
                reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                self.counters["config_rejected"] += 1
                self.last_error = f"config/detect rejected: {reason}"
                return reason
            self.cfg = new
            self.tracker.update_detect(new.detect)
            self.counters["config_applied"] += 1
        return ""

    def _error(self, reason: str, detail: str) -> None:
        self.counters[reason] += 1
        self.last_error = f"{reason}: {detail}"

    def current_state(self, now: int) -> str:
        if self.state in ("ended", "stopped"):
            return self.state
        src_state = getattr(self.source, "state", "")
        if src_state == "reconnecting":
            return "reconnecting"
        last = self.stats.last_frame_ns
        if last is None:
            return "starting" if src_state in ("", "starting") else "no_frames"
        if now - last > NO_FRAMES_AFTER_S * 1e9:
            return "no_frames"
        return "running"

    def status_fields(self, now: int | None = None) -> Status:
        now = self.clock() if now is None else now
        summary = self.stats.summary(now)
        with self._lock:
            tracker_counters = self.tracker.counters
        source = self.source
        src_counters = dict(getattr(source, "counters", {}) or {})
        src_errors = dict(src_counters.get("errors", {}) or {})
        bus_counters = self._bus_counters()
        drops: dict[str, int] = {}
        for name, n in src_errors.items():
            drops[f"source_{name}"] = int(n)
        if src_counters.get("superseded"):
            drops["source_superseded"] = int(src_counters["superseded"])
        for name, n in bus_counters["dropped"].items():
            drops[f"bus_{name}"] = int(n)
        for name in ("config_rejected", "load_not_sent", "preview_failed"):
            if self.counters.get(name):
                drops[name] = self.counters[name]
        newest = self.attitude.newest_ns()
        last_error = self.last_error or getattr(source, "last_error", "") or ""
        return Status(
            process="track",
            state=self.current_state(now),
            fps=summary["fps"],
            detection_rate=summary["detection_rate"],
            latency_ms=summary["latency_ms"],
            processing_ms=summary["processing_ms"],
            drops=drops,
            source={
                "name": getattr(source, "name", ""),
                "state": getattr(source, "state", ""),
                "counters": src_counters,
            },
            peers=self._peers,
            attitude={
                "received": self.attitude.received,
                "age_ms": None if newest is None else (now - newest) / 1e6,
                "stale_frames": self.counters.get("attitude_stale", 0),
            },
            counters={
                "frames": self.stats.frames,
                **tracker_counters,
                "config_applied": self.counters.get("config_applied", 0),
                "config_rejected": self.counters.get("config_rejected", 0),
                "previews": self.counters.get("previews", 0),
                "bus": bus_counters,
            },
            last_error=last_error,
        )

    def publish_status(self, now: int | None = None) -> None:
        now = self.clock() if now is None else now
        why = self.outputs.publish("status", self.status_fields(now), now)
        if why:
            self._error("status_not_sent", why)


class _BusOutputs:
    def __init__(self, bus: Bus) -> None:
        self.bus = bus

    def publish(self, topic: str, msg: Any, t_ns: int | None = None) -> str:
        try:
            self.bus.publish(topic, msg, t_ns=t_ns)
        except topics.MessageError as exc:
            return str(exc)
        return ""

    def put_raw(self, topic: str, payload: bytes) -> None:
        self.bus.put_raw(topic, payload)


class TrackService(TrackLoop):
    """The :class:`TrackLoop` on a real bus: attitude in, config puts and queries, the
    service thread for status and the watchdog; see the module docstring."""

    def __init__(
        self,
        cfg: Config,
        bus: Bus,
        tracker: Tracker,
        source: Any = None,
        *,
        status_hz: float | None = None,
        preview_hz: float | None = None,
    ) -> None:
        rate = cfg.bus.preview_hz if preview_hz is None else preview_hz
        flag = bus.matching("preview") if rate > 0 else None
        super().__init__(
            cfg,
            tracker,
            _BusOutputs(bus),
            source,
            status_hz=status_hz,
            preview_hz=preview_hz,
            preview_wanted=(lambda: bool(flag)) if flag is not None else (lambda: False),
            bus_counters=bus.counters.snapshot,
        )
        self.bus = bus
        self.preview_flag = flag  # true while someone subscribes to the preview
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        bus.on("vehicle/attitude", self.attitude.add_received)
        self._config_puts = bus.queue("config/detect", maxsize=32)
        self._config_queries = bus.queryable("config/detect")

    def run(
        self,
        source: Iterable[Frame],
        sinks: Sequence[Sink] = (),
        *,
        max_frames: int | None = None,
        progress: Any = None,
    ) -> int:
        """The frame loop: every frame through :meth:`handle` and the sinks, until the
        source ends, ``max_frames`` or :meth:`request_stop`; returns the frame count."""
        if self.source is None:
            self.source = source
        self.start()
        n = 0
        try:
            for frame in source:
                msg = self.handle(frame)
                for sink in sinks:
                    sink(msg)
                n += 1
                if progress is not None:
                    progress.tick()
                if (max_frames is not None and n >= max_frames) or self._stop.is_set():
                    break
        finally:
            ended = not self._stop.is_set()
            self.stop("ended" if ended else "stopped")
        return n

    def request_stop(self) -> None:
        """Ask the loop to stop after the current frame (safe from a signal handler)."""
        self._stop.set()
        request = getattr(self.source, "request_stop", None)
        if request is not None:
            request()
        elif getattr(self.source, "live", False) and hasattr(self.source, "close"):
            # A live source may be waiting for a frame that never comes (camera
            # reconnecting): close it from a helper thread (not in the signal handler).
            threading.Thread(target=self.source.close, name="track-stop", daemon=True).start()

    # ---- the service thread: config puts and queries, status

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._serve, name="track-service", daemon=True)
            self._thread.start()
            watchdog.ready(
                f"loadcam track {self.bus.vehicle_id}: {getattr(self.source, 'name', '')}"
            )

    def stop(self, final_state: str = "stopped") -> None:
        """Stop the service thread and publish a last status with ``final_state``."""
        self._stop.set()
        if self._thread is not None:
            watchdog.stopping(f"loadcam track: {final_state}")
            self._thread.join(5.0)
            self._thread = None
        self.state = final_state
        if not self.bus.closed:
            self.publish_status()

    def loop_alive(self, now: int) -> bool:
        """False when one frame has been in the tracker for longer than ``STUCK_AFTER_S``
        (a hung loop: systemd's watchdog should restart us). Waiting for the source is a
        designed state (camera reconnecting), not a hang."""
        since = self._handling_since_ns
        return since == 0 or now - since < STUCK_AFTER_S * 1e9

    def peers(self) -> int:
        """Zenoh peers this session is connected to right now."""
        try:
            return len(list(self.bus.session.info.peers_zid()))
        except zenoh.ZError:  # a session closing under us: the count is informative only
            return 0

    def _serve(self) -> None:
        import sys

        next_status = now_ns()
        last_peers = -1
        while not self._stop.wait(_SERVICE_TICK_S):
            self.service_once()
            now = now_ns()
            if self.loop_alive(now):
                watchdog.notify_alive()  # rate-limited inside; a hung frame loop stops these
            if now >= next_status:
                summary = self.stats.summary(now)
                rate = summary["detection_rate"]
                watchdog.status(
                    f"{self.current_state(now)}, {summary['fps']:.1f} fps, detected "
                    f"{'-' if rate is None else f'{100.0 * rate:.0f}%'}, {self._peers} peer(s)"
                )
                self._peers = self.peers()
                if self._peers != last_peers:
                    # Start order does not matter: say when the bus has someone to talk to.
                    what = (
                        "no Zenoh peer yet (retrying)"
                        if self._peers == 0
                        else f"{self._peers} Zenoh peer(s)"
                    )
                    print(f"track: bus: {what}", file=sys.stderr, flush=True)
                    last_peers = self._peers
                self.publish_status(now)
                next_status = now + self.status_period_ns

    def service_once(self) -> None:
        """Apply queued ``config/detect`` puts and answer pending queries."""
        for item in self._config_puts.drain():
            if item.msg is not None:
                self.apply_detect(item.msg)
        self._config_queries.poll(self._answer_query)

    def _answer_query(self, payload: bytes | None) -> bytes:
        if payload:
            msg = topics.decode("config/detect", payload)  # MessageError -> error reply
            reason = self.apply_detect(msg)
            if reason:
                raise topics.MessageError("rejected", reason)
        return self.detect_reply()


# --------------------------------------------------------------------------- the process


def open_bus_source(spec: str, cfg: Config) -> tuple[Bus, Any]:
    """For ``zenoh:KEY``: the tracker's bus and a frame source subscribed on it (one
    session for the whole process)."""

    bus = open_bus(cfg)
    try:
        return bus, open_zenoh_source(spec.partition(":")[2], cfg, bus=bus)
    except BaseException:
        bus.close()
        raise


def run_on_bus(
    cfg: Config,
    source: Any,
    tracker: Tracker,
    sinks: Sequence[Sink] = (),
    *,
    max_frames: int | None = None,
    progress: Any = None,
    bus: Bus | None = None,
) -> int:
    """``loadcam track`` with the bus: open it (unless given), run :class:`TrackService`
    until the source ends or SIGINT/SIGTERM (a clean stop: last status, session closed,
    exit 0), close it. Returns the frame count."""
    import signal
    import sys

    if bus is None:
        bus = open_bus(cfg)
    service = TrackService(cfg, bus, tracker, source)
    endpoints = ", ".join(cfg.bus.listen) or "no listen endpoint"
    print(
        f"track: publishing on {topics.key_for(bus.vehicle_id, 'load')} ({endpoints})",
        file=sys.stderr,
        flush=True,
    )

    def on_signal(signum: int, _frame: object) -> None:
        print(f"track: {signal.Signals(signum).name}: stopping", file=sys.stderr, flush=True)
        service.request_stop()

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
    try:
        return service.run(source, sinks, max_frames=max_frames, progress=progress)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        bus.close()
