"""Speed of the geometry's per-frame path and of the renderer, as ratios against naive
baselines measured in the same run (``run(quick) -> dict``, the ``loadcam bench`` module
interface; also ``python -m loadcam.render.bench [--quick]``).

* geometry: one ``load_from_pixel`` call (pinhole, distorted pinhole, fov_linear) against a
  straightforward numpy version of the same computation (matrices rebuilt per call with
  ``np.array``/``@``, ray from ``np.linalg.solve`` on K, ``np.roots`` for the sphere).
  Target: <= 50 µs per frame (one pixel).
* render: one 640x480 random scene (noise on) against a naive full-frame numpy ray caster
  (every pixel's ray against the ground plane and the sphere, texture by fancy indexing).
  Target: <= 15 ms per frame on one core (a 30 fps camera needs < 33 ms).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from loadcam.config import Config, replace_section
from loadcam.geometry import Rig, camera_from_config, load_from_pixel, ned_from_body, rot_z
from loadcam.render.renderer import camera_cache, render
from loadcam.render.scene import random_scene
from loadcam.render.texture import TEXEL_M, TILE_PX, ground_texture
from loadcam.types import Attitude


def _median_s(fn: Callable[[], object], repeat: int, number: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return statistics.median(times)


def _naive_load_from_pixel(uv: tuple[float, float], cfg: Config, att: Attitude) -> np.ndarray:
    k = np.array(cfg.camera.camera_matrix)
    r_cam = np.linalg.solve(k, np.array([uv[0], uv[1], 1.0]))
    r_cam /= np.linalg.norm(r_cam)
    mount = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]) @ rot_z(
        math.radians(cfg.camera.rotation_about_axis_deg)
    )
    nb = ned_from_body(att)
    level = np.linalg.inv(nb) @ rot_z(att.yaw)  # level gimbal
    d = nb @ level @ mount @ r_cam
    o = nb @ np.array(cfg.mount.camera_from_attachment_m)
    roots = np.roots([1.0, 2.0 * (o @ d), o @ o - cfg.load.cable_length_m**2])
    return o + float(np.max(roots.real)) * d


def bench_geometry(quick: bool) -> dict[str, Any]:
    att = Attitude(0.1, -0.05, 0.4)
    cfgs = {
        "pinhole": Config(),
        "pinhole_distorted": replace_section(
            Config(), "camera", {"dist_coeffs": [-0.25, 0.08, 0.001, -0.001, -0.01]}
        ),
        "fov_linear": replace_section(Config(), "camera", {"model": "fov_linear"}),
    }
    number = 300 if quick else 3000
    repeat = 3 if quick else 7
    uv = (401.3, 177.8)
    base_cfg = cfgs["pinhole"]
    base = _median_s(lambda: _naive_load_from_pixel(uv, base_cfg, att), repeat, number)
    out: dict[str, Any] = {"baseline_naive_numpy_us": round(base * 1e6, 2)}
    for name, cfg in cfgs.items():
        rig = Rig.from_config(cfg, camera_from_config(cfg.camera))
        est = load_from_pixel(uv, rig, att)
        assert est.valid, est.reason

        def one(rig: Rig = rig) -> object:
            return load_from_pixel(uv, rig, att)

        t = _median_s(one, repeat, number)
        out[f"{name}_us"] = round(t * 1e6, 2)
        out[f"{name}_speedup_vs_baseline"] = round(base / t, 2)
    out["target_us"] = 50.0
    out["meets_target"] = all(out[f"{n}_us"] <= 50.0 for n in cfgs)
    return out


def _naive_render(scene: Any, cfg: Config, tex: np.ndarray) -> np.ndarray:
    """Full-frame numpy ray casting: ground plane + sphere for every pixel."""
    cc = camera_cache(cfg.camera)
    h_img, w_img = cc.rays.shape[:2]
    att = scene.attitude
    nb = ned_from_body(att)
    mount = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    g = scene.gimbal_rad
    body_from_cam = (
        np.array(
            [[1, 0, 0], [0, math.cos(g[0]), -math.sin(g[0])], [0, math.sin(g[0]), math.cos(g[0])]]
        )
        @ np.array(
            [[math.cos(g[1]), 0, math.sin(g[1])], [0, 1, 0], [-math.sin(g[1]), 0, math.cos(g[1])]]
        )
        @ mount
    )
    rays = cc.rays.reshape(-1, 3) @ (nb @ body_from_cam).T
    o = nb @ np.array(cfg.mount.camera_from_attachment_m)
    t = (scene.height_above_ground_m - o[2]) / np.maximum(rays[:, 2], 1e-6)
    n = o[0] + t * rays[:, 0] + scene.vehicle_ne_m[0]
    e = o[1] + t * rays[:, 1] + scene.vehicle_ne_m[1]
    col = np.floor(e / TEXEL_M).astype(np.int64) % TILE_PX
    row = np.floor(-n / TEXEL_M).astype(np.int64) % TILE_PX
    img = tex[row, col].astype(np.float64)
    c = np.array(scene.load_ned_m) - o
    radius = 0.5 * cfg.load.diameter_m
    b = rays @ c
    disc = b * b - (c @ c - radius * radius)
    hit = disc >= 0
    img[hit] = np.array(scene.load_bgr, np.float64)
    img += np.random.default_rng(0).normal(0.0, scene.noise_sigma, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8).reshape(h_img, w_img, 3)


def bench_render(quick: bool) -> dict[str, Any]:
    cv2.setNumThreads(1)
    n_scenes = 20 if quick else 120
    out: dict[str, Any] = {"frames": n_scenes, "image": "640x480", "threads": 1}
    cfg = Config()
    rng = np.random.default_rng(11)
    scenes = [random_scene(rng, cfg) for _ in range(n_scenes)]
    for s in scenes[:6]:  # warm the texture and ray caches
        render(s, cfg)
    tex = ground_texture(0)
    naive_n = max(3, n_scenes // 10)
    naive = _median_s(lambda: _naive_render(scenes[0], cfg, tex), naive_n, 1)
    out["baseline_naive_raycast_ms"] = round(naive * 1e3, 2)
    for name, c in (
        ("pinhole", cfg),
        (
            "distorted",
            replace_section(cfg, "camera", {"dist_coeffs": [-0.25, 0.08, 0.0, 0.0, 0.0]}),
        ),
        ("fixed_hard", replace_section(cfg, "mount", {"gimbal": "fixed"})),
    ):
        r = np.random.default_rng(12)
        sc = [random_scene(r, c, hard=(name == "fixed_hard")) for _ in range(n_scenes)]
        for s in sc[:6]:
            render(s, c)
        times = []
        for s in sc:
            t0 = time.perf_counter()
            render(s, c)
            times.append(time.perf_counter() - t0)
        med = statistics.median(times)
        out[f"{name}_median_ms"] = round(med * 1e3, 2)
        out[f"{name}_p95_ms"] = round(float(np.percentile(times, 95)) * 1e3, 2)
        out[f"{name}_speedup_vs_baseline"] = round(naive / med, 2)
        print(
            f"  render {name}: median {med * 1e3:.1f} ms ({naive / med:.1f}x the naive ray caster)",
            flush=True,
        )
    out["target_ms"] = 15.0
    out["meets_target"] = all(out[f"{n}_median_ms"] <= 15.0 for n in ("pinhole", "distorted"))
    return out


def run(quick: bool) -> dict[str, Any]:
    print("geometry: load_from_pixel per call", flush=True)
    geo = bench_geometry(quick)
    for k, v in geo.items():
        print(f"  {k}: {v}", flush=True)
    print("render: 640x480 frame, one core", flush=True)
    ren = bench_render(quick)
    for k, v in ren.items():
        print(f"  {k}: {v}", flush=True)
    return {"geometry": geo, "render": ren}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = p.parse_args(argv)
    run(args.quick)
    return 0


if __name__ == "__main__":
    sys.exit(main())
