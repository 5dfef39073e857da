"""``loadcam bench accuracy``: swing-angle accuracy, detection recall and false detections
on random rendered scenes and on the recordings in ``recorded_frames/``.

Scenes: :func:`loadcam.render.random_scene` with swing up to 35°, roll and pitch up to ±25°,
any yaw, each gimbal mode in turn (level, servo, fixed), sensor noise and distractors on,
rendered through the calibrated pinhole camera; the dark ground patches are sized here
against the load's apparent size seen from the camera (:func:`load_equivalent_disc_m`). Each frame is tracked from scratch (no
prediction). The swing error is the angle between the estimated and the true cable
direction, on frames with the whole load in view; it is computed for the pinhole model and
for the thesis' ``fov_linear`` model (K = FOV / diagonal px, with the FOV of the same lens).
Recall: share of frames with >= 70 % of the load in view that give a valid estimate. False
detections: share of frames without the load (moved out of view) that give one.
Targets: pinhole median <= 0.2°, p95 <= 0.6°; recall >= 99 %; false detections <= 0.5 %.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from loadcam.capture.files import FolderSource
from loadcam.config import Config, load_config
from loadcam.geometry import load_from_swing
from loadcam.render import Scene, random_patches, random_scene, render
from loadcam.schema import Load
from loadcam.timing import now_ns
from loadcam.track.pipeline import Tracker
from loadcam.types import Frame

MODES = ("level", "servo", "fixed")
RECORDINGS = Path(__file__).resolve().parents[2] / "recorded_frames"


def cable_angle_deg(a: Any, b: Any) -> float:
    """Angle between two load vectors, degrees."""
    va, vb = np.asarray(a, float), np.asarray(b, float)
    c = float(va @ vb / (np.linalg.norm(va) * np.linalg.norm(vb)))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def fov_linear_twin(cfg: Config) -> Config:
    """The thesis' linear model of the same lens: its diagonal FOV from the pinhole K."""
    w, h = cfg.camera.image_size
    fx = cfg.camera.camera_matrix[0][0]
    fov = 2.0 * math.degrees(math.atan(0.5 * math.hypot(w, h) / fx))
    cam = dataclasses.replace(cfg.camera, model="fov_linear", diagonal_fov_deg=fov)
    return dataclasses.replace(cfg, camera=cam)


def _stats(errors: list[float]) -> dict[str, Any]:
    if not errors:
        return {"n": 0, "median_deg": None, "p95_deg": None, "max_deg": None}
    e = np.asarray(errors)
    return {
        "n": len(errors),
        "median_deg": round(float(np.median(e)), 4),
        "p95_deg": round(float(np.percentile(e, 95)), 4),
        "max_deg": round(float(e.max()), 4),
    }


class Tally:
    def __init__(self) -> None:
        self.err: dict[str, list[float]] = {"pinhole": [], "fov_linear": []}
        self.partial: list[float] = []  # pinhole, 70-99.9 % of the load in view
        self.in_view = self.recalled = 0
        self.empty = self.false = 0
        self.misses: dict[str, int] = {}

    def summary(self) -> dict[str, Any]:
        return {
            "swing_error_pinhole": _stats(self.err["pinhole"]),
            "swing_error_fov_linear": _stats(self.err["fov_linear"]),
            "swing_error_pinhole_partly_in_view": _stats(self.partial),
            "recall": round(self.recalled / self.in_view, 5) if self.in_view else None,
            "frames_70pct_in_view": self.in_view,
            "false_detection_rate": round(self.false / self.empty, 5) if self.empty else None,
            "frames_without_load": self.empty,
            "misses_in_view": dict(sorted(self.misses.items())),
        }


def _score(tally: Tally, msg: Load, truth: dict[str, Any], load_true: Any, model: str) -> None:
    frac = float(truth.get("visible_fraction", 1.0 if truth.get("visible") else 0.0))
    if model == "pinhole":
        if frac >= 0.7:
            tally.in_view += 1
            tally.recalled += bool(msg.valid)
            if not msg.valid:
                reason = msg.reason or "?"
                tally.misses[reason] = tally.misses.get(reason, 0) + 1
        elif frac == 0.0:
            tally.empty += 1
            tally.false += bool(msg.valid)
    if frac >= 0.999 and msg.valid:
        tally.err[model].append(cable_angle_deg(msg.load_ned_m, load_true))
    elif frac >= 0.7 and msg.valid and model == "pinhole":
        tally.partial.append(cable_angle_deg(msg.load_ned_m, load_true))


def load_equivalent_disc_m(cfg: Config, height_m: float) -> float:
    """Diameter of a ground disc ``height_m`` below the attachment point that looks as big
    as the load hanging straight down, both seen from the camera."""
    cam_up = -cfg.mount.camera_from_attachment_m[2]
    return cfg.load.diameter_m * (height_m + cam_up) / (cfg.load.cable_length_m + cam_up)


