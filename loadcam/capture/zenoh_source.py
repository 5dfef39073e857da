"""``zenoh:KEY`` frame source: camera frames published on the bus (docs/design.md §3 ``camera/frame``).

    zenoh:loadcam/sim1/camera/frame            frames until the source is closed
    zenoh:loadcam/sim1/camera/frame?idle_s=5   ... or until 5 s pass without a frame

Each sample is a JPEG or PNG image as payload with a JSON attachment: ``seq`` (int),
``t_capture_ns`` (int, CLOCK_MONOTONIC of the camera's host — loadcam's camera processes run
on the drone, so the source is ``live``), optional ``attitude_rad`` [roll, pitch, yaw] and
``gimbal_rad`` [roll, pitch]. The Zenoh callback only keeps the newest sample; the consumer
decodes it (``cv2.imdecode``) when it asks for the next frame, so a slow tracker skips frames
(counted as ``superseded``) instead of falling behind. A malformed image or attachment is
reported with a one-line reason, counted (``bad_image``, ``bad_attachment``, ``too_big``,
``wrong_size``: not the ``camera.image_size`` the geometry assumes) and skipped.

``state``: ``starting`` (nothing yet), ``running``, ``no_frames`` (nothing for 1 s while
waiting), ``ended`` (``idle_s`` passed without a frame), ``closed``. ``close()`` from another
thread wakes a waiting consumer at once.
"""

from __future__ import annotations

import json
import math
import threading
from typing import Any

import cv2
import numpy as np
import zenoh

from loadcam.bus.session import Bus, open_session
from loadcam.capture.base import ErrorSink, FrameSource, SourceError, _stderr, parse_query
from loadcam.config import Config
from loadcam.timing import now_ns
from loadcam.types import Attitude, Frame

NO_FRAMES_AFTER_S = 1.0
MAX_PAYLOAD_BYTES = 32 * 1024 * 1024  # refuse to decode anything larger
_WAIT_SLICE_S = 0.25


def parse_attachment(raw: bytes | None) -> dict[str, Any]:
    """The frame's JSON attachment, checked; raises ValueError with the reason."""
    if raw is None:
        raise ValueError("no attachment (expected JSON with seq and t_capture_ns)")
    try:
        meta = json.loads(raw)
    except (ValueError, UnicodeDecodeError) as exc:
        raise ValueError(f"attachment is not JSON: {exc}") from exc
    if not isinstance(meta, dict):
        raise ValueError(f"attachment must be a JSON object, got {type(meta).__name__}")
    for name in ("seq", "t_capture_ns"):
        v = meta.get(name)
        if not isinstance(v, int) or isinstance(v, bool) or v < 0:
            raise ValueError(f"attachment {name} must be a non-negative integer, got {v!r:.40}")
    for name, n in (("attitude_rad", 3), ("gimbal_rad", 2)):
        v = meta.get(name)
        if v is None:
            continue
        if not (
            isinstance(v, list)
            and len(v) == n
            and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
            and all(math.isfinite(x) for x in v)
        ):
            raise ValueError(f"attachment {name} must be {n} finite numbers, got {v!r:.60}")
    return meta


def frame_from_sample(
    payload: bytes,
    attachment: bytes | None,
    key: str,
    image_size: tuple[int, int] | None = None,
) -> Frame:
    """Decode one published frame; raises ValueError(reason, detail) with reason
    ``bad_attachment``, ``too_big``, ``bad_image`` or ``wrong_size`` (not ``image_size``
    [width, height], the camera model's: the geometry would be wrong)."""
    try:
        meta = parse_attachment(attachment)
    except ValueError as exc:
        raise ValueError("bad_attachment", str(exc)) from exc
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise ValueError("too_big", f"payload of {len(payload)} bytes (limit {MAX_PAYLOAD_BYTES})")
    image = (
        cv2.imdecode(np.frombuffer(payload, dtype=np.uint8), cv2.IMREAD_COLOR) if payload else None
    )
    if image is None or image.ndim != 3 or image.shape[2] != 3 or image.size == 0:
        raise ValueError("bad_image", f"payload of {len(payload)} bytes is not a JPEG/PNG image")
    if image_size is not None and (image.shape[1], image.shape[0]) != tuple(image_size):
        raise ValueError(
            "wrong_size",
            f"frame is {image.shape[1]}x{image.shape[0]}, the camera model is "
            f"{image_size[0]}x{image_size[1]} (camera.image_size)",
        )
    att = meta.get("attitude_rad")
    gim = meta.get("gimbal_rad")
    return Frame(
        image=image,
        seq=int(meta["seq"]),
        t_capture_ns=int(meta["t_capture_ns"]),
        attitude=Attitude.from_seq(att) if att is not None else None,
        gimbal_rad=(float(gim[0]), float(gim[1])) if gim is not None else None,
        source=f"zenoh:{key}",
    )


