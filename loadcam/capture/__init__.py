"""Frame sources (docs/design.md §6): ``open_source(spec, cfg)`` gives an iterable
:class:`FrameSource` of :class:`loadcam.types.Frame`.

Specs: ``camera:N`` or ``camera:/dev/videoN`` (live V4L2 camera), ``video:PATH``,
``frames:DIR`` (a recording, docs/design.md §4), ``sim`` (rendered frames of a swinging load;
``sim?frames=N&seed=S&fast=1``), ``zenoh:KEY`` (frames from the bus; provided by
``loadcam.capture.zenoh_source.open_zenoh_source(key, cfg)``, imported only for it).
"""

from __future__ import annotations

import importlib

from loadcam.capture.base import ErrorSink, FrameSource, SourceError, _stderr, parse_query
from loadcam.config import Config

SPEC_FORMS = (
    "camera:N",
    "camera:/dev/videoN",
    "video:PATH",
    "frames:DIR",
    "sim[?frames=N&seed=S&fast=1]",
    "zenoh:KEY",
)


def open_source(spec: str, cfg: Config, *, on_error: ErrorSink | None = _stderr) -> FrameSource:
    """Open the frame source a spec names; raises :class:`SourceError` with a one-line
    reason (listing the valid forms for an unknown spec)."""
    kind, sep, rest = spec.partition(":")
    if kind == "frames" and sep and rest:
        from loadcam.capture.files import FolderSource

        return FolderSource(rest, fps=cfg.camera.fps, on_error=on_error)
    if kind == "video" and sep and rest:
        from loadcam.capture.files import VideoSource

        return VideoSource(rest, on_error=on_error)
    if kind == "camera" and sep and rest:
        if not (rest.isdigit() or rest.startswith("/dev/")):
            raise SourceError(f"{spec}: expected camera:N or camera:/dev/videoN")
        from loadcam.capture.camera import CameraSource

        return CameraSource(rest, cfg, on_error=on_error)
    if spec == "sim" or spec.startswith("sim?"):
        options = parse_query(spec[4:], ("frames", "seed", "fast"), spec)
        try:
            frames = int(options["frames"]) if "frames" in options else None
            seed = int(options.get("seed", "0"))
        except ValueError as exc:
            raise SourceError(f"{spec}: frames and seed must be integers") from exc
        if frames is not None and frames < 0:
            raise SourceError(f"{spec}: frames must be >= 0, got {frames}")
        fast = options.get("fast", "0") not in ("0", "false", "")
        from loadcam.capture.sim import SimSource

        return SimSource(cfg, frames=frames, seed=seed, realtime=not fast, on_error=on_error)
    if kind == "zenoh" and sep and rest:
        try:
            module = importlib.import_module("loadcam.capture.zenoh_source")
        except ModuleNotFoundError as exc:
            raise SourceError(f"{spec}: the Zenoh frame source is not available ({exc})") from exc
        source: FrameSource = module.open_zenoh_source(rest, cfg)
        return source
    raise SourceError(f"unknown source {spec!r}; valid forms: {', '.join(SPEC_FORMS)}")


__all__ = ["SPEC_FORMS", "FrameSource", "SourceError", "open_source", "parse_query"]
