"""``loadcam record --source SRC --out DIR [--frames N]``: write a recording folder
(docs/design.md §4): one image per frame, ``meta.jsonl`` (seq, t_capture_ns, and attitude_rad,
gimbal_rad, truth when the source knows them) and the ``config.yaml`` in use."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import cv2
import yaml

from loadcam.capture.base import FrameSource, SourceError
from loadcam.config import Config, load_config, to_dict
from loadcam.errors import CliError
from loadcam.timing import now_ns
from loadcam.types import Frame


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--source",
        required=True,
        help="frame source: camera:N, video:PATH, frames:DIR, sim, zenoh:KEY",
    )
    parser.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="recording folder to write (must be new or empty)",
    )
    parser.add_argument(
        "--frames",
        type=int,
        default=None,
        metavar="N",
        help="stop after N frames (default: until the source ends)",
    )
    parser.add_argument(
        "--config", metavar="FILE", help="vehicle config (default: built-in defaults)"
    )
    parser.add_argument(
        "--format", choices=("png", "jpg"), default="png", help="image format (default png)"
    )
    parser.add_argument(
        "--jpeg-quality", type=int, default=90, metavar="Q", help="JPEG quality 1..100 (default 90)"
    )


def meta_line(frame: Frame, file: str) -> dict[str, Any]:
    """The meta.jsonl object of one frame."""
    meta: dict[str, Any] = {"file": file, "seq": frame.seq, "t_capture_ns": frame.t_capture_ns}
    if frame.attitude is not None:
        meta["attitude_rad"] = frame.attitude.as_list()
    if frame.gimbal_rad is not None:
        meta["gimbal_rad"] = list(frame.gimbal_rad)
    if frame.truth is not None:
        meta["truth"] = frame.truth
    return meta


def record(
    source: FrameSource,
    out: Path,
    cfg: Config,
    *,
    max_frames: int | None = None,
    fmt: str = "png",
    jpeg_quality: int = 90,
    progress: bool = True,
) -> int:
    """Write frames of ``source`` into ``out``; returns the number written."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
    params = [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality] if fmt == "jpg" else []
    written = 0
    t_report = now_ns()
    with (out / "meta.jsonl").open("w", encoding="utf-8") as meta:
        for frame in source:
            name = f"{frame.seq:06d}.{fmt}"
            if not cv2.imwrite(str(out / name), frame.image, params):
                raise SourceError(f"cannot write {out / name}")
            meta.write(json.dumps(meta_line(frame, name), separators=(",", ":")) + "\n")
            written += 1
            if progress and now_ns() - t_report > 1_000_000_000:
                t_report = now_ns()
                print(f"record: {written} frames", file=sys.stderr, flush=True)
            if max_frames is not None and written >= max_frames:
                break
    return written


def run(args: argparse.Namespace) -> int:
    from loadcam.capture import open_source

    if args.frames is not None and args.frames <= 0:
        raise CliError(f"--frames must be > 0, got {args.frames}")
    if not 1 <= args.jpeg_quality <= 100:
        raise CliError(f"--jpeg-quality must be in 1..100, got {args.jpeg_quality}")
    out = Path(args.out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise CliError(f"--out {out} exists and is not an empty folder")
    cfg = load_config(args.config)
    try:
        source = open_source(args.source, cfg)
    except SourceError as exc:
        raise CliError(str(exc)) from exc
    with source:
        try:
            n = record(
                source,
                out,
                cfg,
                max_frames=args.frames,
                fmt=args.format,
                jpeg_quality=args.jpeg_quality,
            )
        except (SourceError, OSError) as exc:
            raise CliError(str(exc)) from exc
    errors = sum(source.errors.values())
    print(f"record: wrote {n} frames to {out} ({errors} bad inputs skipped)", file=sys.stderr)
    return 0
