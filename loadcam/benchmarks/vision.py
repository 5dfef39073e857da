"""``loadcam bench vision``: detection speed on one core, as ratios against a plain six-step
baseline (:func:`loadcam.detect.detect_baseline`) timed in the same run on the same frames.

For 640x480 and 1280x720 rendered frames (random scenes, noise on, load in view): the median
time per call of the baseline, full-frame :func:`detect` (all gates), ROI-tracking
:func:`detect` (a prediction 3 px off the truth), :func:`load_from_pixel`, and the whole
:meth:`Tracker.process` while tracking. The variants run round-robin on each frame so
machine noise hits them alike. Targets (issue 10): full-frame <= baseline (ratio <= 1, with
the default V-only thresholds and with an HSV range: the same scenes with a red load and
its hue window, ``HSV_LOAD``), ROI tracking <= 200 µs median at 640x480 (``ROI_TARGET_US``;
at other sizes the ROI's speedup over the baseline is given).
The figures are also given for clean frames (only the load to score) and cluttered ones (a
blob in the load's colour of at least a quarter of its size besides the load, or merged
with it: :func:`cluttered`), each against the baseline on the same frames. The full-frame
target is met only when it holds on every frame, on the clean ones and on the cluttered ones
(:func:`full_frame_verdict`): the median of all frames alone can sit on the boundary
between the two groups and pass or fail by where it falls.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from loadcam.benchmarks.accuracy import LOAD_COLOURS, colour_thresholds
from loadcam.config import Config
from loadcam.detect import Hint, detect, detect_baseline, open_mask, threshold
from loadcam.geometry import Rig, camera_from_config, expected_radius_px, load_from_pixel
from loadcam.render import random_scene, render, whole_in_view
from loadcam.track.pipeline import Tracker
from loadcam.types import Frame

SIZES = ((640, 480), (1280, 720))
# The variant with an HSV range: the same scenes with a red load and the thresholds a user
# sets for it (a hue window across the wrap, saturation and value floors), so both the
# baseline and detect() convert to HSV and OR two ranges. (The default black load's range
# is V alone, which detect() thresholds on B, G, R without the conversion.)
HSV_LOAD = "red"
# Issue 10's ROI target, at 640x480 on one core: the median ROI-tracking detect() call.
ROI_TARGET_US = {(640, 480): 200.0}
# The frame groups the full-frame target is also checked on, each alone (``cluttered``).
KINDS = ("clean", "cluttered")


def config_for(width: int, height: int) -> Config:
    """The default camera scaled to another resolution (same horizontal field of view). The
    bench's scenes draw no cable, and the config says so (``load.cable_visible``: else the
    tracker looks for a cord that is not there and loses loads while acquiring)."""
    cfg = Config()
    cfg = dataclasses.replace(cfg, load=dataclasses.replace(cfg.load, cable_visible=False))
    k = cfg.camera.camera_matrix
    s = width / cfg.camera.image_size[0]
    fx = k[0][0] * s
    matrix = [[fx, 0.0, (width - 1) / 2], [0.0, fx, (height - 1) / 2], [0.0, 0.0, 1.0]]
    cam = dataclasses.replace(cfg.camera, image_size=[width, height], camera_matrix=matrix)
    return dataclasses.replace(cfg, camera=cam)


def _frames(cfg: Config, n: int, seed: int) -> list[tuple[np.ndarray, dict[str, Any], Any]]:
    rng = np.random.default_rng(seed)
    out: list[tuple[np.ndarray, dict[str, Any], Any]] = []
    while len(out) < n:
        scene = random_scene(rng, cfg, swing_max_deg=30.0, attitude_max_deg=15.0)
        image, truth = render(scene, cfg)
        if whole_in_view(truth):
            out.append((image, truth, scene))
    return out


def coloured(scene: Any, cfg: Config) -> np.ndarray:
    """The scene rendered again with the HSV variant's load (``HSV_LOAD``)."""
    return render(dataclasses.replace(scene, load_bgr=LOAD_COLOURS[HSV_LOAD]), cfg)[0]


def cluttered(image: np.ndarray, params: Any, radius: float, pixel: tuple[float, float]) -> bool:
    """True when the frame holds a blob in the load's colour, other than the load, that the
    detector must score: at least a quarter of the load's expected area (the smallest blob
    ``detect`` scores with the default ``size_gate``), e.g. a dark patch of the load's size;
    or when the load's own blob is merged with one (over 1.3 x the load's expected area)."""
    mask = open_mask(threshold(image, params), params)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    expected = math.pi * radius * radius
    for c in contours:
        area = cv2.contourArea(c) + 0.5 * len(c) + 1
        if area < 0.25 * expected:
            continue
        inside = cv2.pointPolygonTest(c, (float(pixel[0]), float(pixel[1])), False) >= 0
        if not inside or area > 1.3 * expected:
            return True
    return False


