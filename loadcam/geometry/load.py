"""Pixel <-> load position (pure math, no cv2).

The load position is the vector from the cable attachment point to the load centre, NED, m
(docs/design.md §2). The camera sits at ``mount.camera_from_attachment_m`` (body FRD) from the
attachment point. A pixel's ray from the camera is intersected exactly with the sphere of
radius ``load.cable_length_m`` around the attachment point, taking the far (lower)
intersection: with the camera inside the sphere that is the only one ahead of the camera.

``swing_rad = [atan2(e, d), atan2(n, d)]``: the tilt about north (positive when the load
hangs east of the attachment point) and about east (positive when it hangs north).

The per-frame functions take a :class:`Rig` (the camera model, its mounting and the load's
geometry, built once from the config) and use plain floats (see
:mod:`loadcam.geometry.rotations`) so one pixel costs a few µs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from loadcam.config import CameraConfig, Config, MountConfig
from loadcam.geometry.camera import CameraModel, camera_from_config
from loadcam.geometry.mount import camera_position_ned, m3_ned_from_camera
from loadcam.geometry.rotations import V3, m3_apply, m3_apply_t
from loadcam.types import Attitude

# The cord's image starts no nearer the lens than this (the lens model is not valid there).
_CORD_NEAR_M = 0.02


@dataclass(frozen=True)
class Rig:
    """What the pixel <-> load maths needs: the camera model, how the camera is mounted
    (the ``mount`` section, and the ``camera`` section for its rotation about the optical
    axis) and the load's geometry. Build it once with :meth:`from_config`."""

    camera: CameraModel
    mount: MountConfig
    camera_cfg: CameraConfig
    cable_length_m: float
    load_diameter_m: float

    @classmethod
    def from_config(cls, cfg: Config, camera: CameraModel | None = None) -> Rig:
        """The rig of ``cfg``; ``camera`` overrides the model built from ``cfg.camera``."""
        return cls(
            camera=camera_from_config(cfg.camera) if camera is None else camera,
            mount=cfg.mount,
            camera_cfg=cfg.camera,
            cable_length_m=cfg.load.cable_length_m,
            load_diameter_m=cfg.load.diameter_m,
        )


@dataclass(frozen=True)
class LoadEstimate:
    """The load seen in one pixel: ``valid`` with the load vector (NED, m) and the swing
    angles (rad), or not valid with a one-line ``reason`` (never NaN)."""

    valid: bool
    load_ned_m: tuple[float, float, float] | None = None
    swing_rad: tuple[float, float] | None = None
    reason: str = ""

    def __post_init__(self) -> None:
        if self.valid and (self.load_ned_m is None or self.swing_rad is None):
            raise ValueError("a valid LoadEstimate needs load_ned_m and swing_rad")
        if not self.valid and not self.reason:
            raise ValueError("an invalid LoadEstimate needs a reason")


def swing_from_load(load_ned_m: Sequence[float]) -> tuple[float, float]:
    """``[atan2(e, d), atan2(n, d)]`` of a load vector (rad)."""
    n, e, d = float(load_ned_m[0]), float(load_ned_m[1]), float(load_ned_m[2])
    return math.atan2(e, d), math.atan2(n, d)


def load_from_swing(
    swing_rad: Sequence[float], cable_length_m: float
) -> tuple[float, float, float]:
    """The load vector (below the attachment point) with the given swing angles."""
    ta, tb = math.tan(float(swing_rad[0])), math.tan(float(swing_rad[1]))
    d = cable_length_m / math.sqrt(1.0 + ta * ta + tb * tb)
    return d * tb, d * ta, d


