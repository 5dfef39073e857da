"""The one frame-source interface: an iterable of :class:`loadcam.types.Frame`.

Every source (camera, video file, recording folder, simulator, Zenoh) subclasses
:class:`FrameSource` and implements ``_next()``: return the next :class:`Frame`, or ``None``
when a finite source has ended. Bad input never raises out of the iteration: it is reported
with :meth:`FrameSource.error` (one line naming the file/line, counted by reason) and
skipped. What a consumer may read:

* ``state``: ``"starting"``, ``"running"``, ``"reconnecting"`` (live camera lost, retrying),
  ``"ended"`` (finite source done) or ``"closed"``;
* ``counters``: ``{"frames": n, "errors": {reason: n}}``; ``last_error``: the latest one-line
  reason, ``""`` when none;
* ``live``: True when ``Frame.t_capture_ns`` is this host's CLOCK_MONOTONIC at grab (so
  ``now - t_capture_ns`` is a latency), False for recordings and videos (their own clock);
* ``config_path``: a ``config.yaml`` the recording was made with, when there is one.
"""

from __future__ import annotations

import sys
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs

from loadcam.types import Frame

ErrorSink = Callable[[str], None]


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


class SourceError(Exception):
    """A source that cannot be opened at all (bad spec, missing folder or file)."""


class FrameSource:
    """Base class of every frame source; iterate it, then ``close()`` (or use ``with``)."""

    live: bool = False

    def __init__(self, name: str, *, on_error: ErrorSink | None = _stderr) -> None:
        self.name = name
        self.state = "starting"
        self.frames = 0
        self.errors: Counter[str] = Counter()
        self.last_error = ""
        self.config_path: Path | None = None
        self._on_error = on_error

    # -- what subclasses implement
    def _next(self) -> Frame | None:
        raise NotImplementedError

    def _close(self) -> None:
        """Release devices, threads and files."""

    # -- the interface
    def __iter__(self) -> Iterator[Frame]:
        return self

    def __next__(self) -> Frame:
        if self.state in ("ended", "closed"):
            raise StopIteration
        frame = self._next()
        if frame is None:
            if self.state != "closed":
                self.state = "ended"
            raise StopIteration
        self.frames += 1
        if self.state == "starting":
            self.state = "running"
        return frame

    def error(self, reason: str, detail: str) -> None:
        """Report and count one bad input; the source goes on with the next one."""
        self.errors[reason] += 1
        self.last_error = f"{self.name}: {detail}"
        if self._on_error is not None:
            self._on_error(f"loadcam capture: {self.last_error} ({reason}, skipped)")

    @property
    def counters(self) -> dict[str, Any]:
        return {"frames": self.frames, "errors": dict(self.errors)}

    def close(self) -> None:
        if self.state != "closed":
            self.state = "closed"
            self._close()

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def parse_query(text: str, allowed: tuple[str, ...], spec: str) -> dict[str, str]:
    """``a=1&b=2`` -> {"a": "1", "b": "2"}; unknown names raise SourceError."""
    out: dict[str, str] = {}
    for name, values in parse_qs(text, keep_blank_values=True).items():
        if name not in allowed:
            raise SourceError(
                f"{spec}: unknown option {name!r} (allowed: {', '.join(allowed) or 'none'})"
            )
        out[name] = values[-1]
    return out
