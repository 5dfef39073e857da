"""``loadcam render``: write a rendered recording (docs/design.md §4) with ground truth.

    loadcam render --out DIR --kind {swing,hard,fixed,random} --frames N --seed S [--config FILE]

See :mod:`loadcam.render.recording` for what each kind shows.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from loadcam.config import load_config
from loadcam.errors import CliError
from loadcam.render.recording import KINDS, write_recording

MAX_FRAMES = 100_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, metavar="DIR", help="recording folder to write")
    parser.add_argument("--kind", required=True, choices=KINDS, help="what the recording shows")
    parser.add_argument("--frames", type=int, default=300, metavar="N", help="frames (default 300)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    parser.add_argument("--config", metavar="FILE", help="vehicle config (default: built-in)")
    parser.add_argument(
        "--format", choices=("jpg", "png"), default="jpg", help="image files (default jpg)"
    )
    parser.add_argument(
        "--quality", type=int, default=85, metavar="Q", help="JPEG quality 1..100 (default 85)"
    )
    parser.add_argument(
        "--force", action="store_true", help="overwrite a folder that already holds a recording"
    )


def run(args: argparse.Namespace) -> int:

    if not 1 <= args.frames <= MAX_FRAMES:
        raise CliError(f"--frames must be in 1..{MAX_FRAMES}, got {args.frames}")
    if not 1 <= args.quality <= 100:
        raise CliError(f"--quality must be in 1..100, got {args.quality}")
    if args.seed < 0:
        raise CliError(f"--seed must be >= 0, got {args.seed}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {out} exists and is not a folder")
    if (out / "meta.jsonl").exists() and not args.force:
        raise CliError(f"{out} already holds a recording (meta.jsonl); pass --force to overwrite")
    cfg = load_config(args.config)
    if (out / "meta.jsonl").exists():
        for old in list(out.glob("*.jpg")) + list(out.glob("*.png")):
            old.unlink()
    start = time.monotonic()
    last = [start]

    def progress(done: int, total: int) -> None:
        now = time.monotonic()
        if now - last[0] >= 1.0 or done == total:
            last[0] = now
            rate = done / max(now - start, 1e-9)
            print(
                f"render {args.kind}: {done}/{total} frames, {rate:.0f} fps",
                file=sys.stderr,
                flush=True,
            )

    try:
        counts = write_recording(
            out,
            args.kind,
            cfg,
            args.frames,
            args.seed,
            image_format=args.format,
            jpeg_quality=args.quality,
            progress=progress,
        )
    except OSError as exc:
        raise CliError(f"cannot write {out}: {exc.strerror or exc}") from exc
    print(
        f"wrote {counts['frames']} frames to {out} ({counts['visible']} with the load in view, "
        f"{counts['bytes'] / 1e6:.1f} MB of images)"
    )
    return 0
