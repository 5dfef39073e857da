"""Fit the detector's calibrated confidence (:mod:`loadcam.detect.confidence`) and measure
how well it holds on other seeds.

    python -m loadcam.tools.calibrate_confidence                  # fit on the tuning seeds, print
    python -m loadcam.tools.calibrate_confidence --write          # ... and rewrite the tables
    python -m loadcam.tools.calibrate_confidence --evaluate 2026 --renderer mujoco

Fitting tracks every scene of the accuracy benchmark's variation set
(:func:`loadcam.benchmarks.accuracy.variation_scenes`) for each seed from scratch, on
loadcam's own renderer only, and pairs each valid detection's raw score with whether it is
right (its load direction within ``RIGHT_DEG`` of the truth; a detection with the load out of
view is wrong). Isotonic regression (pool adjacent violators) of right-or-wrong on the raw
score gives the probability, separately for candidates cut by the searched window's edge and
whole ones; blocks are pooled until each holds ``MIN_BLOCK`` detections and each block's
probability is (right + 0.5) / (n + 1), so no table says 0 or 1. It prints the tables, the
reliability table and the expected calibration error (ECE) on the fitted scenes.
``--evaluate`` prints the reliability table and ECE of the confidence in the code on other
seeds (held out) without fitting.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from loadcam.benchmarks.accuracy import (
    detection_right,
    expected_calibration_error,
    reliability,
    variation_scenes,
)
from loadcam.config import Config
from loadcam.detect import confidence
from loadcam.render import Scene, render
from loadcam.render.mjrender import render_mujoco
from loadcam.track.pipeline import Tracker
from loadcam.types import Frame

TUNING_SEEDS = (7, 8, 9, 10, 11, 12)
MIN_BLOCK = 30  # detections per isotonic block, at least
MODULE = Path(confidence.__file__)

Answer = tuple[float, bool, bool, float]  # (raw score, cut, right, calibrated confidence)


def answers(seed: int, n: int, renderer: str = "loadcam") -> list[Answer]:
    """Track ``n`` scenes of the variation set of ``seed`` from scratch; one answer per
    valid detection."""
    draw = render if renderer == "loadcam" else render_mujoco
    out: list[Answer] = []
    for i, (cfg, scene, _) in enumerate(variation_scenes(seed, n)):
        image, truth = draw(scene, cfg)
        a = answer(cfg, scene, image, truth, i)
        if a is not None:
            out.append(a)
        if (i + 1) % 250 == 0:
            print(f"calibrate: seed {seed}: {i + 1}/{n} scenes", file=sys.stderr, flush=True)
    return out


def answer(
    cfg: Config, scene: Scene, image: np.ndarray, truth: dict[str, Any], i: int
) -> Answer | None:
    """One scene tracked from scratch: its answer, or None without a valid detection."""
    tracker = Tracker(cfg)
    msg = tracker.process(Frame(image, i, 0, attitude=scene.attitude, gimbal_rad=scene.gimbal_rad))
    result = tracker.last_result
    if not msg.valid or result is None:
        return None
    return result.score, result.cut, detection_right(msg, scene, truth), result.confidence


def isotonic(scores: Iterable[float], right: Iterable[bool]) -> list[tuple[float, float, int]]:
    """Pool adjacent violators on right-or-wrong sorted by score, then blocks pooled until
    each holds ``MIN_BLOCK`` points: [(mean score, share right, n)] ascending."""
    pairs = sorted(zip(scores, right))
    blocks: list[list[float]] = []  # [sum score, sum right, n]
    for s, r in pairs:
        blocks.append([s, float(r), 1.0])
        while len(blocks) > 1 and (
            blocks[-2][1] / blocks[-2][2] >= blocks[-1][1] / blocks[-1][2]
            or blocks[-2][2] < MIN_BLOCK
        ):
            b = blocks.pop()
            blocks[-1] = [blocks[-1][0] + b[0], blocks[-1][1] + b[1], blocks[-1][2] + b[2]]
    if len(blocks) > 1 and blocks[-1][2] < MIN_BLOCK:
        b = blocks.pop()
        blocks[-1] = [blocks[-1][0] + b[0], blocks[-1][1] + b[1], blocks[-1][2] + b[2]]
    return [(s / n, r / n, int(n)) for s, r, n in blocks]


def table(blocks: list[tuple[float, float, int]]) -> tuple[tuple[float, float], ...]:
    """The map's points: each block's mean score and (right + 0.5) / (n + 1), made
    non-decreasing (the smoothing can break the order of two small blocks)."""
    points: list[tuple[float, float]] = []
    best = 0.0
    for s, share, n in blocks:
        p = (share * n + 0.5) / (n + 1)
        best = max(best, p)
        points.append((round(s, 4), round(best, 4)))
    return tuple(points) if points else ((0.0, 0.5), (1.0, 0.5))


def report(label: str, data: list[Answer]) -> None:
    pairs = [(c, r) for _, _, r, c in data]
    wrong = sum(not r for _, _, r, _ in data)
    print(f"{label}: {len(data)} detections, {wrong} wrong")
    for row in reliability(pairs):
        if row["n"]:
            print(
                f"  confidence ({row['bin'][0]}, {row['bin'][1]}]: n={row['n']} "
                f"mean {row['mean_confidence']} observed {row['precision']}"
            )
    ece = expected_calibration_error(pairs)
    raw = expected_calibration_error([(s, r) for s, _, r, _ in data])
    print(f"  expected calibration error (10 bins): {ece}; the raw score as a probability: {raw}")
    lows = sorted(c for _, _, r, c in data if not r)
    print(f"  confidences of the wrong detections: {[round(c, 3) for c in lows]}")
    for edge in (0.9, 0.95, 0.99):
        right_below = sum(c < edge for _, _, r, c in data if r)
        print(
            f"  below {edge}: {sum(c < edge for c in lows)} of {len(lows)} wrong, "
            f"{right_below} of {len(data) - len(lows)} right"
        )


def _points(points: tuple[tuple[float, float], ...]) -> str:
    return "(\n" + "".join(f"    ({x!r}, {p!r}),\n" for x, p in points) + ")"


def write(fit: dict[str, Any], whole: tuple[Any, ...], cut: tuple[Any, ...]) -> None:
    """Rewrite the generated part of :mod:`loadcam.detect.confidence` (formatted as ruff
    would)."""
    text = MODULE.read_text()
    start = text.index("# BEGIN GENERATED")
    end = text.index("# END GENERATED")
    info = "".join(f"    {json.dumps(k)}: {json.dumps(v)},\n" for k, v in fit.items())
    body = (
        "# BEGIN GENERATED by `python -m loadcam.tools.calibrate_confidence --write`; do not edit.\n"
        f"FIT = {{\n{info}}}\n"
        "# (mean raw score of an isotonic block, probability right), raw score ascending\n"
        f"WHOLE: tuple[tuple[float, float], ...] = {_points(whole)}\n"
        f"CUT: tuple[tuple[float, float], ...] = {_points(cut)}\n"
    )
    MODULE.write_text(text[:start] + body + text[end:])
    print(f"calibrate: wrote {MODULE}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=list(TUNING_SEEDS))
    ap.add_argument("--scenes", type=int, default=1000, help="scenes per seed")
    ap.add_argument("--write", action="store_true", help="rewrite the tables in the code")
    ap.add_argument("--evaluate", type=int, nargs="+", metavar="SEED", help="no fit: report")
    ap.add_argument("--renderer", choices=("loadcam", "mujoco"), default="loadcam")
    args = ap.parse_args(argv)
    if args.evaluate:
        for seed in args.evaluate:
            report(f"{args.renderer} seed {seed}", answers(seed, args.scenes, args.renderer))
        return 0
    if args.renderer != "loadcam":
        ap.error("fit on loadcam's renderer only (--evaluate for MuJoCo)")
    data: list[Answer] = []
    for seed in args.seeds:
        data += answers(seed, args.scenes)
    fit(data, list(args.seeds), args.scenes * len(args.seeds), args.write)
    return 0


def fit(data: list[Answer], seeds: list[int], scenes: int, write_tables: bool) -> None:
    """Fit, print and (``write_tables``) write the tables from the answers of ``scenes``
    scenes of ``seeds``."""
    fits = {}
    for name, is_cut in (("whole", False), ("cut", True)):
        part = [(s, r) for s, c, r, _ in data if c == is_cut]
        blocks = isotonic([s for s, _ in part], [r for _, r in part])
        fits[name] = table(blocks)
        print(f"calibrate: {name} candidates: {len(part)}, {sum(not r for _, r in part)} wrong")
        for (s, share, n), (_, p) in zip(blocks, fits[name]):
            print(f"  block mean score {s:.3f}: n={n} right {share:.3f} -> {p}")
    info = {
        "renderer": "loadcam",
        "seeds": seeds,
        "scenes": scenes,
        "detections": len(data),
        "wrong": sum(not r for _, _, r, _ in data),
    }
    if write_tables:
        write(info, fits["whole"], fits["cut"])
    # the fitted map on the fitted scenes (in-sample)
    refit = [
        (s, c, r, confidence.through(fits["cut"] if c else fits["whole"], s)) for s, c, r, _ in data
    ]
    report("fitted scenes (in-sample)", refit)


if __name__ == "__main__":
    raise SystemExit(main())