def bench_scene(rng: np.random.Generator, i: int) -> tuple[Config, Scene]:
    """Scene ``i`` of the benchmark: gimbal mode by turn; dark ground patches of 0.7-1.5x
    the load's apparent area but not round, or round and 4.5-8x its area; one scene in ten
    with the load moved out of view (swing 80°)."""
    base = Config()
    cfg = dataclasses.replace(base, mount=dataclasses.replace(base.mount, gimbal=MODES[i % 3]))
    scene = random_scene(
        rng, cfg, swing_max_deg=35.0, attitude_max_deg=25.0, noise=True, distractors=True
    )
    height = scene.height_above_ground_m
    patches = random_patches(
        rng,
        scene.vehicle_ne_m,
        0.5 * height,
        int(rng.integers(0, 4)),
        load_equivalent_disc_m(cfg, height),
    )
    scene = dataclasses.replace(scene, patches=patches)
    if i % 10 == 9:
        away = load_from_swing((math.radians(80.0), 0.0), cfg.load.cable_length_m)
        scene = dataclasses.replace(scene, load_ned_m=away)
    return cfg, scene


def synthetic(n: int) -> dict[str, Any]:
    tally = Tally()
    rng = np.random.default_rng(2017)
    t_report = now_ns()
    for i in range(n):
        cfg, scene = bench_scene(rng, i)
        image, truth = render(scene, cfg)
        frame = Frame(image, i, 0, attitude=scene.attitude, gimbal_rad=scene.gimbal_rad)
        for model, c in (("pinhole", cfg), ("fov_linear", fov_linear_twin(cfg))):
            msg = Tracker(c).process(frame)
            _score(tally, msg, truth, scene.load_ned_m, model)
        if now_ns() - t_report > 1_000_000_000:
            t_report = now_ns()
            print(f"accuracy: {i + 1}/{n} scenes", file=sys.stderr, flush=True)
    return tally.summary()


def recordings(root: Path = RECORDINGS) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for folder in (
        sorted(p for p in root.iterdir() if (p / "meta.jsonl").is_file()) if root.is_dir() else []
    ):
        print(f"accuracy: replaying {folder.name} ...", file=sys.stderr, flush=True)
        tally = Tally()
        source = FolderSource(folder, on_error=None)
        cfg = load_config(source.config_path) if source.config_path else Config()
        trackers = {"pinhole": Tracker(cfg)}
        if cfg.camera.model == "pinhole":
            trackers["fov_linear"] = Tracker(fov_linear_twin(cfg))
        with source:
            for frame in source:
                truth = frame.truth or {}
                for model, tracker in trackers.items():
                    msg = tracker.process(frame)
                    if truth.get("load_ned_m") is not None:
                        _score(tally, msg, truth, truth["load_ned_m"], model)
        out[folder.name] = tally.summary()
    return out


def run(quick: bool = False) -> dict[str, Any]:
    n = 150 if quick else 1200
    print(
        f"accuracy: {n} random scenes (swing <= 35°, attitude <= 25°, all gimbal modes, noise on)",
        file=sys.stderr,
        flush=True,
    )
    result: dict[str, Any] = {"synthetic": synthetic(n), "recordings": recordings()}
    s = result["synthetic"]
    p, f = s["swing_error_pinhole"], s["swing_error_fov_linear"]
    q = s["swing_error_pinhole_partly_in_view"]
    print(
        f"accuracy: synthetic: swing error pinhole median {p['median_deg']}° p95 {p['p95_deg']}° "
        f"(targets 0.2°, 0.6°; n={p['n']}); fov_linear median {f['median_deg']}° p95 {f['p95_deg']}°; "
        f"pinhole with 70-99.9 % in view median {q['median_deg']}° p95 {q['p95_deg']}° (n={q['n']}); "
        f"recall {s['recall']} (target 0.99, n={s['frames_70pct_in_view']}); false detections "
        f"{s['false_detection_rate']} (target 0.005, n={s['frames_without_load']})",
        flush=True,
    )
    for name, r in result["recordings"].items():
        p = r["swing_error_pinhole"]
        print(
            f"accuracy: {name}: swing error median {p['median_deg']}° p95 {p['p95_deg']}° (n={p['n']}), "
            f"recall {r['recall']}, false detections {r['false_detection_rate']}",
            flush=True,
        )
    s["targets_met"] = {
        "median": p_ok(s["swing_error_pinhole"]["median_deg"], 0.2),
        "p95": p_ok(s["swing_error_pinhole"]["p95_deg"], 0.6),
        "recall": s["recall"] is not None and s["recall"] >= 0.99,
        "false_detections": s["false_detection_rate"] is not None
        and s["false_detection_rate"] <= 0.005,
    }
    return result


def p_ok(value: float | None, target: float) -> bool:
    return value is not None and value <= target
