"""Synthetic camera frames in correct perspective, with ground truth (cv2 + numpy).

Frames: NED earth, FRD body, OpenCV camera (see :mod:`loadcam.geometry`); all scene
positions are relative to the cable attachment point except the world-fixed ground patches
and objects (see :mod:`loadcam.render.scene`).

How a frame is made:

* **Ground**: a textured plane ``height_above_ground_m`` below the attachment point. A flat
  ground seen through a pinhole is exactly a homography of the normalised image coordinates,
  so the tile is warped with one ``cv2.warpPerspective`` (undistorted pinhole) or, for
  distorted and ``fov_linear`` cameras, through each pixel's cached ray
  (``cv2.perspectiveTransform`` of the cached normalised coordinates + ``cv2.remap``).
  Pixels whose ray does not meet the ground show a pale sky.
* **Ground patches** (distractors) and **shadows** (drone, load, objects; along the sun
  direction onto the ground) are polygons on the ground, projected with the geometry's
  ``pixel_from_ray`` and filled by their exact pixel coverage (:mod:`loadcam.render.raster`;
  ``cv2.fillPoly``'s anti-aliasing draws a polygon ~1.4 px wider than it is).
* **Load and objects**: each pixel's ray (from the cached per-pixel rays, i.e. the geometry's
  ``ray_from_pixel``) is intersected with the sphere (or box); Lambert shading with the sun
  and ambient light; sphere edges anti-aliased by the ray's angular distance to the
  silhouette. Painter's order by distance.
* **Cable and legs**: cylinders in perspective (:func:`_cylinder_outline`), filled by their
  exact pixel coverage over the load (a 1-4 px cord covers its true width); the cable's top
  end is rounded like MuJoCo's capsule, so a cord pointing at the lens shows the disc it
  would.
* **Imaging**: exposure gain, motion blur, Gaussian noise, JPEG round trip.

Truth: ``pixel`` is the projection of the load centre (``pixel_from_load``, None behind the
camera; it may lie outside the image), ``visible_fraction`` the share of the load's
projected silhouette area that is inside the image and not hidden by anything nearer: an
object, a leg, or its own cord (a thin cord across the ball hides a few per cent; its top
end, 2-6 cm from a lens beside the attachment point, is a disc that can hide all of it when
the load hangs on the line camera -> attachment point). ``cord_hidden_fraction`` is the
share only the cord hides, so ``visible_fraction + cord_hidden_fraction`` is what was seen
before the cord counted; :func:`whole_in_view` says whether a frame shows the whole load
but for its cord. ``visible`` = ``visible_fraction > 0``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from loadcam.config import CameraConfig, Config, to_dict
from loadcam.geometry.camera import CameraModel, PinholeCamera, camera_from_config
from loadcam.geometry.load import Rig, pixel_from_load, silhouette_rays, swing_from_load
from loadcam.geometry.mount import camera_position_ned, m3_ned_from_camera, resolve_gimbal
from loadcam.geometry.rotations import m3_ned_from_body, m3_rot_z
from loadcam.render.raster import Coverage, polygon_coverage, polygons_coverage, union_coverage
from loadcam.render.scene import GroundPatch, Scene
from loadcam.render.texture import TEXEL_M, TILE_PX, ground_texture_2x2

SKY_BGR = (235, 225, 215)
SHIFT = 4  # fixed-point bits for the motion-blur kernel's sub-pixel line
_SCALE = float(1 << SHIFT)
_FAR_PX = 1e5  # polygon vertices are clamped this far out (a ground point near the horizon)
_HORIZON = 0.02  # rays closer than this (sin of elevation) to the horizon show sky

# drone outline (body FRD, m): an X quad, 450 mm motor to motor
_ARM_M = 0.225
_ARM_HALF_W = 0.012

# Cylinders (the cable, the legs) are clipped this close in front of the lens plane (the
# variation set's cord starts 1-5 cm in front of it; MuJoCo's near plane is 8 mm: znear
# 0.004 x the model's extent 2, mjrender._xml).
_NEAR_M = 0.01
# Outline points of the cable's rounded end: its chords stay within 0.5 px of the disc an
# 8 mm cord's end makes 1 cm from the lens (220 px in radius at f = 554 px).
_ROUND_END_POINTS = 48

# Truth: a frame shows the whole load when this share of its silhouette is in the image and
# hidden by nothing but its cord (1 less the anti-aliased rim's rounding, as the benchmarks
# have used since session 1), and at least SEEN_BESIDE_CORD of it is seen: a 2-8 mm cord
# across the ball hides up to 12.4 % (our renderer with the cord's exact coverage: the
# variation set's seed 7, median 5.0 %, max 11.7 %; recorded_frames/red 12.4 %); more is
# its top end over the load (seed 7: 15.5 % and up; hard_light #83: 14.9 %, the detected
# centre 11 px off), an occluder like a leg. Halfway between: 13.5 % (0.85 while the cord
# was drawn 1.4 px too wide: across 14.0 %, the end 16.7 %).
WHOLE_FRACTION = 0.999
SEEN_BESIDE_CORD = 0.865


@dataclass
class _CamCache:
    model: CameraModel
    rays: np.ndarray  # (h, w, 3) unit rays
    norm_pts: np.ndarray | None  # (h*w, 1, 2) float32 x/z, y/z (remap path)
    k_inv: np.ndarray | None  # 3x3 (warpPerspective path)
    border_rays: np.ndarray  # (k, 3) rays along the image border
    pix_angle: float  # rad per pixel near the centre
    half_tan: tuple[float, float]  # |x/z|, |y/z| a little beyond the image's widest ray


_CACHE: dict[str, _CamCache] = {}


def camera_cache(cam_cfg: CameraConfig) -> _CamCache:
    """Per-camera precomputed rays (cached by the camera section's content)."""
    key = json.dumps(to_dict(cam_cfg), sort_keys=True)
    cc = _CACHE.get(key)
    if cc is not None:
        return cc
    model = camera_from_config(cam_cfg)
    rays = model.pixel_grid_rays()
    w, h = model.image_size
    k_inv = None
    norm_pts = None
    if isinstance(model, PinholeCamera) and model.dist.zero:
        k = np.array([[model.fx, model.skew, model.cx], [0, model.fy, model.cy], [0, 0, 1.0]])
        k_inv = np.linalg.inv(k)
    else:
        norm_pts = (rays[..., :2] / rays[..., 2:3]).reshape(-1, 1, 2).astype(np.float32)
    border = np.concatenate([rays[0, :], rays[-1, :], rays[:, 0], rays[:, -1]])
    r0 = model.ray_from_pixel1(w / 2.0, h / 2.0)
    r1 = model.ray_from_pixel1(w / 2.0 + 1.0, h / 2.0)
    pix_angle = math.acos(min(1.0, sum(a * b for a, b in zip(r0, r1))))
    xz = np.abs(border[:, 0] / np.maximum(border[:, 2], 1e-6))
    yz = np.abs(border[:, 1] / np.maximum(border[:, 2], 1e-6))
    half_tan = (1.2 * float(xz.max()), 1.2 * float(yz.max()))
    cc = _CamCache(model, rays, norm_pts, k_inv, border, pix_angle, half_tan)
    if len(_CACHE) > 8:
        _CACHE.clear()
    _CACHE[key] = cc
    return cc


@dataclass
class _Pose:
    r_nc: np.ndarray  # ned_from_camera
    o: np.ndarray  # camera position rel. attachment, NED
    h: float  # ground depth below the attachment point
    vne: tuple[float, float]

    def to_cam(self, p_ned: np.ndarray) -> np.ndarray:
        return (np.asarray(p_ned, dtype=np.float64) - self.o) @ self.r_nc


# ------------------------------------------------------------------------- ground


def _ground(cc: _CamCache, pose: _Pose, seed: int) -> np.ndarray:
    """The ground plane seen by the camera: texture coordinates (col = east, row = south, in
    texels) are a homography ``a`` of the normalised image coordinates. The coordinates are
    shifted by whole tiles so the image centre lands in the central period of the 2x2
    texture; when the whole footprint then lies inside it the fast non-wrapping border mode
    is exact, else the (slower) wrapping one is used."""
    tex = ground_texture_2x2(seed)
    size = tex.shape[0]
    w, h = cc.model.image_size
    r0, r1, r2 = pose.r_nc
    hh = pose.h - pose.o[2]
    on = pose.vne[0] + pose.o[0]
    oe = pose.vne[1] + pose.o[1]
    a = np.stack([(oe * r2 + hh * r1) / TEXEL_M, (-on * r2 - hh * r0) / TEXEL_M, r2])
    centre = np.array(cc.model.ray_from_pixel1((w - 1) / 2.0, (h - 1) / 2.0))
    if float(r2 @ centre) < _HORIZON:  # looking at the sky: centre on the nadir instead
        centre = pose.r_nc.T @ np.array([0.0, 0.0, 1.0])
    tc = a @ (centre / centre[2])
    col, row = tc[0] / tc[2], tc[1] / tc[2]
    a[0] -= (TILE_PX * math.floor(col / TILE_PX) - TILE_PX // 2) * a[2]
    a[1] -= (TILE_PX * math.floor(row / TILE_PX) - TILE_PX // 2) * a[2]
    sky_near = float((cc.border_rays @ r2).min()) < _HORIZON
    if sky_near:
        border = cv2.BORDER_WRAP
    else:
        b = cc.border_rays[:: max(1, len(cc.border_rays) // 64)]
        tb = b @ a.T
        tb = tb[:, :2] / tb[:, 2:3]
        inside = float(tb.min()) >= 1.0 and float(tb.max()) <= size - 2.0
        border = cv2.BORDER_REPLICATE if inside else cv2.BORDER_WRAP
    if cc.k_inv is not None:
        img = cv2.warpPerspective(
            tex,
            a @ cc.k_inv,
            (w, h),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=border,
        )
    else:
        assert cc.norm_pts is not None
        m = cv2.perspectiveTransform(cc.norm_pts, a).reshape(h, w, 2)
        img = cv2.remap(tex, m, None, cv2.INTER_LINEAR, borderMode=border)
    if sky_near:
        sky = (cc.rays @ r2) < _HORIZON
        img[sky] = SKY_BGR
    return img


def _project_ground(cc: _CamCache, pose: _Pose, pts_ned: np.ndarray) -> np.ndarray | None:
    """Pixels of NED points (relative to the attachment point); None if any is behind."""
    uv, ok = cc.model.pixel_from_ray(pose.to_cam(pts_ned))
    if not ok.all():
        return None
    return uv


def _coverage(img: np.ndarray, uv: np.ndarray) -> Coverage:
    """The exact share of each pixel of ``img`` a sub-pixel polygon covers (sparse)."""
    h, w = img.shape[:2]
    return polygon_coverage(np.clip(uv, -_FAR_PX, _FAR_PX), w, h)


def _paint(img: np.ndarray, cov: Coverage, color: Any) -> None:
    """Blend ``color`` over ``img`` by each covered pixel's share (in place)."""
    idx, share = cov
    if not len(idx):
        return
    flat = img.view()
    flat.shape = (-1, 3)  # a view, never a copy
    under = flat[idx].astype(np.float32)
    over = np.asarray(color, np.float32).reshape(1, -1)
    flat[idx] = np.clip(under + share[:, None] * (over - under) + 0.5, 0, 255).astype(np.uint8)


def _add_cover(mask: np.ndarray, cov: Coverage) -> None:
    """Add a shape's coverage to a float32 coverage ``mask`` (0..1) of a union of shapes:
    the per-pixel maximum (in place)."""
    idx, share = cov
    flat = mask.view()
    flat.shape = (-1,)
    flat[idx] = np.maximum(flat[idx], share)


def _patch_outline(p: GroundPatch, n: int = 48) -> np.ndarray:
    """Outline (n, 2) of a ground patch in world NE."""
    half = 0.5 * p.size_m
    t = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    if p.shape == "ellipse":
        x, y = half * np.cos(t), half * p.aspect * np.sin(t)
    elif p.shape == "rect":
        x = np.array([half, -half, -half, half])
        y = np.array([half, half, -half, -half]) * p.aspect
    elif p.shape == "cross":
        a, b = half, half * 0.3
        x = np.array([a, b, b, -b, -b, -a, -a, -b, -b, b, b, a])
        y = np.array([b, b, a, a, b, b, -b, -b, -a, -a, -b, -b])
    else:  # blob: a radius with a few random harmonics
        rng = np.random.default_rng(p.seed)
        r = np.ones_like(t)
        for k in range(2, 6):
            r += rng.uniform(0.05, 0.22) * np.cos(k * t + rng.uniform(0, 2 * math.pi))
        r = half * r / r.max()
        x, y = r * np.cos(t), r * np.sin(t)
    c, s = math.cos(p.angle_rad), math.sin(p.angle_rad)
    return np.column_stack([p.ne_m[0] + c * x - s * y, p.ne_m[1] + s * x + c * y])


def _draw_patches(
    img: np.ndarray, cc: _CamCache, pose: _Pose, patches: tuple[GroundPatch, ...]
) -> None:
    for p in patches:
        ne = _patch_outline(p)
        pts = np.column_stack(
            [ne[:, 0] - pose.vne[0], ne[:, 1] - pose.vne[1], np.full(len(ne), pose.h)]
        )
        uv = _project_ground(cc, pose, pts)
        if uv is not None:
            _paint(img, _coverage(img, uv), p.bgr)


# ------------------------------------------------------------------------- shadows


def _perp_basis(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    p = np.cross(d, a)
    p /= np.linalg.norm(p)
    return p, np.cross(d, p)


def _box_corners(centre: np.ndarray, size: float, yaw: float) -> np.ndarray:
    s = 0.5 * size
    c = np.array([[x, y, z] for x in (-s, s) for y in (-s, s) for z in (-s, s)])
    return centre + c @ np.array(m3_rot_z(yaw)).T


def _shadow_polys(scene: Scene, pose: _Pose, load_size: float) -> list[np.ndarray]:
    """Shadow outlines on the ground (NED points at depth h), drone + load + objects."""
    sun = np.array(scene.sun_dir_ned())
    light = -sun  # direction the light travels
    if light[2] < 0.05:
        return []

    def onto_ground(p: np.ndarray) -> np.ndarray:
        t = (pose.h - p[:, 2]) / light[2]
        return p + t[:, None] * light

    polys = []
    a, b = _perp_basis(light)
    ang = np.linspace(0, 2 * math.pi, 32, endpoint=False)
    circle = np.cos(ang)[:, None] * a + np.sin(ang)[:, None] * b

    def solid(centre: np.ndarray, size: float, shape: str, yaw: float) -> None:
        if centre[2] >= pose.h:
            return
        if shape == "sphere":
            polys.append(onto_ground(centre + 0.5 * size * circle))
        else:
            g = onto_ground(_box_corners(centre, size, yaw))
            hull = cv2.convexHull(g[:, :2].astype(np.float32)).reshape(-1, 2).astype(np.float64)
            polys.append(np.column_stack([hull, np.full(len(hull), pose.h)]))

    solid(np.array(scene.load_ned_m), load_size, scene.load_shape, scene.load_yaw_rad)
    for ob in scene.objects:
        rel = np.array([ob.ned_m[0] - pose.vne[0], ob.ned_m[1] - pose.vne[1], ob.ned_m[2]])
        solid(rel, ob.size_m, ob.shape, ob.yaw_rad)
    # the drone: four arms, a body, motor bells (body frame, at the attachment point)
    nb = np.array(m3_ned_from_body(scene.attitude.roll, scene.attitude.pitch, scene.attitude.yaw))
    shapes = []
    for k in range(4):
        th = math.pi / 4 + k * math.pi / 2
        u = np.array([math.cos(th), math.sin(th), 0.0])
        v = np.array([-math.sin(th), math.cos(th), 0.0])
        shapes.append(
            np.array(
                [
                    v * _ARM_HALF_W,
                    u * _ARM_M + v * _ARM_HALF_W,
                    u * _ARM_M - v * _ARM_HALF_W,
                    -v * _ARM_HALF_W,
                ]
            )
        )
        motor = u * _ARM_M + 0.025 * (
            np.cos(ang)[:, None] * np.array([1, 0, 0]) + np.sin(ang)[:, None] * np.array([0, 1, 0])
        )
        shapes.append(motor)
    shapes.append(
        np.array(
            [[0.08, 0.05, -0.03], [-0.08, 0.05, -0.03], [-0.08, -0.05, -0.03], [0.08, -0.05, -0.03]]
        )
    )
    for s in shapes:
        polys.append(onto_ground(s @ nb.T))
    return polys


def _draw_shadows(
    img: np.ndarray, cc: _CamCache, pose: _Pose, polys: list[np.ndarray], ambient: float
) -> None:
    h, w = img.shape[:2]
    drawn = []
    for poly in polys:
        uv = _project_ground(cc, pose, poly)
        if uv is not None:
            box = _bbox(uv, w, h)
            if box is not None:
                drawn.append((uv, box))
    if not drawn:
        return
    x0, y0 = min(b[0] for _, b in drawn), min(b[1] for _, b in drawn)
    x1, y1 = max(b[2] for _, b in drawn), max(b[3] for _, b in drawn)
    mask = np.zeros((y1 - y0, x1 - x0), np.float32)
    rings = [np.clip(uv, -_FAR_PX, _FAR_PX) - (x0, y0) for uv, _ in drawn]
    _add_cover(mask, polygons_coverage(rings, x1 - x0, y1 - y0))  # one shadow: their union
    m = cv2.blur(mask, (3, 3)) * (1.0 - ambient)
    sub = img[y0:y1, x0:x1]
    sub[:] = (sub * (1.0 - m)[..., None]).astype(np.uint8)


# ------------------------------------------------------------------------- solids


@dataclass
class _Solid:
    centre_cam: np.ndarray
    size_m: float
    shape: str
    bgr: tuple[int, int, int]
    yaw_rad: float  # about NED down
    is_load: bool
    gloss: float = 0.0  # specular strength (0 = matte)
    shininess: float = 40.0  # Blinn-Phong exponent (bigger = smaller highlight)


def _bbox(uv: np.ndarray, w: int, h: int, pad: int = 2) -> tuple[int, int, int, int] | None:
    x0 = max(0, math.floor(float(uv[:, 0].min())) - pad)
    y0 = max(0, math.floor(float(uv[:, 1].min())) - pad)
    x1 = min(w, math.ceil(float(uv[:, 0].max())) + pad + 1)
    y1 = min(h, math.ceil(float(uv[:, 1].max())) + pad + 1)
    if x0 >= x1 or y0 >= y1:
        return None
    return x0, y0, x1, y1


def _silhouette(cc: _CamCache, pose: _Pose, s: _Solid, n: int) -> tuple[np.ndarray | None, bool]:
    """Projected outline of a solid (pixels) and whether all of it is in front."""
    if s.shape == "sphere":
        rays = silhouette_rays(tuple(s.centre_cam), 0.5 * s.size_m, n)  # type: ignore[arg-type]
        if rays is None:
            return None, False
        uv, ok = cc.model.pixel_from_ray(np.array(rays))
        return uv, bool(ok.all())
    corners = _box_corners(np.zeros(3), s.size_m, s.yaw_rad) @ pose.r_nc + s.centre_cam
    uv, ok = cc.model.pixel_from_ray(corners)
    hull = cv2.convexHull(uv.astype(np.float32)).reshape(-1, 2).astype(np.float64)
    return hull, bool(ok.all())


def _shade_solid(
    cc: _CamCache,
    pose: _Pose,
    s: _Solid,
    box: tuple[int, int, int, int],
    sun_cam: np.ndarray,
    ambient: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coverage (0..1), shading factor and specular light (grey levels) over ``box``."""
    x0, y0, x1, y1 = box
    rays = cc.rays[y0:y1, x0:x1]
    c = s.centre_cam
    if s.shape == "sphere":
        radius = 0.5 * s.size_m
        dist = float(np.linalg.norm(c))
        cos_t = rays @ (c / dist)
        theta = np.arccos(np.clip(cos_t, -1.0, 1.0))
        alpha = math.asin(radius / dist)
        cov = np.clip((alpha - theta) / cc.pix_angle + 0.5, 0.0, 1.0)
        b = cos_t * dist
        disc = np.maximum(b * b - (dist * dist - radius * radius), 0.0)
        t = b - np.sqrt(disc)
        normal = (t[..., None] * rays - c) / radius
    else:
        # ray-box slabs in the box's frame (axes: NED rotated by yaw)
        cam_from_box = pose.r_nc.T @ np.array(m3_rot_z(s.yaw_rad))
        d = rays @ cam_from_box  # ray directions in box coordinates
        o = -(c @ cam_from_box)  # camera position in box coordinates
        half = 0.5 * s.size_m
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / np.where(d == 0.0, 1e-30, d)
            t1 = (-half - o) * inv
            t2 = (half - o) * inv
        tmin_axes = np.minimum(t1, t2)
        tmin = tmin_axes.max(axis=-1)
        tmax = np.maximum(t1, t2).min(axis=-1)
        cov = ((tmax >= tmin) & (tmin > 0)).astype(np.float64)
        axis = tmin_axes.argmax(axis=-1)
        sign = -np.sign(np.take_along_axis(d, axis[..., None], -1)[..., 0])
        nb = np.zeros(d.shape)
        np.put_along_axis(nb, axis[..., None], sign[..., None], -1)
        normal = nb @ cam_from_box.T
    lam = np.maximum(normal @ sun_cam, 0.0)
    shade = ambient + (1.0 - ambient) * lam
    spec = np.zeros_like(shade)
    if s.gloss > 0:
        # Blinn-Phong: the half vector between the sun and the viewer (points back up the
        # ray); the highlight's colour is the light's (white), added on top.
        half = sun_cam[None, None, :] - rays
        half /= np.maximum(np.linalg.norm(half, axis=-1, keepdims=True), 1e-9)
        ndh = np.clip((normal * half).sum(axis=-1), 0.0, 1.0)  # off the sphere: not unit
        spec = s.gloss * 255.0 * ndh**s.shininess * (lam > 0)
    return cov.astype(np.float32), shade.astype(np.float32), spec.astype(np.float32)


def _cylinder_outline(
    cc: _CamCache, a_cam: np.ndarray, b_cam: np.ndarray, radius: float, n: int = 24
) -> np.ndarray | None:
    """Image outline of a thin cylinder (a cable, a leg) from ``a_cam`` to ``b_cam`` (camera
    frame, m) of ``radius`` m, in perspective: along the axis, the points ``radius`` to
    either side perpendicular to both the axis and the line of sight, projected through the
    camera model (so its width is true at every depth and the lens distortion bends it).
    The part nearer than ``_NEAR_M`` to the lens plane is clipped. None when nothing is in
    front."""
    near = _NEAR_M
    za, zb = float(a_cam[2]), float(b_cam[2])
    if za < near and zb < near:
        return None
    if za < near or zb < near:
        frac = (near - za) / (zb - za)
        clip = a_cam + frac * (b_cam - a_cam)
        a_cam, b_cam = (clip, b_cam) if za < near else (a_cam, clip)
    axis = b_cam - a_cam
    pts = a_cam + np.linspace(0.0, 1.0, 4 * n)[:, None] * axis
    # Keep the stretch near the field of view (the lens model is only valid there).
    xn, yn = pts[:, 0] / pts[:, 2], pts[:, 1] / pts[:, 2]
    view = (np.abs(xn) < cc.half_tan[0]) & (np.abs(yn) < cc.half_tan[1])
    if not view.any():
        return None
    idx = np.flatnonzero(view)
    lo, hi = max(int(idx[0]) - 1, 0), min(int(idx[-1]) + 1, len(pts) - 1)
    pts = pts[lo] + np.linspace(0.0, 1.0, n)[:, None] * (pts[hi] - pts[lo])
    axis = pts[-1] - pts[0]
    side = np.cross(axis, pts)
    norm = np.linalg.norm(side, axis=1, keepdims=True)
    side = side / np.where(norm > 0, norm, 1.0) * radius
    left, lok = cc.model.pixel_from_ray(pts + side)
    right, rok = cc.model.pixel_from_ray(pts - side)
    if not (lok.all() and rok.all()):
        return None
    return np.concatenate([left, right[::-1]])


def _draw_cylinder(
    img: np.ndarray,
    cc: _CamCache,
    a_cam: np.ndarray,
    b_cam: np.ndarray,
    radius: float,
    bgr: tuple[float, float, float],
    coverage: np.ndarray | None = None,
    *,
    round_start: bool = False,
) -> None:
    """Fill a cylinder's outline (its exact pixel coverage); also into ``coverage`` (float32,
    0..1) if given. ``round_start``: the end at ``a_cam`` is rounded like a capsule's
    (MuJoCo draws the rope as one), the disc a cord pointing at the lens shows end-on."""
    colour = tuple(float(min(255.0, max(0.0, c))) for c in bgr)
    outlines = [_cylinder_outline(cc, a_cam, b_cam, radius)]
    if round_start:
        outlines.append(_round_end_outline(cc, a_cam, radius))
    cov = union_coverage([_coverage(img, o) for o in outlines if o is not None])
    _paint(img, cov, colour)
    if coverage is not None:
        _add_cover(coverage, cov)


def _round_end_outline(cc: _CamCache, centre_cam: np.ndarray, radius: float) -> np.ndarray | None:
    """Image outline of a cylinder's rounded end: the silhouette of the ball of its radius
    at the end; None unless all of it is beyond the near clip of :func:`_cylinder_outline`
    (nearer, the clipped strip's end stands for it)."""
    if float(centre_cam[2]) - radius < _NEAR_M:
        return None
    rays = silhouette_rays(tuple(centre_cam), radius, _ROUND_END_POINTS)  # type: ignore[arg-type]
    if rays is None:
        return None
    uv, ok = cc.model.pixel_from_ray(np.array(rays))
    return uv if bool(ok.all()) else None


def _cable_ends(pose: _Pose, load: np.ndarray, load_size: float) -> tuple[np.ndarray, np.ndarray]:
    """The cable in the camera frame: from the attachment point (NED origin) to the top of
    the load (its surface point on the line to the attachment point)."""
    dist = float(np.linalg.norm(load))
    top = load * (1.0 - 0.5 * load_size / dist) if dist > load_size else load
    return pose.to_cam(np.zeros(3)), pose.to_cam(top)


def _leg_segments(scene: Scene) -> list[tuple[np.ndarray, np.ndarray]]:
    """Landing-gear legs, body FRD relative to the attachment point: two skids' struts
    hanging ``leg_length_m`` below the frame, ``leg_spread_m`` apart across, at +-0.09 m
    fore and aft; rotated to NED by the attitude."""
    if scene.leg_length_m <= 0:
        return []
    nb = np.array(m3_ned_from_body(scene.attitude.roll, scene.attitude.pitch, scene.attitude.yaw))
    out = []
    for x in (0.09, -0.09):
        for y in (0.5 * scene.leg_spread_m, -0.5 * scene.leg_spread_m):
            top = np.array([x, 0.6 * y, -0.02])
            foot = np.array([x, y, scene.leg_length_m])
            out.append((nb @ top, nb @ foot))
    return out


def _hide(
    load_vis: np.ndarray | None, load_box: tuple[int, int, int, int] | None, cover: np.ndarray
) -> None:
    """Take the image-sized coverage ``cover`` (float32, 0..1) of something nearer than the
    load out of the load's coverage ``load_vis`` (its box ``load_box``), in place."""
    if load_vis is None or load_box is None:
        return
    x0, y0, x1, y1 = load_box
    load_vis *= 1.0 - cover[y0:y1, x0:x1]


# ------------------------------------------------------------------------- render


def _motion_kernel(length: float, angle: float) -> np.ndarray:
    k = max(1, round(length))
    size = (k | 1) + 2  # odd, with a pixel of margin for the anti-aliased ends
    ker = np.zeros((size, size), np.float32)
    c = (size - 1) / 2.0
    dx, dy = 0.5 * (k - 1) * math.cos(angle), 0.5 * (k - 1) * math.sin(angle)
    p0 = (round((c - dx) * _SCALE), round((c - dy) * _SCALE))
    p1 = (round((c + dx) * _SCALE), round((c + dy) * _SCALE))
    cv2.line(ker, p0, p1, 1.0, 1, cv2.LINE_AA, SHIFT)
    return ker / ker.sum()


_NOISE_BANK: dict[tuple[int, int], list[np.ndarray]] = {}
_NOISE_UNIT = 16.0  # the bank holds N(0, 16^2) int16 noise, scaled down per frame
_NOISE_PAD = 32


def _add_noise(img: np.ndarray, sigma: float, seed: int) -> np.ndarray:
    """Gaussian noise of ``sigma`` grey levels: one of 4 cached N(0, 16^2) fields, at a
    seed-chosen offset, scaled by ``sigma / 16`` (per-frame cost ~1 ms instead of ~5)."""
    h, w = img.shape[:2]
    bank = _NOISE_BANK.get((h, w))
    if bank is None:
        bank = []
        for i in range(4):
            cv2.setRNGSeed(7919 + i)
            n = np.empty((h + _NOISE_PAD, w + _NOISE_PAD, 3), np.int16)
            cv2.randn(n, np.zeros(3), np.full(3, _NOISE_UNIT))
            bank.append(n)
        _NOISE_BANK[(h, w)] = bank
    rng = np.random.default_rng(seed)
    k, dy, dx = int(rng.integers(4)), int(rng.integers(_NOISE_PAD)), int(rng.integers(_NOISE_PAD))
    view = bank[k][dy : dy + h, dx : dx + w]
    return np.asarray(cv2.addWeighted(img, 1.0, view, sigma / _NOISE_UNIT, 0.0, dtype=cv2.CV_8U))


_VIGNETTE: dict[tuple[int, int, float], np.ndarray] = {}


def _vignette(w: int, h: int, strength: float) -> np.ndarray:
    """Relative illumination (h, w, 1): 1 - strength x (r / r_corner)^2."""
    key = (w, h, round(strength, 3))
    v = _VIGNETTE.get(key)
    if v is None:
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((xx - 0.5 * (w - 1)) ** 2 + (yy - 0.5 * (h - 1)) ** 2) / (0.25 * (w * w + h * h))
        v = (1.0 - strength * r2)[..., None].astype(np.float32)
        if len(_VIGNETTE) > 8:
            _VIGNETTE.clear()
        _VIGNETTE[key] = v
    return v


def blur_from_rate(
    rate_cam_rad_s: tuple[float, float, float], exposure_s: float, focal_px: float
) -> tuple[float, float]:
    """Motion blur (length px, angle rad in the image) of the camera turning at
    ``rate_cam_rad_s`` (about camera x, y, z) during ``exposure_s``: near the image centre a
    turn about camera y sweeps the scene along -x, a turn about x along +y."""
    du = -rate_cam_rad_s[1] * exposure_s * focal_px
    dv = rate_cam_rad_s[0] * exposure_s * focal_px
    return math.hypot(du, dv), math.atan2(dv, du)


def _imaging(img: np.ndarray, scene: Scene, cc: _CamCache) -> np.ndarray:
    """What the lens and the sensor do: vignetting, white balance, exposure, motion blur."""
    h, w = img.shape[:2]
    gains = np.array(scene.wb_gain_bgr, np.float32) * scene.exposure_gain
    if scene.vignette > 0 or (gains != 1.0).any():
        f = img.astype(np.float32) * gains[None, None, :]
        if scene.vignette > 0:
            f *= _vignette(w, h, scene.vignette)
        img = np.clip(f + 0.5, 0, 255).astype(np.uint8)
    length, angle = scene.blur_px, scene.blur_angle_rad
    if scene.rate_cam_rad_s is not None:
        length, angle = blur_from_rate(
            scene.rate_cam_rad_s, scene.exposure_s, 1.0 / max(cc.pix_angle, 1e-9)
        )
    if length >= 1.5:
        img = cv2.filter2D(img, -1, _motion_kernel(length, angle))
    return img


def sensor(img: np.ndarray, scene: Scene, cc: _CamCache) -> np.ndarray:
    """The camera after the optics, shared by both renderers: vignetting, white balance,
    exposure, motion blur, sensor noise, the JPEG round trip."""
    img = _imaging(img, scene, cc)
    if scene.noise_sigma > 0:
        img = _add_noise(img, scene.noise_sigma, scene.noise_seed)
    if scene.jpeg_quality is not None:
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, scene.jpeg_quality])
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        decoded = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        if decoded is None:
            raise RuntimeError("JPEG decoding failed")
        img = np.asarray(decoded)
    return img


def load_silhouette_area_px(
    cc: _CamCache, centre_cam: np.ndarray, diameter_m: float, *, clip: bool = False
) -> tuple[float, float]:
    """Area (px) of a spherical load's whole projected silhouette, and of its part inside
    the image (``clip``; else the same); (0, 0) when part of it is behind the camera."""
    rays = silhouette_rays(tuple(centre_cam), 0.5 * diameter_m, 64)  # type: ignore[arg-type]
    if rays is None:
        return 0.0, 0.0
    uv, ok = cc.model.pixel_from_ray(np.array(rays))
    if not ok.all():
        return 0.0, 0.0
    poly = uv.astype(np.float32)
    area = float(cv2.contourArea(poly))
    if not clip:
        return area, area
    w, h = cc.model.image_size
    frame = np.array(
        [[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]], np.float32
    )
    hull = cv2.convexHull(poly)
    inside, _ = cv2.intersectConvexConvex(hull, frame)
    return area, float(inside)


def scene_truth(scene: Scene, px: Any, fraction: float, cord_hidden: float) -> dict[str, Any]:
    """The truth a rendered frame carries (recording format, docs/design.md §4): the load
    centre's pixel (None out of view), its NED position, swing angles, the visible fraction
    (the share of its silhouette seen: in the image and hidden by nothing nearer, its own
    cord included) and the share only the cord hides. Both renderers write it."""
    sw = swing_from_load(scene.load_ned_m)
    return {
        "pixel": None if px is None else [px[0], px[1]],
        "load_ned_m": [float(v) for v in scene.load_ned_m],
        "swing_rad": [sw[0], sw[1]],
        "visible": fraction > 0.0,
        "visible_fraction": fraction,
        "cord_hidden_fraction": cord_hidden,
    }


def whole_in_view(truth: dict[str, Any]) -> bool:
    """Whether a frame shows the whole load but for its own cord: all of its silhouette in
    the image, nothing else over it, and at least ``SEEN_BESIDE_CORD`` of it seen (a thin cord
    across it, not the cord's end over it). The swing error is measured on these frames.
    Truth written before the cord counted (no ``cord_hidden_fraction``) reads as 0."""
    seen = float(truth.get("visible_fraction", 0.0))
    cord = float(truth.get("cord_hidden_fraction", 0.0))
    return seen + cord >= WHOLE_FRACTION and seen >= SEEN_BESIDE_CORD


def render(scene: Scene, cfg: Config) -> tuple[np.ndarray, dict[str, Any]]:
    """Render ``scene`` through ``cfg``'s camera and mount; returns the BGR uint8 image and
    the truth ``{"pixel", "load_ned_m", "swing_rad", "visible", "visible_fraction"}``."""
    cc = camera_cache(cfg.camera)
    model = cc.model
    w, h = model.image_size
    att = scene.attitude
    g = resolve_gimbal(att, cfg.mount, scene.gimbal_rad)
    pose = _Pose(
        r_nc=np.array(m3_ned_from_camera(att, cfg.mount, cfg.camera, g)),
        o=np.array(camera_position_ned(att, cfg.mount)),
        h=scene.height_above_ground_m,
        vne=scene.vehicle_ne_m,
    )
    if pose.o[2] >= pose.h:
        raise ValueError(f"the camera is not above the ground (height {pose.h} m)")
    load = np.array(scene.load_ned_m, dtype=np.float64)
    load_size = scene.load_diameter_m or cfg.load.diameter_m

    img = _ground(cc, pose, scene.ground_seed)
    if scene.ground_gain != 1.0:
        img = cv2.convertScaleAbs(img, alpha=scene.ground_gain)
    if scene.patches:
        _draw_patches(img, cc, pose, scene.patches)
    if scene.shadows and scene.ambient < 1.0:
        _draw_shadows(img, cc, pose, _shadow_polys(scene, pose, load_size), scene.ambient)

    solids = [
        _Solid(
            pose.to_cam(load),
            load_size,
            scene.load_shape,
            scene.load_bgr,
            scene.load_yaw_rad,
            True,
            scene.load_gloss,
            scene.load_shininess,
        )
    ]
    for ob in scene.objects:
        rel = np.array([ob.ned_m[0] - pose.vne[0], ob.ned_m[1] - pose.vne[1], ob.ned_m[2]])
        solids.append(_Solid(pose.to_cam(rel), ob.size_m, ob.shape, ob.bgr, ob.yaw_rad, False))
    solids.sort(key=lambda s: -float(np.linalg.norm(s.centre_cam)))
    sun_cam = pose.r_nc.T @ np.array(scene.sun_dir_ned())

    load_area = 0.0
    load_vis: np.ndarray | None = None
    load_box: tuple[int, int, int, int] | None = None
    for s in solids:
        outline, all_front = _silhouette(cc, pose, s, 64 if s.is_load else 24)
        if outline is None or s.centre_cam[2] <= 0:
            continue
        if s.is_load and all_front:
            load_area = float(cv2.contourArea(outline.astype(np.float32)))
        box = _bbox(outline, w, h) if all_front else (0, 0, w, h)
        if box is None:
            continue
        cov, shade, spec = _shade_solid(cc, pose, s, box, sun_cam, scene.ambient)
        x0, y0, x1, y1 = box
        sub = img[y0:y1, x0:x1].astype(np.float32)
        colour = np.array(s.bgr, np.float32)[None, None, :] * shade[..., None] + spec[..., None]
        sub += cov[..., None] * (colour - sub)
        img[y0:y1, x0:x1] = np.clip(sub + 0.5, 0, 255).astype(np.uint8)
        if s.is_load:
            load_vis, load_box = cov.copy(), box
        elif load_vis is not None and load_box is not None:  # a nearer object hides the load
            ix0, iy0 = max(x0, load_box[0]), max(y0, load_box[1])
            ix1, iy1 = min(x1, load_box[2]), min(y1, load_box[3])
            if ix0 < ix1 and iy0 < iy1:
                lv = load_vis[
                    iy0 - load_box[1] : iy1 - load_box[1], ix0 - load_box[0] : ix1 - load_box[0]
                ]
                lv *= 1.0 - cov[iy0 - y0 : iy1 - y0, ix0 - x0 : ix1 - x0]

    # The cable lies between the camera and the load (the attachment point is above it):
    # drawn over the load, and it hides what it covers (a thin cord across the ball a few
    # per cent, its top end seen end-on from beside the attachment point all of it). The
    # legs are nearer still and hide part of the load.
    uncovered = load_vis.copy() if load_vis is not None else None  # by all but the cord
    if scene.cable:
        a_cam, b_cam = _cable_ends(pose, load, load_size)
        rgb = scene.cable_rgb or tuple(cfg.load.cable_rgb)
        lit = scene.ambient + (1.0 - scene.ambient) * 0.8
        bgr = (rgb[2] * lit, rgb[1] * lit, rgb[0] * lit)
        diameter = scene.cable_diameter_m or cfg.load.cable_diameter_m
        cord = np.zeros((h, w), np.float32)
        _draw_cylinder(img, cc, a_cam, b_cam, 0.5 * diameter, bgr, cord, round_start=True)
        _hide(load_vis, load_box, cord)
    legs = _leg_segments(scene)
    if legs:
        hidden = np.zeros((h, w), np.float32)
        for top, foot in legs:
            leg = (float(scene.leg_bgr[0]), float(scene.leg_bgr[1]), float(scene.leg_bgr[2]))
            _draw_cylinder(img, cc, pose.to_cam(top), pose.to_cam(foot), 0.008, leg, hidden)
        _hide(load_vis, load_box, hidden)
        _hide(uncovered, load_box, hidden)
    img = sensor(img, scene, cc)

    px = pixel_from_load(scene.load_ned_m, Rig.from_config(cfg, model), att, g)
    vis_sum = float(load_vis.sum()) if load_vis is not None else 0.0
    uncovered_sum = float(uncovered.sum()) if uncovered is not None else 0.0
    if load_area <= 0.0:
        load_area = uncovered_sum
    fraction = cord_share = 0.0
    if load_area > 0 and px is not None:
        fraction = min(1.0, vis_sum / load_area)
        cord_share = max(0.0, min(1.0, uncovered_sum / load_area) - fraction)
    return img, scene_truth(scene, px, fraction, cord_share)


__all__ = [
    "SKY_BGR",
    "camera_cache",
    "load_silhouette_area_px",
    "render",
    "scene_truth",
    "sensor",
    "whole_in_view",
]
