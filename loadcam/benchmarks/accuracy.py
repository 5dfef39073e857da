"""``loadcam bench accuracy``: swing-angle accuracy, detection recall and false detections
on random rendered scenes and on the recordings in ``recorded_frames/``.

**Two renderers** (issue 10): the variation set (:func:`variation_scene`, every variation
on: cord colour and width from a camera beside the attachment point, specular highlight,
landing-gear legs hiding the load, load colour black / red (hue wrap) / orange / yellow /
blue / white on a dark ground, exposure, white balance and vignetting, lens distortion,
flat look-alikes of the load's colour and size: dark ellipses for a black load, lids and
sheets for the others) is rendered by loadcam's own renderer and by MuJoCo (:mod:`loadcam.render.mjrender`), and every
figure is reported for both side by side, with the recall of each variation. The
detector's defaults were chosen on loadcam's renderer and drawn test scenes; MuJoCo's
figures are held out (nothing was tuned on them).

Scenes: :func:`loadcam.render.random_scene` with swing up to 35°, roll and pitch up to ±25°,
any yaw, each gimbal mode in turn (level, servo, fixed), sensor noise and distractors on,
rendered through the calibrated pinhole camera; the dark ground patches are sized here
against the load's apparent size seen from the camera (:func:`load_equivalent_disc_m`). Each frame is tracked from scratch (no
prediction). The swing error is the angle between the estimated and the true cable
direction, on frames with the whole load in view but for its cord
(:func:`loadcam.render.whole_in_view`); it is computed for the pinhole model and for the
thesis' ``fov_linear`` model (K = FOV / diagonal px, with the FOV of the same lens).
Recall: share of frames with >= 70 % of the load in view (the truth's
``visible_fraction``: in the image and not hidden by a leg, an object or its own cord) that
give a valid estimate of the load itself: its direction within ``RIGHT_DEG`` of the truth (a
look-alike taken instead is a miss, counted as ``wrong_target``). False detections: share of frames with none of it in view (moved
out of view, or hidden) that give one.
Targets: pinhole median <= 0.2°, p95 <= 0.6°; recall >= 99 %; false detections <= 0.5 %.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from loadcam.benchmarks import recordings_root
from loadcam.capture.files import FolderSource
from loadcam.config import Config, load_config
from loadcam.geometry import load_from_swing
from loadcam.render import Scene, random_patches, random_scene, render, whole_in_view
from loadcam.render.scene import flat_ellipses, flat_lookalikes
from loadcam.schema import Load
from loadcam.timing import now_ns
from loadcam.track.pipeline import Tracker
from loadcam.types import Frame

MODES = ("level", "servo", "fixed")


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


def _px_stats(errors: list[float]) -> dict[str, Any]:
    """Median and 95th percentile (px) of centre errors, and their count."""
    if not errors:
        return {"n": 0, "median_px": None, "p95_px": None}
    e = np.asarray(errors)
    return {
        "n": len(e),
        "median_px": round(float(np.median(e)), 3),
        "p95_px": round(float(np.percentile(e, 95)), 3),
    }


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


# A detection is right when its load direction is within this of the truth (the load, not
# a distractor: 1 deg is about a third of the load's radius at 1 m).
RIGHT_DEG = 1.0
# The miss reason of a valid detection of something else while the load is in view.
WRONG_TARGET = "wrong_target"


def _score(tally: Tally, msg: Load, truth: dict[str, Any], load_true: Any, model: str) -> None:
    frac = float(truth.get("visible_fraction", 1.0 if truth.get("visible") else 0.0))
    if model == "pinhole":
        if frac >= 0.7:
            # recalled: found, and the load itself (a look-alike taken instead is a miss)
            tally.in_view += 1
            right = msg.valid and cable_angle_deg(msg.load_ned_m, load_true) <= RIGHT_DEG
            tally.recalled += right
            if not right:
                reason = (msg.reason or "?") if not msg.valid else WRONG_TARGET
                tally.misses[reason] = tally.misses.get(reason, 0) + 1
        elif frac == 0.0:
            tally.empty += 1
            tally.false += bool(msg.valid)
    if whole_in_view(truth) and msg.valid:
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


# Load colours (B, G, R) and the thresholds a user would set for them (hue +-12 around
# the colour's, saturation and value floors that hold over the exposure range).
LOAD_COLOURS: dict[str, tuple[int, int, int]] = {
    "black": (28, 26, 24),
    "red": (40, 22, 190),
    "orange": (20, 110, 235),
    "yellow": (25, 200, 225),
    "blue": (190, 90, 25),
    "white": (232, 232, 228),
}
CORDS = {"light": (225, 222, 215), "dark": (35, 35, 38)}  # R, G, B
DISTORTIONS = {
    "none": [0.0] * 5,
    "wide": [-0.3, 0.08, 0.0, 0.0, 0.0],
    "pincushion": [0.12] + [0.0] * 4,
}
VARIATIONS = ("cord", "highlight", "occlusion", "load", "exposure", "distortion")


def colour_thresholds(name: str) -> tuple[list[int], list[int]]:
    """HSV bounds for a load colour (OpenCV H 0..179; red wraps, lo H > hi H)."""
    if name == "black":
        return [0, 0, 0], [179, 255, 70]
    if name == "white":
        # A white-balance cast of +-15 % on B and R alone gives a white load a saturation of
        # up to 1 - 0.85 / 1.15 = 0.26 (66 of 255); 90 leaves room for shading and JPEG.
        # (Chosen on seeds 7-9; V >= 100 keeps more of a shaded side at exposure 0.6 but lets
        # a grey ground in at exposure 1.5.)
        return [0, 0, 120], [179, 90, 255]
    b, g, r = LOAD_COLOURS[name]
    hsv = cv2.cvtColor(np.array([[[b, g, r]]], np.uint8), cv2.COLOR_BGR2HSV)[0, 0]
    h = int(hsv[0])
    return [(h - 12) % 180, 120, 45], [(h + 12) % 180, 255, 255]


def _bgr_of_hue(hue: int) -> tuple[int, int, int]:
    b, g, r = cv2.cvtColor(np.array([[[hue, 200, 210]]], np.uint8), cv2.COLOR_HSV2BGR)[0, 0]
    return int(b), int(g), int(r)


def variation_scene(
    rng: np.random.Generator,
    i: int,
    flat_rng: np.random.Generator | None = None,
    lookalike_rng: np.random.Generator | None = None,
) -> tuple[Config, Scene, dict[str, str]]:
    """Scene ``i`` of the variation set: the benchmark scene (gimbal mode by turn, attitude
    <= 25 deg, swing <= 35 deg, dark patches, one in ten out of view) with every variation
    drawn at random: the camera 2-6 cm beside the attachment point and the cord (2-8 mm,
    light or dark) from it to the load; a glossy or matte load; legs (half the scenes);
    the load's colour and its thresholds (white on a dark ground); exposure 0.6-1.5 with a
    white-balance cast and vignetting; no, wide (k1 -0.3) or pincushion lens. With
    ``flat_rng`` (a second stream, so the scenes drawn from ``rng`` stay the same), black
    loads also get 0-2 flat dark ellipses of their apparent size (:func:`flat_ellipses`);
    with ``lookalike_rng`` (a third stream) the other loads get 0-2 flat lids and sheets of
    their own colour and size (:func:`flat_lookalikes`). Returns the config, the scene and
    the variation values (for per-variation recall)."""
    cfg, scene = bench_scene(rng, i)
    n_flat = int(flat_rng.integers(0, 3)) if flat_rng is not None else 0
    load = str(rng.choice(list(LOAD_COLOURS)))
    cord = str(rng.choice(list(CORDS)))
    lens = str(rng.choice(list(DISTORTIONS)))
    glossy = bool(rng.uniform() < 0.6)
    legs = bool(rng.uniform() < 0.5)
    gain = float(rng.uniform(0.6, 1.5))
    ang = float(rng.uniform(-math.pi, math.pi))
    off = float(rng.uniform(0.02, 0.06))
    lo, hi = colour_thresholds(load)
    cfg = dataclasses.replace(
        cfg,
        mount=dataclasses.replace(
            cfg.mount,
            camera_from_attachment_m=[
                off * math.cos(ang),
                off * math.sin(ang),
                -float(rng.uniform(0.01, 0.05)),
            ],
        ),
        camera=dataclasses.replace(cfg.camera, dist_coeffs=list(DISTORTIONS[lens])),
        detect=dataclasses.replace(cfg.detect, hsv_lo=lo, hsv_hi=hi),
    )
    patches = scene.patches if load == "black" else ()
    if load == "black" and n_flat and flat_rng is not None:
        height = scene.height_above_ground_m
        patches = patches + flat_ellipses(
            flat_rng, scene.vehicle_ne_m, 0.5 * height, n_flat, load_equivalent_disc_m(cfg, height)
        )
    n_alike = int(lookalike_rng.integers(0, 3)) if lookalike_rng is not None else 0
    if load != "black" and n_alike and lookalike_rng is not None:
        height = scene.height_above_ground_m
        patches = patches + flat_lookalikes(
            lookalike_rng,
            scene.vehicle_ne_m,
            0.5 * height,
            n_alike,
            load_equivalent_disc_m(cfg, height),
            LOAD_COLOURS[load],
        )
    objects = scene.objects
    if load not in ("black", "white"):
        # A ball of the load's own colour and size on the ground cannot be told from the
        # load in one frame; the coloured distractors keep 60+ hue steps away from it. Flat
        # things of its colour can (no sphere's shading, no cord): the look-alikes above.
        hue = (lo[0] + 12) % 180
        objects = tuple(
            dataclasses.replace(o, bgr=_bgr_of_hue((hue + 60 + int(rng.integers(0, 60))) % 180))
            for o in objects
        )
    cord_m = float(rng.uniform(0.002, 0.008))
    # the user knows their cord: its thickness and colour are in the config
    cfg = dataclasses.replace(
        cfg,
        load=dataclasses.replace(cfg.load, cable_diameter_m=cord_m, cable_rgb=list(CORDS[cord])),
    )
    scene = dataclasses.replace(
        scene,
        patches=patches,
        objects=objects,
        cable=True,
        cable_rgb=CORDS[cord],
        cable_diameter_m=cord_m,
        load_bgr=LOAD_COLOURS[load],
        # the range: a highlight up to ~15 % of the disc
        load_gloss=float(rng.uniform(0.5, 1.2)) if glossy else 0.0,
        load_shininess=float(rng.uniform(30.0, 80.0)),
        leg_length_m=float(rng.uniform(0.15, 0.3)) if legs else 0.0,
        leg_spread_m=float(rng.uniform(0.25, 0.35)),
        leg_bgr=(150, 150, 150) if rng.uniform() < 0.5 else (60, 60, 60),
        exposure_gain=gain,
        wb_gain_bgr=(float(rng.uniform(0.85, 1.15)), 1.0, float(rng.uniform(0.85, 1.15))),
        vignette=float(rng.uniform(0.0, 0.4)),
        ground_gain=0.35 if load == "white" else 1.0,
        jpeg_quality=int(rng.integers(70, 95)),
    )
    values = {
        "cord": cord,
        "highlight": "glossy" if glossy else "matte",
        "occlusion": "legs" if legs else "none",
        "load": load,
        "exposure": "dark" if gain < 0.85 else ("bright" if gain > 1.2 else "normal"),
        "distortion": lens,
    }
    return cfg, scene, values


def detection_right(msg: Load, scene: Scene, truth: dict[str, Any]) -> bool:
    """Whether a valid detection found the load: the load is in view and the detected load
    direction is within ``RIGHT_DEG`` of the truth (the bench's reliability table and the
    confidence's fit both count right and wrong by this)."""
    return float(truth["visible_fraction"]) > 0 and (
        cable_angle_deg(msg.load_ned_m, scene.load_ned_m) <= RIGHT_DEG
    )


# the calibrated confidence is mostly above 0.9: finer bins there
CONFIDENCE_BINS = (0.0, 0.5, 0.7, 0.8, 0.9, 0.95, 0.99, 1.0)


def reliability(answers: list[tuple[float, bool]]) -> list[dict[str, Any]]:
    """The confidence's reliability table: for each bin of ``CONFIDENCE_BINS`` (lo, hi],
    the detections in it, their mean confidence (predicted precision) and the share of
    them that were right (observed precision)."""
    rows: list[dict[str, Any]] = []
    for lo, hi in itertools.pairwise(CONFIDENCE_BINS):
        inside = [(c, ok) for c, ok in answers if lo < c <= hi or c == lo == CONFIDENCE_BINS[0]]
        n = len(inside)
        rows.append(
            {
                "bin": [lo, hi],
                "n": n,
                "mean_confidence": round(sum(c for c, _ in inside) / n, 3) if n else None,
                "precision": round(sum(ok for _, ok in inside) / n, 4) if n else None,
            }
        )
    return rows


def variation_scenes(seed: int, n: int) -> Iterator[tuple[Config, Scene, dict[str, str]]]:
    """The first ``n`` scenes of the variation set of ``seed`` (:func:`variation_scene`,
    with the flat ellipses' second stream and the coloured look-alikes' third)."""
    rng = np.random.default_rng(seed)
    flat = np.random.default_rng([seed, 1])
    lookalike = np.random.default_rng([seed, 2])
    for i in range(n):
        yield variation_scene(rng, i, flat, lookalike)


def expected_calibration_error(answers: list[tuple[float, bool]], bins: int = 10) -> float | None:
    """Sum over ``bins`` equal-width confidence bins of (share of the detections in it) x
    |mean confidence - share right|; None without detections."""
    if not answers:
        return None
    conf = np.array([c for c, _ in answers], float)
    ok = np.array([r for _, r in answers], float)
    idx = np.minimum((conf * bins).astype(int), bins - 1)
    total = 0.0
    for b in range(bins):
        sel = idx == b
        if sel.any():
            total += float(sel.mean()) * abs(float(conf[sel].mean()) - float(ok[sel].mean()))
    return total


def variation_set(n: int, renderer: str, seed: int = 2026) -> dict[str, Any]:
    """Track ``n`` scenes of the variation set rendered by ``renderer`` (``loadcam`` or
    ``mujoco``), each from scratch; the figures and per-variation recall."""
    from loadcam.render.mjrender import render_mujoco

    draw = render if renderer == "loadcam" else render_mujoco
    tally = Tally()
    per: dict[str, dict[str, list[int]]] = {v: {} for v in VARIATIONS}
    # |pixel - true pixel| of the loads found right and wholly in view, per variation
    centre: dict[str, dict[str, list[float]]] = {v: {} for v in VARIATIONS}
    conf_ok: list[float] = []
    conf_false: list[float] = []
    answers: list[tuple[float, bool]] = []  # (confidence, the load's true direction)
    t_report = now_ns()
    for i, (cfg, scene, values) in enumerate(variation_scenes(seed, n)):
        image, truth = draw(scene, cfg)
        frame = Frame(image, i, 0, attitude=scene.attitude, gimbal_rad=scene.gimbal_rad)
        msg = Tracker(cfg).process(frame)
        _score(tally, msg, truth, scene.load_ned_m, "pinhole")
        frac = float(truth["visible_fraction"])
        if frac >= 0.7:
            right = msg.valid and detection_right(msg, scene, truth)
            for k, v in values.items():
                hit = per[k].setdefault(v, [0, 0])
                hit[0] += right
                hit[1] += 1
            if right and whole_in_view(truth) and msg.pixel is not None:
                off = math.dist(msg.pixel, truth["pixel"])
                for k, v in values.items():
                    centre[k].setdefault(v, []).append(off)
        if msg.valid:
            (conf_ok if frac > 0 else conf_false).append(float(msg.confidence or 0.0))
            answers.append((float(msg.confidence or 0.0), detection_right(msg, scene, truth)))
        if now_ns() - t_report > 2_000_000_000:
            t_report = now_ns()
            print(f"accuracy: {renderer}: {i + 1}/{n} scenes", file=sys.stderr, flush=True)
    out = tally.summary()
    del out["swing_error_fov_linear"]
    out["recall_by_variation"] = {
        k: {v: {"recall": round(a / b, 4), "n": b} for v, (a, b) in sorted(d.items())}
        for k, d in per.items()
    }
    out["centre_error_px_by_variation"] = {
        k: {v: _px_stats(e) for v, e in sorted(d.items())} for k, d in centre.items()
    }
    everything = [e for d in centre["cord"].values() for e in d]  # each scene once
    out["centre_error_px"] = _px_stats(everything)
    worst = min((a / b for d in per.values() for a, b in d.values() if b), default=None)
    out["worst_variation_recall"] = None if worst is None else round(worst, 4)
    out["confidence_median_true"] = round(float(np.median(conf_ok)), 3) if conf_ok else None
    out["confidence_max_false"] = round(max(conf_false), 3) if conf_false else None
    out["reliability"] = reliability(answers)
    out["seed"] = seed
    ece = expected_calibration_error(answers)
    out["confidence_ece"] = None if ece is None else round(ece, 4)
    return out


def synthetic(n: int) -> dict[str, Any]:
    tally = Tally()
    rng = np.random.default_rng(2017)
    t_report = now_ns()
    for i in range(n):
        cfg, scene = bench_scene(rng, i)
        # these scenes draw no cable (the variation set does), and the config says so
        cfg = dataclasses.replace(cfg, load=dataclasses.replace(cfg.load, cable_visible=False))
        image, truth = render(scene, cfg)
        frame = Frame(image, i, 0, attitude=scene.attitude, gimbal_rad=scene.gimbal_rad)
        for model, c in (("pinhole", cfg), ("fov_linear", fov_linear_twin(cfg))):
            msg = Tracker(c).process(frame)
            _score(tally, msg, truth, scene.load_ned_m, model)
        if now_ns() - t_report > 1_000_000_000:
            t_report = now_ns()
            print(f"accuracy: {i + 1}/{n} scenes", file=sys.stderr, flush=True)
    return tally.summary()


def recordings(root: Path | None = None) -> dict[str, Any]:
    if root is None:
        root = recordings_root()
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


def run(quick: bool = False, seed: int = 2026) -> dict[str, Any]:
    n = 150 if quick else 1200
    print(
        f"accuracy: {n} random scenes (swing <= 35°, attitude <= 25°, all gimbal modes, noise on)",
        file=sys.stderr,
        flush=True,
    )
    result: dict[str, Any] = {"synthetic": synthetic(n), "recordings": recordings()}
    result["renderers"] = renderers(100 if quick else 1000, seed)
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


TARGETS = {"recall": 0.995, "false": 0.005, "median": 0.1, "p95": 0.5, "variation": 0.98}


def renderers(n: int, seed: int = 2026) -> dict[str, Any]:
    """The variation set of ``seed`` on both renderers, side by side (MuJoCo skipped with
    its reason when it cannot render offscreen here)."""
    from loadcam.render.mjrender import unavailable_reason

    out: dict[str, Any] = {}
    for name in ("loadcam", "mujoco"):
        why = unavailable_reason() if name == "mujoco" else None
        if why is not None:
            print(f"accuracy: mujoco: skipped ({why})", flush=True)
            out[name] = {"skipped": why}
            continue
        print(
            f"accuracy: {name}: {n} variation scenes, seed {seed} ...", file=sys.stderr, flush=True
        )
        r = variation_set(n, name, seed)
        p = r["swing_error_pinhole"]
        r["targets_met"] = {
            "recall": r["recall"] is not None and r["recall"] >= TARGETS["recall"],
            "false_detections": r["false_detection_rate"] is not None
            and r["false_detection_rate"] <= TARGETS["false"],
            "median": p_ok(p["median_deg"], TARGETS["median"]),
            "p95": p_ok(p["p95_deg"], TARGETS["p95"]),
            "every_variation": r["worst_variation_recall"] is not None
            and r["worst_variation_recall"] >= TARGETS["variation"],
        }
        out[name] = r
    names = [k for k in out if "skipped" not in out[k]]
    rows = [
        ("recall (>= 70 % in view)", lambda r: r["recall"], "n", "frames_70pct_in_view"),
        (
            "false detections (out of view)",
            lambda r: r["false_detection_rate"],
            "n",
            "frames_without_load",
        ),
        ("swing error median deg", lambda r: r["swing_error_pinhole"]["median_deg"], "", ""),
        ("swing error p95 deg", lambda r: r["swing_error_pinhole"]["p95_deg"], "", ""),
        ("worst variation recall", lambda r: r["worst_variation_recall"], "", ""),
        ("centre error median px", lambda r: r["centre_error_px"]["median_px"], "", ""),
        ("centre error p95 px", lambda r: r["centre_error_px"]["p95_px"], "", ""),
        ("confidence median (true)", lambda r: r["confidence_median_true"], "", ""),
        ("confidence max (false)", lambda r: r["confidence_max_false"], "", ""),
        ("confidence ECE (10 bins)", lambda r: r["confidence_ece"], "", ""),
    ]
    print(f"accuracy: variation set (seed {seed}), " + " | ".join(names), flush=True)
    for label, get, _, count in rows:
        cells = []
        for k in names:
            v = get(out[k])
            cells.append(f"{v}" + (f" (n={out[k][count]})" if count else ""))
        print(f"accuracy:   {label:32s} " + " | ".join(cells), flush=True)
    for k in names:
        text = "; ".join(
            f"({b['bin'][0]}, {b['bin'][1]}] n={b['n']} conf {b['mean_confidence']} "
            f"precision {b['precision']}"
            for b in out[k]["reliability"]
        )
        print(f"accuracy:   {k} reliability: {text}", flush=True)
    for var in VARIATIONS:
        for k in names:
            d = out[k]["recall_by_variation"][var]
            text = ", ".join(f"{v} {x['recall']} (n={x['n']})" for v, x in d.items())
            print(f"accuracy:   {k} recall by {var}: {text}", flush=True)
    for var in ("cord", "highlight", "occlusion"):  # what may pull the centre off the load's
        for k in names:
            c = out[k]["centre_error_px_by_variation"][var]
            text = ", ".join(
                f"{v} {x['median_px']} / {x['p95_px']} (n={x['n']})" for v, x in c.items()
            )
            print(f"accuracy:   {k} centre error px (median / p95) by {var}: {text}", flush=True)
    return out
