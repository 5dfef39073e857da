"""Benchmarks run by ``loadcam bench``; one module each, ``run(quick) -> dict``."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from loadcam.config import Config
from loadcam.render.recording import write_recording

CHECKOUT_RECORDINGS = Path(__file__).resolve().parents[2] / "recorded_frames"

# kind, frames, seed: the commands in recorded_frames/README.md
RECORDING_RECIPES: dict[str, tuple[str, int, int]] = {
    "swing": ("swing", 300, 1),
    "hard_light": ("hard", 150, 2),
    "fixed_camera": ("fixed", 150, 3),
}


def recordings_root() -> Path:
    """``recorded_frames/`` of a checkout; from an installed package (no checkout), the same
    recordings rendered once into a cache folder (rendering is deterministic)."""
    if (CHECKOUT_RECORDINGS / "swing" / "meta.jsonl").is_file():
        return CHECKOUT_RECORDINGS
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    root = cache / "loadcam" / "recorded_frames"
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError:
        root = Path(tempfile.gettempdir()) / "loadcam-recorded_frames"
        root.mkdir(parents=True, exist_ok=True)
    for name in RECORDING_RECIPES:
        recording(name, root)
    return root


def recording(name: str, root: Path | None = None) -> Path:
    """The folder of one of ``recorded_frames/``'s recordings (rendered when missing)."""
    if root is None:
        root = recordings_root()
    folder = root / name
    if not (folder / "meta.jsonl").is_file():
        kind, frames, seed = RECORDING_RECIPES[name]
        print(
            f"bench: no checkout's recorded_frames/{name}: rendering it into {folder} "
            f"(loadcam render --kind {kind} --frames {frames} --seed {seed})",
            file=sys.stderr,
            flush=True,
        )
        write_recording(folder, kind, Config(), frames, seed, image_format="jpg", jpeg_quality=85)
    return folder