def load_from_pixel(
    pixel: Sequence[float],
    rig: Rig,
    attitude: Attitude,
    gimbal_rad: Sequence[float] | None = None,
) -> LoadEstimate:
    """The load vector whose centre projects to ``pixel`` (u, v).

    ``gimbal_rad`` (camera relative to body, rad) overrides ``rig.mount.gimbal``'s angles.
    Invalid, with a reason: a non-finite pixel, a pixel outside the image, a ray that misses
    the cable sphere, an intersection above the attachment point.
    """
    u, v = float(pixel[0]), float(pixel[1])
    if not (math.isfinite(u) and math.isfinite(v)):
        return LoadEstimate(False, reason=f"pixel is not finite: ({u}, {v})")
    camera = rig.camera
    if not camera.in_image(u, v):
        w, h = camera.image_size
        return LoadEstimate(False, reason=f"pixel ({u:.1f}, {v:.1f}) is outside the {w}x{h} image")
    r_cam = camera.ray_from_pixel1(u, v)
    nc = m3_ned_from_camera(attitude, rig.mount, rig.camera_cfg, gimbal_rad)
    dn, de, dd = m3_apply(nc, r_cam)
    on, oe, od = camera_position_ned(attitude, rig.mount)
    length = rig.cable_length_m
    # |o + t d|^2 = L^2 with |d| = 1:  t^2 + 2 b t + c = 0
    b = on * dn + oe * de + od * dd
    c = on * on + oe * oe + od * od - length * length
    disc = b * b - c
    if disc < 0.0:
        return LoadEstimate(False, reason="the pixel's ray misses the cable-length sphere")
    t = -b + math.sqrt(disc)
    if t <= 0.0:
        return LoadEstimate(False, reason="the cable-length sphere is behind the camera")
    ln, le, ld = on + t * dn, oe + t * de, od + t * dd
    if ld <= 0.0:
        return LoadEstimate(
            False,
            reason=f"the ray meets the cable sphere above the attachment point (d={ld:.3f} m)",
        )
    return LoadEstimate(True, (ln, le, ld), (math.atan2(le, ld), math.atan2(ln, ld)), "")


def thesis_load_from_pixel(
    pixel: Sequence[float], rig: Rig, attitude: Attitude
) -> tuple[float, float, float]:
    """The thesis' estimate, literally (Vargas 2017, eqs 7.28-7.33), for comparison:
    ``phi = K Px``, ``theta = K Py`` (K = diagonal FOV / diagonal pixels, P from the image
    centre), ``Gamma_C = L [sin phi, sin theta, cos phi cos theta]`` taken as the load
    vector from the camera, which is assumed to sit at the attachment point with a level
    gimbal, rotated into NED by yaw only (eq 7.30, in loadcam's frames: the default mount
    then the vehicle's heading). Note ``|Gamma_C| != L`` off-centre (e.g. +1.4 % at
    phi = theta = 20°) and the camera offset and any residual tilt are ignored."""
    w, h = int(rig.camera_cfg.image_size[0]), int(rig.camera_cfg.image_size[1])
    k = math.radians(rig.camera_cfg.diagonal_fov_deg) / math.hypot(w, h)
    phi = k * (float(pixel[0]) - (w - 1) / 2.0)
    theta = k * (float(pixel[1]) - (h - 1) / 2.0)
    length = rig.cable_length_m
    g_cam = (
        length * math.sin(phi),
        length * math.sin(theta),
        length * math.cos(phi) * math.cos(theta),
    )
    level = Attitude(0.0, 0.0, attitude.yaw)
    nc = m3_ned_from_camera(level, rig.mount, rig.camera_cfg, (0.0, 0.0))
    n, e, d = m3_apply(nc, g_cam)
    return n, e, d


def load_in_camera(
    load_ned_m: Sequence[float],
    rig: Rig,
    attitude: Attitude,
    gimbal_rad: Sequence[float] | None = None,
) -> V3:
    """The load centre in the camera frame, m."""
    on, oe, od = camera_position_ned(attitude, rig.mount)
    rel = (float(load_ned_m[0]) - on, float(load_ned_m[1]) - oe, float(load_ned_m[2]) - od)
    return m3_apply_t(m3_ned_from_camera(attitude, rig.mount, rig.camera_cfg, gimbal_rad), rel)


def pixel_from_load(
    load_ned_m: Sequence[float],
    rig: Rig,
    attitude: Attitude,
    gimbal_rad: Sequence[float] | None = None,
) -> tuple[float, float] | None:
    """The pixel (u, v) where the load centre projects, or None when it is behind the camera
    (or beyond the distortion model's valid range). The pixel may lie outside the image."""
    x, y, z = load_in_camera(load_ned_m, rig, attitude, gimbal_rad)
    u, v, ok = rig.camera.pixel_from_ray1(x, y, z)
    return (u, v) if ok else None


def _perpendiculars(c: V3) -> tuple[V3, V3]:
    """Two unit vectors perpendicular to the unit vector ``c`` and to each other."""
    x, y, z = c
    a = (1.0, 0.0, 0.0) if abs(x) < 0.9 else (0.0, 1.0, 0.0)
    p = (y * a[2] - z * a[1], z * a[0] - x * a[2], x * a[1] - y * a[0])
    n = math.sqrt(p[0] ** 2 + p[1] ** 2 + p[2] ** 2)
    p = (p[0] / n, p[1] / n, p[2] / n)
    q = (y * p[2] - z * p[1], z * p[0] - x * p[2], x * p[1] - y * p[0])
    return p, q


