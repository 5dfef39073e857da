"""Finite sources: a recording folder (``frames:DIR``, docs/design.md §4) and a video file
(``video:PATH``). Their frames carry the recording's own ``t_capture_ns`` (``live`` is
False)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import IO, Any

import cv2
import numpy as np

from loadcam.capture.base import ErrorSink, FrameSource, SourceError, _stderr
from loadcam.types import Attitude, Frame

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


def _floats(value: Any, n: int) -> tuple[float, ...] | None:
    if not isinstance(value, list) or len(value) != n:
        return None
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        return None
    out = tuple(float(v) for v in value)
    return out if all(math.isfinite(v) for v in out) else None


def parse_meta(obj: Any) -> tuple[dict[str, Any] | None, str]:
    """Check one meta.jsonl object; returns (fields, "") or (None, why it is unusable)."""
    if not isinstance(obj, dict):
        return None, f"expected a JSON object, got {type(obj).__name__}"
    file = obj.get("file")
    if not isinstance(file, str) or not file or "/" in file or "\\" in file or file.startswith("."):
        return None, f"'file' must be an image name in the folder, got {file!r}"
    seq, t = obj.get("seq"), obj.get("t_capture_ns")
    for name, v in (("seq", seq), ("t_capture_ns", t)):
        if not isinstance(v, int) or isinstance(v, bool) or v < 0:
            return None, f"{name!r} must be a non-negative integer, got {v!r}"
    out: dict[str, Any] = {"file": file, "seq": seq, "t_capture_ns": t}
    if obj.get("attitude_rad") is not None:
        att = _floats(obj["attitude_rad"], 3)
        if att is None:
            return None, f"'attitude_rad' must be [roll, pitch, yaw], got {obj['attitude_rad']!r}"
        out["attitude"] = Attitude(*att)
    if obj.get("gimbal_rad") is not None:
        gim = _floats(obj["gimbal_rad"], 2)
        if gim is None:
            return None, f"'gimbal_rad' must be [roll, pitch], got {obj['gimbal_rad']!r}"
        out["gimbal_rad"] = (gim[0], gim[1])
    truth = obj.get("truth")
    if truth is not None and not isinstance(truth, dict):
        return None, f"'truth' must be an object, got {truth!r}"
    out["truth"] = truth
    return out, ""


class FolderSource(FrameSource):
    """``frames:DIR``: images listed in ``meta.jsonl`` (one JSON object a line, in capture
    order). A folder without ``meta.jsonl`` is read as its images in name order, numbered
    from 0 and spaced at ``fps``. A non-JSON or incomplete meta line, a missing or an
    undecodable image is reported (naming the line or file), counted and skipped."""

    def __init__(
        self, folder: str | Path, *, fps: float = 30.0, on_error: ErrorSink | None = _stderr
    ):
        self.folder = Path(folder)
        super().__init__(f"frames:{self.folder}", on_error=on_error)
        if not self.folder.is_dir():
            raise SourceError(f"frames:{self.folder}: no such folder")
        cfg = self.folder / "config.yaml"
        self.config_path = cfg if cfg.is_file() else None
        meta = self.folder / "meta.jsonl"
        self._meta: IO[str] | None = None
        self._files: list[Path] = []
        self._line = 0
        self._period_ns = int(1e9 / fps)
        if meta.is_file():
            self._meta = meta.open("r", encoding="utf-8", errors="replace")
        else:
            self._files = sorted(
                p for p in self.folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES
            )
            if not self._files:
                raise SourceError(f"frames:{self.folder}: no meta.jsonl and no images")

    def _read(self, path: Path) -> np.ndarray | None:
        if not path.is_file():
            self.error("missing_image", f"{path.name}: no such image file")
            return None
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None or image.size == 0:
            self.error("corrupt_image", f"{path.name}: cannot decode the image")
            return None
        return image

    def _next(self) -> Frame | None:
        if self._meta is None:
            while self._line < len(self._files):
                path = self._files[self._line]
                seq = self._line
                self._line += 1
                image = self._read(path)
                if image is not None:
                    return Frame(image, seq, seq * self._period_ns, source=self.name)
            return None
        for raw in self._meta:
            self._line += 1
            text = raw.strip()
            if not text:
                continue
            try:
                obj = json.loads(text)
            except ValueError as exc:
                self.error("bad_meta", f"meta.jsonl line {self._line}: not JSON ({exc})")
                continue
            fields, why = parse_meta(obj)
            if fields is None:
                self.error("bad_meta", f"meta.jsonl line {self._line}: {why}")
                continue
            image = self._read(self.folder / fields["file"])
            if image is None:
                continue
            return Frame(
                image,
                fields["seq"],
                fields["t_capture_ns"],
                attitude=fields.get("attitude"),
                gimbal_rad=fields.get("gimbal_rad"),
                truth=fields["truth"],
                source=self.name,
                meta={"file": fields["file"], "line": self._line},
            )
        return None

    def _close(self) -> None:
        if self._meta is not None:
            self._meta.close()


class VideoSource(FrameSource):
    """``video:PATH``: every frame of a video file; ``t_capture_ns`` from the container's
    timestamps (or the frame index at the stream's rate)."""

    def __init__(self, path: str | Path, *, on_error: ErrorSink | None = _stderr):
        self.path = Path(path)
        super().__init__(f"video:{self.path}", on_error=on_error)
        if not self.path.is_file():
            raise SourceError(f"video:{self.path}: no such file")
        self._cap = cv2.VideoCapture(str(self.path))
        if not self._cap.isOpened():
            raise SourceError(f"video:{self.path}: cannot open it as a video")
        fps = self._cap.get(cv2.CAP_PROP_FPS)
        self._period_ns = (
            int(1e9 / fps) if fps and math.isfinite(fps) and fps > 0 else int(1e9 / 30)
        )
        self._seq = 0

    def _next(self) -> Frame | None:
        ok, image = self._cap.read()
        if not ok or image is None:
            return None
        pos_ms = self._cap.get(cv2.CAP_PROP_POS_MSEC)
        seq = self._seq
        self._seq += 1
        t = int(pos_ms * 1e6) if pos_ms and pos_ms > 0 else seq * self._period_ns
        if image.ndim == 2:
            image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
        return Frame(image, seq, t, source=self.name)

    def _close(self) -> None:
        self._cap.release()
