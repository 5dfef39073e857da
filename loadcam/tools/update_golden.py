"""Regenerate the replay goldens: ``python -m loadcam.tools.update_golden`` (``make golden``).

Every recording ``recorded_frames/<name>/`` (a folder with ``meta.jsonl``) is replayed through
the tracker with the recording's own ``config.yaml`` and written to
``tests/golden/<name>.jsonl``: one ``load`` message a line, without the fields that depend
on the clock (``t_ns``, ``latency_ms``), floats rounded to 1e-6. ``--check`` compares
instead of writing and exits 1 when a golden differs (what the test does).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from loadcam.capture.files import FolderSource
from loadcam.config import Config, load_config
from loadcam.schema import to_dict
from loadcam.track.pipeline import Tracker

ROOT = Path(__file__).resolve().parents[2]
RECORDINGS = ROOT / "recorded_frames"
GOLDEN = ROOT / "tests" / "golden"
CLOCK_FIELDS = ("t_ns", "latency_ms")
DIGITS = 6


def normalise(value: Any) -> Any:
    """Floats rounded to ``DIGITS`` decimals, recursively (-0.0 becomes 0.0)."""
    if isinstance(value, float):
        r = round(value, DIGITS)
        return 0.0 if r == 0 else r
    if isinstance(value, list | tuple):
        return [normalise(v) for v in value]
    if isinstance(value, dict):
        return {k: normalise(v) for k, v in value.items()}
    return value


def recordings(root: Path = RECORDINGS) -> list[Path]:
    return (
        sorted(p for p in root.iterdir() if (p / "meta.jsonl").is_file()) if root.is_dir() else []
    )


def replay(
    folder: Path, progress: Callable[[int], None] | None = None, cfg: Config | None = None
) -> list[dict[str, Any]]:
    """The normalised ``load`` messages of one recording, in frame order."""
    source = FolderSource(folder, on_error=None)
    if cfg is None:
        cfg = load_config(source.config_path) if source.config_path else Config()
    tracker = Tracker(cfg)
    out = []
    with source:
        for frame in source:
            msg = tracker.process(frame)
            fields = to_dict(msg)
            out.append(normalise({k: v for k, v in fields.items() if k not in CLOCK_FIELDS}))
            if progress is not None:
                progress(len(out))
    return out


def golden_path(folder: Path) -> Path:
    return GOLDEN / f"{folder.name}.jsonl"


def read_golden(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def differences(
    got: list[dict[str, Any]], want: list[dict[str, Any]], tol: float = 1e-4
) -> list[str]:
    """Where two replays differ (floats within ``tol`` are equal); empty when they match."""

    def same(a: Any, b: Any) -> bool:
        if isinstance(a, float) or isinstance(b, float):
            return (
                isinstance(a, int | float)
                and isinstance(b, int | float)
                and math.isclose(a, b, abs_tol=tol)
            )
        if isinstance(a, list) and isinstance(b, list):
            return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
        if isinstance(a, dict) and isinstance(b, dict):
            return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
        return bool(a == b)

    out = []
    if len(got) != len(want):
        out.append(f"{len(got)} messages, golden has {len(want)}")
    for i, (g, w) in enumerate(zip(got, want)):
        if not same(g, w):
            keys = sorted(k for k in set(g) | set(w) if not same(g.get(k), w.get(k)))
            out.append(f"message {i} (seq {w.get('seq')}): {', '.join(keys)} differ")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m loadcam.tools.update_golden", description=__doc__.split("\n")[0]
    )
    parser.add_argument(
        "--check", action="store_true", help="compare with the goldens instead of writing them"
    )
    args = parser.parse_args(argv)
    folders = recordings()
    if not folders:
        print(f"update_golden: no recordings in {RECORDINGS}", file=sys.stderr)
        return 2
    GOLDEN.mkdir(parents=True, exist_ok=True)
    failed = 0
    for folder in folders:
        print(f"update_golden: replaying {folder.name} ...", file=sys.stderr, flush=True)
        msgs = replay(folder)
        path = golden_path(folder)
        if args.check:
            diff = differences(msgs, read_golden(path)) if path.is_file() else [f"no golden {path}"]
            for line in diff[:10]:
                print(f"update_golden: {folder.name}: {line}", file=sys.stderr)
            failed += bool(diff)
            continue
        path.write_text("".join(json.dumps(m, separators=(",", ":")) + "\n" for m in msgs))
        valid = sum(m["valid"] for m in msgs)
        print(f"update_golden: wrote {path} ({len(msgs)} frames, {valid} valid)", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