def _summary(times: dict[str, list[float]]) -> dict[str, Any]:
    """Median, 90th percentile and mean per variant (µs) and the ratios to the baseline."""
    med = {k: statistics.median(v) for k, v in times.items()}
    base = med["baseline"]
    return {
        "calls_per_variant": len(times["baseline"]),
        "median_us": {k: round(v, 1) for k, v in med.items()},
        # the median hides the cluttered frames (dark distractors of the load's size cost
        # the scoring and the tail cut): the 90th percentile and the mean too
        "p90_us": {k: round(float(np.percentile(v, 90)), 1) for k, v in times.items()},
        "mean_us": {k: round(statistics.fmean(v), 1) for k, v in times.items()},
        "ratio_full_vs_baseline": round(med["detect_full"] / base, 3),
        "ratio_full_hsv_vs_baseline_hsv": round(med["detect_full_hsv"] / med["baseline_hsv"], 3),
        "ratio_mean_full_vs_baseline": round(
            statistics.fmean(times["detect_full"]) / statistics.fmean(times["baseline"]), 3
        ),
        "speedup_roi_vs_baseline": round(base / med["detect_roi"], 2),
    }


def _time(fn: Callable[..., object], *args: Any) -> float:
    t0 = time.perf_counter_ns()
    fn(*args)
    return (time.perf_counter_ns() - t0) / 1e3  # µs


