"""``camera:N`` / ``camera:/dev/videoN``: a V4L2 camera read by a grabber thread.

The thread grabs continuously and keeps only the newest frame, stamped with
CLOCK_MONOTONIC at grab (``live`` is True), so the tracker never works on a stale backlog.
When the device fails or disappears the thread reopens it with exponential backoff from
``capture.reconnect_min_s`` to ``capture.reconnect_max_s``; meanwhile ``state`` is
``"reconnecting"`` and the failure is counted. The iteration never ends by itself: it waits
for the next frame (``close()`` stops it), except that a camera which never gave a first
frame within ``capture.first_frame_timeout_s`` raises :class:`SourceError` (no camera there).
OpenCV's own V4L2 warnings are silenced: the source says once, in one line, why it cannot
open the device, and counts the retries."""

from __future__ import annotations

import contextlib
import os
import threading

import cv2
import numpy as np

from loadcam.capture.base import ErrorSink, FrameSource, SourceError, _stderr
from loadcam.config import Config
from loadcam.timing import now_ns
from loadcam.types import Frame


def _device(spec: str) -> int | str:
    """``"0"`` -> 0, ``"/dev/video2"`` -> the path (cv2 opens both with CAP_V4L2)."""
    return int(spec) if spec.isdigit() else spec


class CameraSource(FrameSource):
    live = True

    def __init__(
        self,
        device: str,
        cfg: Config,
        *,
        on_error: ErrorSink | None = _stderr,
        backend: int = cv2.CAP_V4L2,
    ) -> None:
        super().__init__(f"camera:{device}", on_error=on_error)
        self._device = _device(device)
        self._cam = cfg.camera
        self._cap_cfg = cfg.capture
        self._backend = backend
        self._cond = threading.Condition()
        self._latest: tuple[np.ndarray, int] | None = None
        self._seq = 0
        self.dropped = 0  # frames replaced before anyone read them
        self.reconnects = 0
        self._stop = threading.Event()
        self._started_ns = now_ns()
        self._said = ""
        self._thread = threading.Thread(target=self._grab_loop, name=self.name, daemon=True)
        _quiet_opencv()
        self._thread.start()

    def _fail(self, reason: str, detail: str, backoff: float, again: str = "retry") -> None:
        """Say a failure once; the same failure again is only counted (a retry)."""
        if detail == self._said:
            self.errors[reason] += 1
            self.last_error = f"{self.name}: {detail}"
            return
        self._said = detail
        self.error(
            reason,
            f"{detail}; {again} in {backoff:.2f} s, then every "
            f"<= {self._cap_cfg.reconnect_max_s:g} s (repeats counted, not shown)",
        )

    def _why_not_open(self) -> str:
        dev = self._device
        path = dev if isinstance(dev, str) else f"/dev/video{dev}"
        if not os.path.exists(path):
            return f"cannot open the device: {path} does not exist (is the camera plugged in?)"
        if not os.access(path, os.R_OK | os.W_OK):
            return f"cannot open the device: no permission on {path} (join the 'video' group)"
        return f"cannot open the device {path} (busy, or not a V4L2 capture device)"

    def _open(self) -> cv2.VideoCapture | None:
        cap = cv2.VideoCapture(self._device, self._backend)
        if not cap.isOpened():
            cap.release()
            return None
        width, height = self._cam.image_size
        cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter.fourcc(*self._cam.fourcc))
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        cap.set(cv2.CAP_PROP_FPS, self._cam.fps)
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        return cap

    def _grab_loop(self) -> None:
        backoff = self._cap_cfg.reconnect_min_s
        cap = None
        while not self._stop.is_set():
            if cap is None:
                cap = self._open()
                if cap is None:
                    self.state = "reconnecting"
                    self._fail("open_failed", self._why_not_open(), backoff)
                    self._stop.wait(backoff)
                    backoff = min(self._cap_cfg.reconnect_max_s, backoff * 2)
                    continue
                if self.frames or self._seq:
                    self.reconnects += 1
            ok = cap.grab()
            t = now_ns()
            image = None
            if ok:
                ok, image = cap.retrieve()
            if not ok or image is None or image.ndim != 3:
                cap.release()
                cap = None
                self.state = "reconnecting"
                self._fail("device_lost", "grab failed", backoff, again="reopening")
                self._stop.wait(backoff)
                backoff = min(self._cap_cfg.reconnect_max_s, backoff * 2)
                continue
            backoff = self._cap_cfg.reconnect_min_s
            self._said = ""
            with self._cond:
                if self._latest is not None:
                    self.dropped += 1
                self._latest = (image, t)
                self._cond.notify()
        if cap is not None:
            cap.release()

    def _next(self) -> Frame | None:
        with self._cond:
            while self._latest is None:
                if self._stop.is_set():
                    return None
                self._check_first_frame()
                self._cond.wait(0.2)
            image, t = self._latest
            self._latest = None
        if self.state == "reconnecting":
            self.state = "running"
        seq = self._seq
        self._seq += 1
        return Frame(image, seq, t, source=self.name)

    def _check_first_frame(self) -> None:
        timeout_s = self._cap_cfg.first_frame_timeout_s
        if self._seq or timeout_s <= 0 or now_ns() - self._started_ns < timeout_s * 1e9:
            return
        why = self.last_error.removeprefix(f"{self.name}: ") or "no frame from the device"
        raise SourceError(
            f"{self.name}: no frame within {timeout_s:g} s: {why.split('; retry')[0]} "
            "(capture.first_frame_timeout_s; 0 keeps trying)"
        )

    def _close(self) -> None:
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        self._thread.join(timeout=2.0)


def _quiet_opencv() -> None:
    """OpenCV prints two WARN lines per failed V4L2 open; the source says why itself."""
    with contextlib.suppress(AttributeError):  # an OpenCV build without the utilities
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