class ZenohFrameSource(FrameSource):
    """Frames from a Zenoh key; see the module docstring."""

    live = True

    def __init__(
        self,
        key: str,
        cfg: Config,
        *,
        idle_s: float | None = None,
        bus: Bus | None = None,
        on_error: ErrorSink | None = _stderr,
    ) -> None:
        super().__init__(f"zenoh:{key}", on_error=on_error)
        try:
            zenoh.KeyExpr(key)
        except zenoh.ZError as exc:
            raise SourceError(f"zenoh:{key}: not a valid key expression") from exc
        self.key = key
        self.idle_s = idle_s
        width, height = cfg.camera.image_size
        self.image_size = (int(width), int(height))
        self.superseded = 0
        self._cond = threading.Condition()
        self._pending: tuple[bytes, bytes | None] | None = None
        self._closed = False
        self._own_bus = bus is None
        if bus is None:
            bus = Bus(open_session(cfg.bus), cfg.vehicle.id)
        self._bus = bus
        self._last_ns = now_ns()
        bus.subscribe_raw(key, self._hand_over)

    def _hand_over(self, sample: zenoh.Sample) -> None:
        """The Zenoh callback: keep the newest sample, nothing else."""
        if sample.kind != zenoh.SampleKind.PUT:
            return
        att = sample.attachment
        item = (sample.payload.to_bytes(), att.to_bytes() if att is not None else None)
        with self._cond:
            if self._pending is not None:
                self.superseded += 1
            self._pending = item
            self._cond.notify_all()

    def _take(self) -> tuple[bytes, bytes | None] | None:
        """Wait for the next sample; None when closed or idle for ``idle_s``."""
        with self._cond:
            while True:
                if self._closed:
                    return None
                if self._pending is not None:
                    item, self._pending = self._pending, None
                    return item
                idle = (now_ns() - self._last_ns) / 1e9
                if self.idle_s is not None and idle >= self.idle_s:
                    return None
                if idle >= NO_FRAMES_AFTER_S and self.state != "starting":
                    self.state = "no_frames"
                wait = _WAIT_SLICE_S
                if self.idle_s is not None:
                    wait = min(wait, max(self.idle_s - idle, 0.001))
                self._cond.wait(wait)

    def _next(self) -> Frame | None:
        while True:
            item = self._take()
            if item is None:
                return None
            self._last_ns = now_ns()
            try:
                frame = frame_from_sample(item[0], item[1], self.key, self.image_size)
            except ValueError as exc:
                reason, detail = exc.args if len(exc.args) == 2 else ("bad_image", str(exc))
                self.error(str(reason), str(detail))
                continue
            if self.state == "no_frames":
                self.state = "running"
            return frame

    def request_stop(self) -> None:
        """End the iteration soon (within a wait slice); safe from a signal handler."""
        self._closed = True

    @property
    def counters(self) -> dict[str, Any]:
        return {**super().counters, "superseded": self.superseded}

    def _close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        if self._own_bus:
            self._bus.close()


def open_zenoh_source(
    key: str,
    cfg: Config,
    *,
    bus: Bus | None = None,
    on_error: ErrorSink | None = _stderr,
) -> ZenohFrameSource:
    """``zenoh:KEY[?idle_s=S]`` (``key`` is what follows ``zenoh:``). With ``bus``, the source
    subscribes on that session (the tracker's own); otherwise it opens one from ``cfg.bus``
    and closes it with the source."""
    key_expr, _, query = key.partition("?")
    options = parse_query(query, ("idle_s",), f"zenoh:{key}")
    idle_s: float | None = None
    if "idle_s" in options:
        try:
            idle_s = float(options["idle_s"])
        except ValueError as exc:
            raise SourceError(f"zenoh:{key}: idle_s must be a number of seconds") from exc
        if not (math.isfinite(idle_s) and idle_s > 0):
            raise SourceError(f"zenoh:{key}: idle_s must be > 0, got {options['idle_s']}")
    if not key_expr:
        raise SourceError("zenoh:KEY needs a key, e.g. zenoh:loadcam/sim1/camera/frame")
    return ZenohFrameSource(key_expr, cfg, idle_s=idle_s, bus=bus, on_error=on_error)
