"""``loadcam record --source SRC --out DIR [--max-frames N]``: write a recording folder
(docs/design.md §4): one image per frame, ``meta.jsonl`` (seq, t_capture_ns, and attitude_rad,
gimbal_rad, truth when the source knows them) and the ``config.yaml`` in use.

Images are JPEG by default (as ``loadcam render``; ``--format png`` for lossless, about ten
times the size). Progress goes to stderr once a second. Stopped by Ctrl-C, the frames
written so far stay a valid recording; with none written the folder is left as it was.
``--force`` overwrites a folder that already holds a recording."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import cv2
import yaml

from loadcam.capture import open_source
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
        "--max-frames",
        type=int,
        default=None,
        metavar="N",
        help="stop after N frames (default: until the source ends or Ctrl-C)",
    )
    # The spellings of earlier releases, kept (hidden) for one release.
    parser.add_argument("--frames", type=int, dest="max_frames", help=argparse.SUPPRESS)
    parser.add_argument(
        "--config", metavar="FILE", help="vehicle config (default: built-in defaults)"
    )
    parser.add_argument(
        "--format", choices=("jpg", "png"), default="jpg", help="image format (default jpg)"
    )
    parser.add_argument(
        "--quality", type=int, default=90, metavar="Q", help="JPEG quality 1..100 (default 90)"
    )
    parser.add_argument("--jpeg-quality", type=int, dest="quality", help=argparse.SUPPRESS)
    parser.add_argument(
        "--force", action="store_true", help="overwrite a folder that already holds a recording"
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
    fmt: str = "jpg",
    jpeg_quality: int = 90,
    progress: bool = True,
) -> int:
    """Write frames of ``source`` into ``out``; returns the number written. Interrupted
    (Ctrl-C) before the first frame, it removes the files it created and re-raises."""
    out.mkdir(parents=True, exist_ok=True)
    config_path, meta_path = out / "config.yaml", out / "meta.jsonl"
    params = [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality] if fmt == "jpg" else []
    written = 0
    t_report = now_ns()
    try:
        config_path.write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False), encoding="utf-8")
        with meta_path.open("w", encoding="utf-8") as meta:
            for frame in source:
                name = f"{frame.seq:06d}.{fmt}"
                if not cv2.imwrite(str(out / name), frame.image, params):
                    raise SourceError(f"cannot write {out / name}")
                meta.write(json.dumps(meta_line(frame, name), separators=(",", ":")) + "\n")
                meta.flush()
                written += 1
                if progress and now_ns() - t_report > 1_000_000_000:
                    t_report = now_ns()
                    print(f"record: {written} frames", file=sys.stderr, flush=True)
                if max_frames is not None and written >= max_frames:
                    break
    except KeyboardInterrupt:
        if written == 0:
            config_path.unlink(missing_ok=True)
            meta_path.unlink(missing_ok=True)
        raise
    return written


def _clear_recording(out: Path) -> None:
    """Remove what a recording holds (meta.jsonl, config.yaml, the images it lists)."""
    meta = out / "meta.jsonl"
    for line in meta.read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            name = json.loads(line).get("file")
        except (ValueError, AttributeError):
            continue
        if isinstance(name, str) and "/" not in name and name not in ("", ".", ".."):
            (out / name).unlink(missing_ok=True)
    meta.unlink()
    (out / "config.yaml").unlink(missing_ok=True)


def run(args: argparse.Namespace) -> int:
    if args.max_frames is not None and args.max_frames <= 0:
        raise CliError(f"--max-frames must be > 0, got {args.max_frames}")
    if not 1 <= args.quality <= 100:
        raise CliError(f"--quality must be in 1..100, got {args.quality}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {out} exists and is not a folder")
    if out.is_dir() and (out / "meta.jsonl").exists():
        if not args.force:
            raise CliError(
                f"{out} already holds a recording (meta.jsonl); pass --force to overwrite"
            )
    elif out.is_dir() and any(out.iterdir()):
        raise CliError(f"--out {out} is not empty and holds no recording; give a new folder")
    cfg = load_config(args.config)
    try:
        n, errors = _record_source(args, out, cfg)
    except KeyboardInterrupt:
        meta = out / "meta.jsonl"
        n = len(meta.read_bytes().splitlines()) if meta.exists() else 0
        kept = f"{n} frames kept in {out}" if n else f"nothing written to {out}"
        print(f"record: interrupted; {kept}", file=sys.stderr)
        return 130
    print(f"record: wrote {n} frames to {out} ({errors} bad inputs skipped)", file=sys.stderr)
    if n == 0:
        (out / "meta.jsonl").unlink(missing_ok=True)
        (out / "config.yaml").unlink(missing_ok=True)
        raise CliError(f"no readable frame in {args.source} ({errors} bad inputs skipped)")
    return 0


def _record_source(args: argparse.Namespace, out: Path, cfg: Config) -> tuple[int, int]:
    """Open the source and record it; returns (frames written, bad inputs skipped)."""

    try:
        source = open_source(args.source, cfg)
    except SourceError as exc:
        raise CliError(str(exc)) from exc
    with source:
        try:
            if (out / "meta.jsonl").exists():
                _clear_recording(out)
            n = record(
                source,
                out,
                cfg,
                max_frames=args.max_frames,
                fmt=args.format,
                jpeg_quality=args.quality,
            )
        except (SourceError, OSError) as exc:
            raise CliError(str(exc)) from exc
    return n, sum(source.errors.values())