def silhouette_rays(centre_cam: V3, radius_m: float, n: int) -> list[V3] | None:
    """``n`` unit rays (camera frame) grazing a sphere of ``radius_m`` at ``centre_cam``:
    the boundary of its silhouette. None when the camera is inside the sphere."""
    cx, cy, cz = centre_cam
    dist = math.sqrt(cx * cx + cy * cy + cz * cz)
    if dist <= radius_m:
        return None
    c = (cx / dist, cy / dist, cz / dist)
    sa = radius_m / dist
    ca = math.sqrt(1.0 - sa * sa)
    p, q = _perpendiculars(c)
    rays = []
    for i in range(n):
        phi = 2.0 * math.pi * i / n
        cp, sp = math.cos(phi) * sa, math.sin(phi) * sa
        rays.append(
            (
                c[0] * ca + p[0] * cp + q[0] * sp,
                c[1] * ca + p[1] * cp + q[1] * sp,
                c[2] * ca + p[2] * cp + q[2] * sp,
            )
        )
    return rays


def expected_radius_px(
    rig: Rig,
    attitude: Attitude,
    gimbal_rad: Sequence[float] | None = None,
    load_ned_m: Sequence[float] | None = None,
) -> float:
    """Apparent radius (px) of the load (a sphere of ``load_diameter_m``) at ``load_ned_m``,
    default straight below the attachment point at the cable length: the mean distance from
    the centre's projection to 8 points of the projected silhouette (so distortion and
    obliquity are included). 0.0 when the load is behind the camera."""
    camera = rig.camera
    where = (0.0, 0.0, rig.cable_length_m) if load_ned_m is None else load_ned_m
    c = load_in_camera(where, rig, attitude, gimbal_rad)
    cu, cv, ok = camera.pixel_from_ray1(*c)
    rays = silhouette_rays(c, 0.5 * rig.load_diameter_m, 8)
    if not ok or rays is None:
        return 0.0
    total = 0.0
    for r in rays:
        u, v, ok_r = camera.pixel_from_ray1(*r)
        if not ok_r:
            return 0.0
        total += math.hypot(u - cu, v - cv)
    return total / len(rays)


def cord_pixels(
    load_ned_m: Sequence[float],
    rig: Rig,
    attitude: Attitude,
    gimbal_rad: Sequence[float] | None,
    diameter_m: float,
    reach_px: float,
    n: int = 24,
) -> list[tuple[float, float, float]] | None:
    """The cord's image for a load at ``load_ned_m``: ``n`` points (u, v, width px) along
    the cord from the top of the load towards the attachment point (NED origin), out to
    about ``reach_px`` from the load's pixel. The points are spaced evenly in 1 / depth,
    so evenly in the image (a line's image is affine in 1 / depth); the width is the
    cord's ``diameter_m`` at that depth. None when the load or the cord's first stretch
    does not project (behind the camera, beyond the lens model)."""
    load = [float(x) for x in load_ned_m]
    dist = math.sqrt(load[0] ** 2 + load[1] ** 2 + load[2] ** 2)
    if dist <= 0.5 * rig.load_diameter_m:
        return None
    top = [x * (1.0 - 0.5 * rig.load_diameter_m / dist) for x in load]
    a = load_in_camera((0.0, 0.0, 0.0), rig, attitude, gimbal_rad)
    b = load_in_camera(top, rig, attitude, gimbal_rad)
    near = max(a[2], _CORD_NEAR_M)
    if b[2] <= near:
        return None
    camera = rig.camera

    def at_depth(z: float) -> tuple[float, float, float] | None:
        t = (z - b[2]) / (a[2] - b[2])  # 0 at the load's top, 1 at the attachment
        p = (b[0] + t * (a[0] - b[0]), b[1] + t * (a[1] - b[1]), z)
        u, v, ok = camera.pixel_from_ray1(*p)
        # the width: a point one cord diameter to the side (along the image's x axis)
        us, _vs, ok_s = camera.pixel_from_ray1(p[0] + diameter_m, p[1], z)
        return (u, v, abs(us - u)) if ok and ok_s else None

    start, mid = at_depth(b[2]), at_depth(0.5 * (b[2] + near))
    if start is None or mid is None:
        return None
    # image distance per unit of 1 / depth, from the load's top to the midpoint
    rate = math.hypot(mid[0] - start[0], mid[1] - start[1]) / (2.0 / (b[2] + near) - 1.0 / b[2])
    w_far = min(1.0 / near, 1.0 / b[2] + reach_px / rate) if rate > 0 else 1.0 / near
    out = []
    for i in range(n):
        w = 1.0 / b[2] + (w_far - 1.0 / b[2]) * i / (n - 1)
        p = at_depth(1.0 / w)
        if p is None:
            break
        out.append(p)
    return out if len(out) >= 2 else None
