"""Rendered recordings (docs/design.md §4): scripted scene sequences and the folder writer.

Kinds:

``swing``
    The load on a spherical pendulum (started at 20° with a sideways push, so it traces an
    ellipse) under a vehicle whose roll and pitch wander by up to ~8° and whose yaw turns
    slowly; the vehicle accelerates with its tilt (thrust along its tilted z axis), which
    drives the pendulum. Gimbal from ``mount.gimbal``. Soft light, mild noise.
``hard``
    Like ``swing`` with a 35° swing (the load leaves the view), a low sun and deep shadows
    (the load's shadow is a dark round blob), exposure swinging 0.6-1.5, dark non-round
    patches and other objects on the ground, the cable, motion blur on every 7th frame.
``fixed``
    The camera rigid to the body (``mount.gimbal: fixed`` is written into the recording's
    config), roll and pitch up to ±25°, a 15° swing.
``cord``
    Issue 10's failure: a glossy black ball under a level camera 5 cm beside the cable
    attachment point, a light 3 mm cord from the image edge into the ball, a 25° swing that
    brings the landing-gear legs into view.
``red``
    A glossy red ball (its hue straddles 0/180: thresholds that wrap) with the exposure
    drifting 0.6-1.5 and a white-balance cast; the recording's config holds the wrapped
    thresholds.
``wide``
    A wide lens (k1 -0.3, k2 0.08 in ``camera.dist_coeffs``), the load swinging 30° to the
    image corners where the distortion is strongest.
``random``
    Independent :func:`~loadcam.render.scene.random_scene` frames (hard, with distractors).

Each frame: an image file, a ``meta.jsonl`` line (``file``, ``seq``, ``t_capture_ns``,
``attitude_rad``, ``gimbal_rad``, ``truth``) and, once, the ``config.yaml`` used.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from loadcam.config import Config, replace_section, to_dict
from loadcam.gimbal.servo import GimbalState, gimbal_for_mode, step
from loadcam.render.pendulum import G, SphericalPendulum
from loadcam.render.renderer import render
from loadcam.render.scene import (
    Scene,
    SceneObject,
    load_equivalent_ground_m,
    random_patches,
    random_scene,
)
from loadcam.types import Attitude

KINDS = ("swing", "hard", "fixed", "cord", "red", "wide", "random")
T0_NS = 1_000_000_000


@dataclass(frozen=True)
class Shot:
    seq: int
    t_capture_ns: int
    scene: Scene


def config_for_kind(kind: str, cfg: Config) -> Config:
    """The configuration a kind is rendered (and replayed) with."""
    if kind == "fixed":
        return replace_section(cfg, "mount", {"gimbal": "fixed"})
    if kind == "cord":
        return replace_section(cfg, "mount", {"camera_from_attachment_m": [0.0, 0.05, -0.02]})
    if kind == "red":
        return replace_section(cfg, "detect", {"hsv_lo": [168, 120, 45], "hsv_hi": [12, 255, 255]})
    if kind == "wide":
        return replace_section(cfg, "camera", {"dist_coeffs": [-0.3, 0.08, 0.0, 0.0, 0.0]})
    return cfg


def _wander(t: float, amp: float, phase: float) -> tuple[float, float]:
    """Smooth roll and pitch (rad): a few incommensurate sines."""
    roll = amp * (0.6 * math.sin(0.9 * t + phase) + 0.4 * math.sin(2.3 * t + 2.0 * phase))
    pitch = amp * (0.6 * math.sin(0.7 * t + 1.3 * phase) + 0.4 * math.sin(1.9 * t + 0.5))
    return roll, pitch


def _flown(
    cfg: Config,
    frames: int,
    rng: np.random.Generator,
    *,
    attitude_amp_rad: float,
    swing0_rad: float,
    push_m_s: float,
    make_scene: Callable[
        [int, float, Attitude, tuple[float, float], np.ndarray, np.ndarray], Scene
    ],
) -> Iterator[Shot]:
    """A vehicle tilting about, a pendulum it drives, and the gimbal following."""
    fps = cfg.camera.fps
    dt = 1.0 / fps
    phase = float(rng.uniform(0, 2 * math.pi))
    yaw0 = float(rng.uniform(-math.pi, math.pi))
    yaw_rate = float(rng.choice([-1.0, 1.0])) * 0.15
    pend = SphericalPendulum(
        cfg.load.cable_length_m, swing0_rad, float(rng.uniform(-math.pi, math.pi)), push_m_s
    )
    pos = np.zeros(2)
    vel = np.zeros(2)
    gstate = GimbalState()
    sub = 4
    for seq in range(frames):
        t = seq * dt
        roll, pitch = _wander(t, attitude_amp_rad, phase)
        att = Attitude(roll, pitch, math.remainder(yaw0 + yaw_rate * t, 2 * math.pi))
        if cfg.mount.gimbal == "servo":
            out = None
            for _ in range(sub):
                gstate, out = step(gstate, att, cfg.mount.servo, dt / sub)
            assert out is not None
            gimbal = out.gimbal_rad
        else:
            gimbal = gimbal_for_mode(cfg.mount.gimbal, att, None, cfg.mount.servo)
        yield Shot(
            seq,
            T0_NS + round(seq * 1e9 / fps),
            make_scene(seq, t, att, gimbal, pos.copy(), pend.r.copy()),
        )
        # thrust along the tilted body z holds the weight: horizontal acceleration g tan(tilt)
        a_fwd, a_right = -G * math.tan(pitch), G * math.tan(roll) / math.cos(pitch)
        cy, sy = math.cos(att.yaw), math.sin(att.yaw)
        acc = np.array([cy * a_fwd - sy * a_right, sy * a_fwd + cy * a_right]) - 0.8 * vel
        pend.step(dt, np.array([acc[0], acc[1], 0.0]))
        vel += acc * dt
        pos += vel * dt


def _load(r: np.ndarray) -> tuple[float, float, float]:
    return float(r[0]), float(r[1]), float(r[2])


@dataclass(frozen=True)
class _Wave:
    """``mean + amp * sin(rate_rad_s * t)``: a scene value that drifts during a recording."""

    mean: float
    amp: float = 0.0
    rate_rad_s: float = 0.0

    def at(self, t: float) -> float:
        return self.mean + self.amp * math.sin(self.rate_rad_s * t) if self.amp else self.mean


@dataclass(frozen=True)
class _Flight:
    """A flown kind: how the vehicle and the load move, and what the scene looks like.

    ``patches`` dark ground patches around the load (0: none; round ones with
    ``round_patches``); motion blur of ``blur_px`` on the frames with ``seq % 7 == 3``, along
    ``blur_turn_rad * seq``.
    """

    attitude_amp_deg: float
    swing0_deg: float
    push_m_s: float
    height_m: _Wave
    sun_elevation_deg: float
    sun_azimuth_deg: _Wave
    ambient: float
    noise_sigma: float
    exposure_gain: _Wave = _Wave(1.0)
    patches: int = 0
    round_patches: bool = True
    objects: tuple[SceneObject, ...] = ()
    blur_px: float = 0.0
    blur_turn_rad: float = 0.0
    cable: bool = False
    cable_rgb: tuple[int, int, int] | None = None
    load_bgr: tuple[int, int, int] = (28, 26, 24)
    load_gloss: float = 0.0
    leg_length_m: float = 0.0
    wb_gain_bgr: tuple[float, float, float] = (1.0, 1.0, 1.0)
    vignette: float = 0.0


_FLIGHTS = {
    "swing": _Flight(
        attitude_amp_deg=8,
        swing0_deg=20,
        push_m_s=0.9,
        height_m=_Wave(1.8, 0.1, 0.5),
        sun_elevation_deg=60.0,
        sun_azimuth_deg=_Wave(140.0),
        ambient=0.65,
        noise_sigma=2.0,
        patches=2,
        round_patches=False,
    ),
    "hard": _Flight(
        attitude_amp_deg=12,
        swing0_deg=35,
        push_m_s=1.2,
        height_m=_Wave(1.9),
        sun_elevation_deg=28.0,
        sun_azimuth_deg=_Wave(100.0, 20.0, 0.1),
        ambient=0.35,
        noise_sigma=4.0,
        exposure_gain=_Wave(1.05, 0.45, 0.8),
        patches=10,
        objects=(
            SceneObject(ned_m=(0.8, -0.5, 1.7), size_m=0.2, shape="sphere", bgr=(30, 40, 200)),
            SceneObject(ned_m=(-0.9, 0.7, 1.72), size_m=0.16, shape="box", bgr=(25, 25, 25)),
            SceneObject(ned_m=(0.3, 1.1, 1.75), size_m=0.1, shape="sphere", bgr=(200, 120, 30)),
        ),
        blur_px=6.0,
        blur_turn_rad=0.4,
        cable=True,
    ),
    "fixed": _Flight(
        attitude_amp_deg=25,
        swing0_deg=15,
        push_m_s=0.5,
        height_m=_Wave(2.0),
        sun_elevation_deg=50.0,
        sun_azimuth_deg=_Wave(220.0),
        ambient=0.6,
        noise_sigma=2.5,
    ),
    "cord": _Flight(
        attitude_amp_deg=6,
        swing0_deg=25,
        push_m_s=0.8,
        height_m=_Wave(2.0),
        sun_elevation_deg=65.0,
        sun_azimuth_deg=_Wave(160.0),
        ambient=0.55,
        noise_sigma=2.5,
        patches=3,
        round_patches=False,
        cable=True,
        cable_rgb=(228, 224, 214),
        load_bgr=(22, 21, 20),
        load_gloss=1.2,
        leg_length_m=0.22,
        vignette=0.25,
    ),
    "red": _Flight(
        attitude_amp_deg=8,
        swing0_deg=20,
        push_m_s=0.9,
        height_m=_Wave(1.9),
        sun_elevation_deg=55.0,
        sun_azimuth_deg=_Wave(120.0, 30.0, 0.2),
        ambient=0.5,
        noise_sigma=3.0,
        exposure_gain=_Wave(1.05, 0.45, 0.7),
        cable=True,
        cable_rgb=(40, 40, 40),
        load_bgr=(40, 22, 190),
        load_gloss=1.0,
        wb_gain_bgr=(1.1, 1.0, 0.9),
    ),
    "wide": _Flight(
        attitude_amp_deg=8,
        swing0_deg=30,
        push_m_s=1.0,
        height_m=_Wave(1.8),
        sun_elevation_deg=60.0,
        sun_azimuth_deg=_Wave(200.0),
        ambient=0.6,
        noise_sigma=2.0,
        patches=2,
        round_patches=False,
        cable=True,
        vignette=0.35,
    ),
}


def shots(kind: str, cfg: Config, frames: int, seed: int) -> Iterator[Shot]:
    """The scenes of a recording of ``kind`` (``cfg`` = :func:`config_for_kind`'s)."""
    rng = np.random.default_rng(seed)
    ground = int(rng.integers(0, 3))
    if kind == "random":
        fps = cfg.camera.fps
        for seq in range(frames):
            yield Shot(seq, T0_NS + round(seq * 1e9 / fps), random_scene(rng, cfg, hard=True))
        return
    if kind not in _FLIGHTS:
        raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    f = _FLIGHTS[kind]
    equiv_m = load_equivalent_ground_m(cfg, f.height_m.mean)
    patches = (
        random_patches(rng, (0.0, 0.0), 1.5, f.patches, equiv_m, discs=f.round_patches)
        if f.patches
        else ()
    )

    def scene(
        seq: int,
        t: float,
        att: Attitude,
        g: tuple[float, float],
        pos: np.ndarray,
        r: np.ndarray,
    ) -> Scene:
        return Scene(
            attitude=att,
            gimbal_rad=g,
            load_ned_m=_load(r),
            height_above_ground_m=f.height_m.at(t),
            vehicle_ne_m=(float(pos[0]), float(pos[1])),
            ground_seed=ground,
            sun_elevation_deg=f.sun_elevation_deg,
            sun_azimuth_deg=f.sun_azimuth_deg.at(t),
            ambient=f.ambient,
            exposure_gain=f.exposure_gain.at(t),
            patches=patches,
            objects=f.objects,
            noise_sigma=f.noise_sigma,
            noise_seed=seed * 100_000 + seq,
            blur_px=f.blur_px if seq % 7 == 3 else 0.0,
            blur_angle_rad=f.blur_turn_rad * seq,
            cable=f.cable,
            cable_rgb=f.cable_rgb,
            load_bgr=f.load_bgr,
            load_gloss=f.load_gloss,
            load_shininess=30.0,
            leg_length_m=f.leg_length_m,
            wb_gain_bgr=f.wb_gain_bgr,
            vignette=f.vignette,
        )

    yield from _flown(
        cfg,
        frames,
        rng,
        attitude_amp_rad=math.radians(f.attitude_amp_deg),
        swing0_rad=math.radians(f.swing0_deg),
        push_m_s=f.push_m_s,
        make_scene=scene,
    )


def write_recording(
    out: Path,
    kind: str,
    cfg: Config,
    frames: int,
    seed: int,
    *,
    image_format: str = "jpg",
    jpeg_quality: int = 85,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, int]:
    """Render a recording of ``kind`` into ``out`` (created); returns counts."""
    if image_format not in ("jpg", "png"):
        raise ValueError(f"image format must be jpg or png, got {image_format!r}")
    rcfg = config_for_kind(kind, cfg)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(
        f"# rendered by: loadcam render --kind {kind} --frames {frames} --seed {seed}\n"
        + yaml.safe_dump(to_dict(rcfg), sort_keys=False),
        encoding="utf-8",
    )
    params = [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality] if image_format == "jpg" else []
    counts = {"frames": 0, "visible": 0, "bytes": 0}
    with (out / "meta.jsonl").open("w", encoding="utf-8") as meta:
        for shot in shots(kind, rcfg, frames, seed):
            image, truth = render(shot.scene, rcfg)
            name = f"{shot.seq:06d}.{image_format}"
            ok, buf = cv2.imencode("." + image_format, image, params)
            if not ok:
                raise RuntimeError(f"cannot encode {name}")
            (out / name).write_bytes(buf.tobytes())
            s = shot.scene
            line = {
                "file": name,
                "seq": shot.seq,
                "t_capture_ns": shot.t_capture_ns,
                "attitude_rad": s.attitude.as_list(),
                "gimbal_rad": list(s.gimbal_rad) if s.gimbal_rad is not None else None,
                "truth": truth,
            }
            meta.write(json.dumps(line) + "\n")
            counts["frames"] += 1
            counts["visible"] += int(truth["visible"])
            counts["bytes"] += len(buf)
            if progress is not None:
                progress(counts["frames"], frames)
    return counts


__all__ = ["KINDS", "Shot", "config_for_kind", "shots", "write_recording"]