def bench_size(width: int, height: int, quick: bool) -> dict[str, Any]:
    cfg = config_for(width, height)
    rig = Rig.from_config(cfg, camera_from_config(cfg.camera))
    frames = _frames(cfg, 8 if quick else 24, seed=width)
    reps = 5 if quick else 25
    times: dict[str, list[float]] = {
        k: []
        for k in (
            "baseline",
            "detect_full",
            "detect_roi",
            "geometry",
            "tracker",
            "baseline_hsv",
            "detect_full_hsv",
        )
    }
    params = cfg.detect
    lo, hi = colour_thresholds(HSV_LOAD)
    params_hsv = dataclasses.replace(params, hsv_lo=lo, hsv_hi=hi)
    found = dict.fromkeys(
        ("baseline", "detect_full", "detect_roi", "baseline_hsv", "detect_full_hsv"), 0
    )
    kinds: list[str] = []  # per call: "clean" or "cluttered" (see ``cluttered``)
    for image, truth, scene in frames:
        gimbal = scene.gimbal_rad
        radius = expected_radius_px(rig, scene.attitude, gimbal, scene.load_ned_m)
        u, v = truth["pixel"]
        kind = "cluttered" if cluttered(image, params, radius, (u, v)) else "clean"
        full_hint = Hint(None, radius)
        roi_hint = Hint((u + 3.0, v - 3.0), radius)
        image_hsv = coloured(scene, cfg)
        tracker = Tracker(cfg)
        frame = Frame(image, 0, 0, attitude=scene.attitude, gimbal_rad=gimbal)
        tracker.process(frame)  # acquire, so the timed calls track
        found["baseline"] += detect_baseline(image, params) is not None
        found["detect_full"] += detect(image, params, full_hint).found
        found["detect_roi"] += detect(image, params, roi_hint).roi is not None
        found["baseline_hsv"] += detect_baseline(image_hsv, params_hsv) is not None
        found["detect_full_hsv"] += detect(image_hsv, params_hsv, full_hint).found
        for seq in range(1, reps + 1):
            kinds.append(kind)
            times["baseline"].append(_time(detect_baseline, image, params))
            times["detect_full"].append(_time(detect, image, params, full_hint))
            times["detect_roi"].append(_time(detect, image, params, roi_hint))
            times["geometry"].append(_time(load_from_pixel, (u, v), rig, scene.attitude, gimbal))
            f = dataclasses.replace(frame, seq=seq, t_capture_ns=seq * 33_333_333)
            times["tracker"].append(_time(tracker.process, f))
            times["baseline_hsv"].append(_time(detect_baseline, image_hsv, params_hsv))
            times["detect_full_hsv"].append(_time(detect, image_hsv, params_hsv, full_hint))
    out: dict[str, Any] = {"frames": len(frames), "found": found}
    out.update(_summary(times))
    med = out["median_us"]
    target = ROI_TARGET_US.get((width, height))
    out["roi_target_us"] = target
    out["ok_roi"] = None if target is None else med["detect_roi"] <= target
    # Clean frames (only the load to score) and cluttered ones (dark distractors of the
    # load's size), each against the baseline timed on the same frames.
    for kind in KINDS:
        sel = [i for i, k in enumerate(kinds) if k == kind]
        out[kind] = {"frames": len(sel) // reps}
        if sel:
            out[kind].update(_summary({k: [v[i] for i in sel] for k, v in times.items()}))
    out.update(full_frame_verdict(out))
    return out


def full_frame_verdict(result: dict[str, Any]) -> dict[str, Any]:
    """Whether full-frame ``detect`` is not slower than the baseline (median ratio <= 1) on
    all frames, with the HSV range, and on each of the clean and cluttered groups that has
    frames: ``ok_full`` only when all hold (``ok_full_by_group`` says which). The median of
    all frames alone passed by where it fell: bench vision's frames were 11 clean ones at
    x0.5 of the baseline and 13 cluttered ones at x2.7, and two runs on an idle machine gave
    x0.87 and x1.09 (session 5)."""
    groups = {
        "all": result["ratio_full_vs_baseline"],
        "hsv": result["ratio_full_hsv_vs_baseline_hsv"],
    }
    for kind in KINDS:
        if result.get(kind, {}).get("frames"):
            groups[kind] = result[kind]["ratio_full_vs_baseline"]
    ok = {name: ratio <= 1.0 for name, ratio in groups.items()}
    return {"ok_full": all(ok.values()), "ok_full_by_group": ok}


def run(quick: bool = False) -> dict[str, Any]:
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        out: dict[str, Any] = {"threads": 1}
        for width, height in SIZES:
            print(
                f"vision: {width}x{height}: rendering and timing ...", file=sys.stderr, flush=True
            )
            r = bench_size(width, height, quick)
            m = r["median_us"]
            roi_target = (
                f"target <= {r['roi_target_us']:.0f} µs: {'met' if r['ok_roi'] else 'not met'}; "
                if r["roi_target_us"] is not None
                else ""
            )
            failed = [g for g, ok in r["ok_full_by_group"].items() if not ok]
            verdict = "met" if r["ok_full"] else f"not met: {', '.join(failed)}"
            print(
                f"vision: {width}x{height}: baseline {m['baseline']:.0f} µs, full {m['detect_full']:.0f} µs "
                f"(x{r['ratio_full_vs_baseline']:.2f} of baseline; target <= 1 here, with an HSV "
                f"range and on the clean and the cluttered frames each: {verdict}), "
                f"ROI {m['detect_roi']:.0f} µs "
                f"({roi_target}{r['speedup_roi_vs_baseline']:.1f}x faster than the baseline), "
                f"geometry {m['geometry']:.1f} µs, "
                f"tracker {m['tracker']:.0f} µs per frame; with an HSV range ({HSV_LOAD} load): baseline "
                f"{m['baseline_hsv']:.0f} µs, full {m['detect_full_hsv']:.0f} µs "
                f"(x{r['ratio_full_hsv_vs_baseline_hsv']:.2f}); p90 baseline "
                f"{r['p90_us']['baseline']:.0f} / full {r['p90_us']['detect_full']:.0f} / ROI "
                f"{r['p90_us']['detect_roi']:.0f} µs, mean {r['mean_us']['baseline']:.0f} / "
                f"{r['mean_us']['detect_full']:.0f} / {r['mean_us']['detect_roi']:.0f} µs",
                flush=True,
            )
            for kind in KINDS:
                k = r[kind]
                if not k["frames"]:
                    continue
                km = k["median_us"]
                print(
                    f"vision: {width}x{height}: {kind} frames ({k['frames']}): median baseline "
                    f"{km['baseline']:.0f} µs, full {km['detect_full']:.0f} µs "
                    f"(x{k['ratio_full_vs_baseline']:.2f}; mean x{k['ratio_mean_full_vs_baseline']:.2f}), "
                    f"ROI {km['detect_roi']:.0f} µs ({k['speedup_roi_vs_baseline']:.1f}x faster); "
                    f"p90 full {k['p90_us']['detect_full']:.0f} / ROI {k['p90_us']['detect_roi']:.0f} µs",
                    flush=True,
                )
            out[f"{width}x{height}"] = r
        return out
    finally:
        cv2.setNumThreads(threads)
