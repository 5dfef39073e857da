"""Camera models: pixel <-> ray in the OpenCV camera frame (pure numpy, no cv2).

Camera frame: x right in the image, y down in the image, z along the optical axis.
Pixels ``(u, v)``: u right, v down, origin at the centre of the top-left pixel.

Two models, built by :func:`camera_from_config`:

``pinhole``
    Calibrated intrinsics ``K`` and OpenCV's distortion model (k1 k2 p1 p2 [k3 [k4 k5 k6
    [s1 s2 s3 s4]]]), forward projection written out exactly as ``cv2.projectPoints`` does
    it; the inverse (``ray_from_pixel``) is Newton's method on the analytic Jacobian,
    started from a cached per-pixel table, converged to ~1e-12 in normalised coordinates.
    The tilted-sensor terms (tauX, tauY, coefficients 13-14) are not supported, nor is a
    calibration that folds back within the image (``r2_limit``: rays beyond the fold are
    flagged; :func:`camera_from_config` refuses one whose fold leaves image corners without
    a ray).
``fov_linear``
    The thesis' model (Vargas 2017, eqs 7.28-7.29, 7.33): the angles to the optical axis
    are ``phi = K * (u - u0)``, ``theta = K * (v - v0)`` with ``K = FOV / diagonal pixels``,
    and the direction is ``[sin phi, sin theta, cos phi cos theta]`` (normalised here).
    Kept as a comparison model; it ignores the calibration.

Both accept one point or an array of points (``(..., 2)`` pixels, ``(..., 3)`` rays). The
scalar methods (``ray_from_pixel1``, ``pixel_from_ray1``) are the per-frame path: plain
floats, no numpy.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from loadcam.config import CameraConfig, ConfigError

_EPS_Z = 1e-9
_NEWTON_ITERS = 30
_NEWTON_TOL = 1e-13
_BACKTRACK = 40  # step halvings before Newton gives up
_START_FRAC = 0.98  # Newton starts at most this far (in r^2) out to the fold-back


@dataclass(frozen=True)
class _Dist:
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0
    k4: float = 0.0
    k5: float = 0.0
    k6: float = 0.0
    s1: float = 0.0
    s2: float = 0.0
    s3: float = 0.0
    s4: float = 0.0

    @functools.cached_property
    def zero(self) -> bool:
        # Cached: asked on every per-frame projection, and the coefficients never change.
        return all(getattr(self, f) == 0.0 for f in self.__dataclass_fields__)


def _distort(x: Any, y: Any, d: _Dist) -> tuple[Any, Any]:
    """OpenCV's distortion of normalised coordinates (floats or arrays alike)."""
    r2 = x * x + y * y
    r4 = r2 * r2
    rad = (1.0 + d.k1 * r2 + d.k2 * r4 + d.k3 * r4 * r2) / (
        1.0 + d.k4 * r2 + d.k5 * r4 + d.k6 * r4 * r2
    )
    xy = x * y
    xd = x * rad + 2.0 * d.p1 * xy + d.p2 * (r2 + 2.0 * x * x) + d.s1 * r2 + d.s2 * r4
    yd = y * rad + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * xy + d.s3 * r2 + d.s4 * r4
    return xd, yd


def _distort_jac(x: Any, y: Any, d: _Dist) -> tuple[Any, Any, Any, Any, Any, Any]:
    """Distorted coordinates and their Jacobian ``d(xd, yd) / d(x, y)``."""
    r2 = x * x + y * y
    r4 = r2 * r2
    num = 1.0 + d.k1 * r2 + d.k2 * r4 + d.k3 * r4 * r2
    den = 1.0 + d.k4 * r2 + d.k5 * r4 + d.k6 * r4 * r2
    dnum = d.k1 + 2.0 * d.k2 * r2 + 3.0 * d.k3 * r4
    dden = d.k4 + 2.0 * d.k5 * r2 + 3.0 * d.k6 * r4
    rad = num / den
    drad = (dnum * den - num * dden) / (den * den)  # d rad / d r2
    xy = x * y
    sx = d.s1 + 2.0 * d.s2 * r2  # d(s1 r2 + s2 r4) / d r2
    sy = d.s3 + 2.0 * d.s4 * r2
    xd = x * rad + 2.0 * d.p1 * xy + d.p2 * (r2 + 2.0 * x * x) + d.s1 * r2 + d.s2 * r4
    yd = y * rad + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * xy + d.s3 * r2 + d.s4 * r4
    j00 = rad + 2.0 * x * x * drad + 2.0 * d.p1 * y + 6.0 * d.p2 * x + 2.0 * x * sx
    j01 = 2.0 * x * y * drad + 2.0 * d.p1 * x + 2.0 * d.p2 * y + 2.0 * y * sx
    j10 = 2.0 * x * y * drad + 2.0 * d.p1 * x + 2.0 * d.p2 * y + 2.0 * x * sy
    j11 = rad + 2.0 * y * y * drad + 6.0 * d.p1 * y + 2.0 * d.p2 * x + 2.0 * y * sy
    return xd, yd, j00, j01, j10, j11


_FOLD_ANGLES = 360  # directions sampled when looking for the fold-back
_FOLD_RADII = 1001  # radii per direction up to r_max (denser near the axis), then bisection
_FOLD_BISECT = 40
# The smallest Jacobian determinant (the local area scale relative to the image centre)
# counted as one-to-one: a lens that squeezes the view a hundredfold is folding for all
# practical purposes, and the margin keeps the sampled search safe (between samples a
# smooth determinant would have to dip from above it to below zero to be missed).
_DET_MIN = 0.01
_RIM_POINTS = 2049  # points on the fold circle's image when checking it covers the image
# The image border must lie this much (relative radius) inside the fold circle's image.
_FOLD_MARGIN = 1e-4


def _det_jac(x: Any, y: Any, d: _Dist) -> Any:
    _, _, j00, j01, j10, j11 = _distort_jac(x, y, d)
    return j00 * j11 - j01 * j10


# Cached per distortion (a frozen, hashable value): the search below costs ~37 ms, and a
# camera is built for every Tracker (the accuracy benchmark builds one per scene, from a
# handful of lenses). The result depends on the coefficients alone.
@functools.lru_cache(maxsize=64)
def _radial_limit_r2(d: _Dist, r_max: float = 10.0) -> float:
    """The largest r^2 (undistorted, normalised) up to which the distortion stays locally
    one-to-one: the Jacobian determinant of ``_distort`` is at least ``_DET_MIN`` on the
    whole disc. Beyond it the mapping folds back (for radial terms alone: the distorted
    radius ``r * rad(r^2)`` stops growing) and far-off points would land inside the image.
    The disc is sampled along ``_FOLD_ANGLES`` directions, the first fold on each refined
    by bisection; the tangential and thin-prism terms count as well as the radial ones."""
    if d.zero:
        return r_max * r_max
    th = np.linspace(0.0, 2.0 * math.pi, _FOLD_ANGLES, endpoint=False)
    c, s = np.cos(th), np.sin(th)
    r = r_max * np.linspace(0.0, 1.0, _FOLD_RADII) ** 2  # finer near the axis
    with np.errstate(all="ignore"):
        det = _det_jac(r[None, :] * c[:, None], r[None, :] * s[:, None], d)
    bad = ~(det >= _DET_MIN)  # also NaN / inf (a rational model's denominator passing zero)
    fold = bad.any(axis=1)
    if not fold.any():
        return r_max * r_max
    first = np.argmax(bad[fold], axis=1)
    if (first == 0).any():
        return 0.0
    lo, hi = r[first - 1], r[first]
    cc, ss = c[fold], s[fold]
    for _ in range(_FOLD_BISECT):
        mid = 0.5 * (lo + hi)
        with np.errstate(all="ignore"):
            ok = _det_jac(mid * cc, mid * ss, d) >= _DET_MIN
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return float(np.min(lo) ** 2)


def _one_to_one_problem(cam: PinholeCamera) -> str | None:
    """Why ``cam``'s distortion does not map the disc ``r^2 <= r2_limit`` one-to-one onto a
    region covering the whole image, or None when it does.

    Inside the disc the Jacobian determinant is positive (``_radial_limit_r2``); if the
    image of the disc's rim is a simple closed curve, the mapping is one-to-one on the disc
    (a local homeomorphism that is one-to-one on the boundary of a disc is one-to-one), so
    it is enough that the rim's image is star-shaped about the axis and that the image
    border (pixel centres +- half a pixel) lies inside it. Then every pixel has exactly one
    ray inside the disc, which is where ``ray_from_pixel`` looks for it."""
    d = cam.dist
    if d.zero:
        return None
    r_lim = math.sqrt(cam.r2_limit)
    deg = math.degrees(math.atan(r_lim))
    fold = f"it folds back at r = {r_lim:.3f} (normalised, {deg:.1f} deg off-axis)"
    th = np.linspace(0.0, 2.0 * math.pi, _RIM_POINTS)
    with np.errstate(all="ignore"):
        xb, yb = _distort(r_lim * np.cos(th), r_lim * np.sin(th), d)
    phi = np.unwrap(np.arctan2(yb, xb))
    rho = np.hypot(xb, yb)
    turns = (phi[-1] - phi[0]) / (2.0 * math.pi)
    if not (np.isfinite(rho).all() and (np.diff(phi) > 0.0).all() and abs(turns - 1.0) < 1e-6):
        return f"{fold} and the image of that circle is not star-shaped about the optical axis"
    w, h = cam.image_size
    n = 256  # points per image edge, corners included
    us = np.linspace(-0.5, w - 0.5, n)
    vs = np.linspace(-0.5, h - 0.5, n)
    u = np.concatenate([us, us, np.full(n, -0.5), np.full(n, w - 0.5)])
    v = np.concatenate([np.full(n, -0.5), np.full(n, h - 0.5), vs, vs])
    yd = (v - cam.cy) / cam.fy
    xd = (u - cam.cx - cam.skew * yd) / cam.fx
    ang = np.mod(np.arctan2(yd, xd) - phi[0], 2.0 * math.pi) + phi[0]
    reach = np.interp(ang, phi, rho)  # the farthest distorted radius in that direction
    ratio = np.hypot(xd, yd) / reach
    i = int(np.argmax(ratio))
    if ratio[i] <= 1.0 - _FOLD_MARGIN:
        return None
    return (
        f"{fold}, where the distorted radius reaches only {reach[i]:.3f}, but the image"
        f" border at pixel ({u[i]:.1f}, {v[i]:.1f}) is at distorted radius"
        f" {math.hypot(xd[i], yd[i]):.3f}"
    )


class CameraModel:
    """Common interface of the camera models (see the module docstring)."""

    model: str
    image_size: tuple[int, int]  # (width, height)

    def ray_from_pixel1(self, u: float, v: float) -> tuple[float, float, float]:
        raise NotImplementedError

    def pixel_from_ray1(self, x: float, y: float, z: float) -> tuple[float, float, bool]:
        raise NotImplementedError

    def ray_from_pixel(self, uv: Any) -> np.ndarray:
        """Pixels ``(..., 2)`` to unit rays ``(..., 3)`` in the camera frame."""
        raise NotImplementedError

    def pixel_from_ray(self, xyz: Any) -> tuple[np.ndarray, np.ndarray]:
        """Rays or points ``(..., 3)`` in the camera frame (any length) to pixels
        ``(..., 2)`` and a bool ``(...)`` array that is False where the point is behind the
        camera (z <= 0) or outside the model's valid range; pixels are finite everywhere."""
        raise NotImplementedError

    def in_image(self, u: float, v: float) -> bool:
        """True when ``(u, v)`` lies on the sensor (within half a pixel of the outer centres)."""
        w, h = self.image_size
        return -0.5 <= u <= w - 0.5 and -0.5 <= v <= h - 0.5

    def pixel_grid_rays(self) -> np.ndarray:
        """Unit rays of every pixel centre, ``(h, w, 3)`` float64, computed once and cached."""
        cached: np.ndarray | None = getattr(self, "_grid_rays", None)
        if cached is None:
            w, h = self.image_size
            uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
            cached = self.ray_from_pixel(np.stack([uu, vv], axis=-1))
            cached.setflags(write=False)
            self._grid_rays = cached
        return cached


@dataclass(eq=False)
class PinholeCamera(CameraModel):
    """Calibrated pinhole camera with OpenCV distortion."""

    fx: float
    fy: float
    cx: float
    cy: float
    skew: float
    dist: _Dist
    image_size: tuple[int, int]
    model: str = "pinhole"
    r2_limit: float = field(init=False)

    def __post_init__(self) -> None:
        self.r2_limit = _radial_limit_r2(self.dist)
        self._table: tuple[np.ndarray, np.ndarray] | None = None

    # ---------------------------------------------------------------- scalar path

    def _undistort1(self, xd: float, yd: float, x: float, y: float) -> tuple[float, float, bool]:
        """Newton's method for ``_distort(x, y) = (xd, yd)`` from ``(x, y)``, kept inside the
        one-to-one disc ``r^2 < r2_limit``: a step that leaves it or does not reduce the
        residual is halved (the Newton step is always a descent direction of the residual
        where the Jacobian is regular, so halving ends)."""
        d, lim = self.dist, self.r2_limit
        r2 = x * x + y * y
        if r2 >= _START_FRAC * lim:
            s = math.sqrt(_START_FRAC * lim / r2)
            x, y = x * s, y * s
        fx_, fy_, j00, j01, j10, j11 = _distort_jac(x, y, d)
        ex, ey = fx_ - xd, fy_ - yd
        for _ in range(_NEWTON_ITERS):
            det = j00 * j11 - j01 * j10
            if not det > 0.0:
                break
            dx = (j11 * ex - j01 * ey) / det
            dy = (j00 * ey - j10 * ex) / det
            if abs(dx) + abs(dy) < _NEWTON_TOL:
                return x - dx, y - dy, True
            e2 = ex * ex + ey * ey
            t = 1.0
            for _ in range(_BACKTRACK):
                nx, ny = x - t * dx, y - t * dy
                if nx * nx + ny * ny < lim:
                    fx_, fy_, j00, j01, j10, j11 = _distort_jac(nx, ny, d)
                    nex, ney = fx_ - xd, fy_ - yd
                    if nex * nex + ney * ney <= e2:
                        break
                t *= 0.5
            else:
                return x, y, False
            x, y, ex, ey = nx, ny, nex, ney
        return x, y, False

    def _table_start(self, u: float, v: float) -> tuple[float, float]:
        """Undistorted normalised coordinates of the nearest pixel centre (Newton's start)."""
        if self._table is None:
            grid = self.pixel_grid_rays()
            self._table = (grid[..., 0] / grid[..., 2], grid[..., 1] / grid[..., 2])
        w, h = self.image_size
        iu = min(max(round(u), 0), w - 1)
        iv = min(max(round(v), 0), h - 1)
        return float(self._table[0][iv, iu]), float(self._table[1][iv, iu])

    def ray_from_pixel1(self, u: float, v: float) -> tuple[float, float, float]:
        yd = (v - self.cy) / self.fy
        xd = (u - self.cx - self.skew * yd) / self.fx
        if self.dist.zero:
            x, y = xd, yd
        else:
            x, y, converged = self._undistort1(xd, yd, xd, yd)
            if not converged:  # strong distortion: start from the cached per-pixel table
                x0, y0 = self._table_start(u, v)
                x, y, _ = self._undistort1(xd, yd, x0, y0)
        n = math.sqrt(x * x + y * y + 1.0)
        return x / n, y / n, 1.0 / n

    def pixel_from_ray1(self, x: float, y: float, z: float) -> tuple[float, float, bool]:
        ok = z > _EPS_Z
        zz = z if ok else _EPS_Z
        xn, yn = x / zz, y / zz
        r2 = xn * xn + yn * yn
        if r2 > self.r2_limit:
            ok = False
            s = math.sqrt(self.r2_limit / r2)
            xn, yn = xn * s, yn * s
        if not self.dist.zero:
            xn, yn = _distort(xn, yn, self.dist)
        return self.fx * xn + self.skew * yn + self.cx, self.fy * yn + self.cy, ok

    # ---------------------------------------------------------------- array path

    def ray_from_pixel(self, uv: Any) -> np.ndarray:
        p = np.asarray(uv, dtype=np.float64)
        if p.shape[-1:] != (2,):
            raise ValueError(f"pixels must have shape (..., 2), got {p.shape}")
        yd = (p[..., 1] - self.cy) / self.fy
        xd = (p[..., 0] - self.cx - self.skew * yd) / self.fx
        if self.dist.zero:
            x, y = xd, yd
        else:
            x, y = self._undistort(xd.ravel(), yd.ravel())
            x, y = x.reshape(xd.shape), y.reshape(xd.shape)
        n = np.sqrt(x * x + y * y + 1.0)
        return np.stack([x / n, y / n, 1.0 / n], axis=-1)

    def _undistort(self, xd: np.ndarray, yd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``_undistort1`` on flat arrays, started from the distorted coordinates."""
        d, lim = self.dist, self.r2_limit
        r2 = xd * xd + yd * yd
        s = np.sqrt(_START_FRAC * lim / np.maximum(r2, _START_FRAC * lim))
        x, y = xd * s, yd * s
        with np.errstate(all="ignore"):  # trial steps may overflow; they are then refused
            fx_, fy_, j00, j01, j10, j11 = _distort_jac(x, y, d)
            ex, ey = fx_ - xd, fy_ - yd
            for _ in range(_NEWTON_ITERS):
                det = j00 * j11 - j01 * j10
                det = np.where(det > 0.0, det, np.inf)  # no step where singular
                dx = (j11 * ex - j01 * ey) / det
                dy = (j00 * ey - j10 * ex) / det
                if float(np.max(np.abs(dx) + np.abs(dy), initial=0.0)) < _NEWTON_TOL:
                    return x - dx, y - dy
                e2 = ex * ex + ey * ey
                t = np.ones_like(x)
                nx, ny = x - dx, y - dy
                g = list(_distort_jac(nx, ny, d))
                nex, ney = g[0] - xd, g[1] - yd
                bad = ~((nx * nx + ny * ny < lim) & (nex * nex + ney * ney <= e2))
                for _ in range(_BACKTRACK):
                    if not bad.any():
                        break
                    i = np.flatnonzero(bad)
                    t[i] *= 0.5
                    bx, by = x[i] - t[i] * dx[i], y[i] - t[i] * dy[i]
                    gi = _distort_jac(bx, by, d)
                    nx[i], ny[i] = bx, by
                    for a, b in zip(g, gi, strict=True):
                        a[i] = b
                    nex[i], ney[i] = gi[0] - xd[i], gi[1] - yd[i]
                    bad[i] = ~((bx * bx + by * by < lim) & (nex[i] ** 2 + ney[i] ** 2 <= e2[i]))
                # points whose step could not be made good stay where they are
                x, y = np.where(bad, x, nx), np.where(bad, y, ny)
                ex, ey = np.where(bad, ex, nex), np.where(bad, ey, ney)
                j00, j01, j10, j11 = (
                    np.where(bad, a, b) for a, b in zip((j00, j01, j10, j11), g[2:], strict=True)
                )
        return x, y

    def pixel_from_ray(self, xyz: Any) -> tuple[np.ndarray, np.ndarray]:
        xn, yn, ok = _over_z(xyz)
        r2 = xn * xn + yn * yn
        inside = r2 <= self.r2_limit
        s = np.where(inside, 1.0, np.sqrt(self.r2_limit / np.maximum(r2, 1e-300)))
        xn, yn = xn * s, yn * s
        if not self.dist.zero:
            xn, yn = _distort(xn, yn, self.dist)
        uv = np.stack([self.fx * xn + self.skew * yn + self.cx, self.fy * yn + self.cy], axis=-1)
        return uv, ok & inside


def _over_z(xyz: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``x / z`` and ``y / z`` of rays of shape (..., 3), and which rays are in front of the
    camera (``z > 0``); a ray at or behind ``z = 0`` is divided by a tiny ``z`` instead."""
    p = np.asarray(xyz, dtype=np.float64)
    if p.shape[-1:] != (3,):
        raise ValueError(f"rays must have shape (..., 3), got {p.shape}")
    z = p[..., 2]
    ok = z > _EPS_Z
    zz = np.where(ok, z, _EPS_Z)
    return p[..., 0] / zz, p[..., 1] / zz, ok


@dataclass(eq=False)
class FovLinearCamera(CameraModel):
    """The thesis' camera model: angle = K x pixel offset from the image centre."""

    k_rad_per_px: float
    image_size: tuple[int, int]
    model: str = "fov_linear"

    @property
    def centre(self) -> tuple[float, float]:
        w, h = self.image_size
        return (w - 1) / 2.0, (h - 1) / 2.0

    def ray_from_pixel1(self, u: float, v: float) -> tuple[float, float, float]:
        u0, v0 = self.centre
        phi = self.k_rad_per_px * (u - u0)
        theta = self.k_rad_per_px * (v - v0)
        x, y, z = math.sin(phi), math.sin(theta), math.cos(phi) * math.cos(theta)
        n = math.sqrt(x * x + y * y + z * z)
        return x / n, y / n, z / n

    def pixel_from_ray1(self, x: float, y: float, z: float) -> tuple[float, float, bool]:
        uv, ok = self.pixel_from_ray(np.array([x, y, z]))
        return float(uv[0]), float(uv[1]), bool(ok)

    def ray_from_pixel(self, uv: Any) -> np.ndarray:
        p = np.asarray(uv, dtype=np.float64)
        if p.shape[-1:] != (2,):
            raise ValueError(f"pixels must have shape (..., 2), got {p.shape}")
        u0, v0 = self.centre
        phi = self.k_rad_per_px * (p[..., 0] - u0)
        theta = self.k_rad_per_px * (p[..., 1] - v0)
        r = np.stack([np.sin(phi), np.sin(theta), np.cos(phi) * np.cos(theta)], axis=-1)
        return r / np.linalg.norm(r, axis=-1, keepdims=True)

    def pixel_from_ray(self, xyz: Any) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of eq 7.33's direction: with ``a = x/z``, ``b = y/z`` the angles satisfy
        ``tan phi = a cos theta`` and ``tan theta = b cos phi``, which gives
        ``tan^2 phi = (-(1 + b^2 - a^2) + sqrt((1 + b^2 - a^2)^2 + 4 a^2)) / 2``."""
        a, b, ok = _over_z(xyz)
        lim = 1e6  # |tan| beyond this is 90 degrees to within 1e-6 rad
        a, b = np.clip(a, -lim, lim), np.clip(b, -lim, lim)
        pa = 1.0 + b * b - a * a
        pb = 1.0 + a * a - b * b
        t2phi = 0.5 * (-pa + np.sqrt(pa * pa + 4.0 * a * a))
        t2theta = 0.5 * (-pb + np.sqrt(pb * pb + 4.0 * b * b))
        phi = np.arctan(np.sign(a) * np.sqrt(np.maximum(t2phi, 0.0)))
        theta = np.arctan(np.sign(b) * np.sqrt(np.maximum(t2theta, 0.0)))
        u0, v0 = self.centre
        uv = np.stack([u0 + phi / self.k_rad_per_px, v0 + theta / self.k_rad_per_px], axis=-1)
        return uv, ok


def camera_from_config(cam: CameraConfig) -> CameraModel:
    """The camera model named by ``cam.model`` (``pinhole`` or ``fov_linear``)."""
    w, h = int(cam.image_size[0]), int(cam.image_size[1])
    if cam.model == "fov_linear":
        k = math.radians(cam.diagonal_fov_deg) / math.hypot(w, h)
        return FovLinearCamera(k_rad_per_px=k, image_size=(w, h))
    if cam.model != "pinhole":
        raise ConfigError(f"camera.model must be pinhole or fov_linear, got {cam.model!r}")
    m = cam.camera_matrix
    if m[1][0] != 0 or m[2][0] != 0 or m[2][1] != 0 or m[2][2] != 1:
        raise ConfigError(
            f"camera.camera_matrix must have the form [[fx,s,cx],[0,fy,cy],[0,0,1]], got {m!r}"
        )
    dc = [float(v) for v in cam.dist_coeffs]
    if len(dc) > 12 and any(v != 0.0 for v in dc[12:]):
        raise ConfigError(
            f"camera.dist_coeffs: the tilted-sensor terms (13-14) are not supported, got {dc[12:]!r}"
        )
    dc = (dc + [0.0] * 12)[:12]
    pin = PinholeCamera(
        fx=float(m[0][0]),
        fy=float(m[1][1]),
        cx=float(m[0][2]),
        cy=float(m[1][2]),
        skew=float(m[0][1]),
        dist=_Dist(*dc),
        image_size=(w, h),
    )
    problem = _one_to_one_problem(pin)
    if problem is not None:
        raise ConfigError(
            f"camera.dist_coeffs {list(cam.dist_coeffs)!r} are not one-to-one over the"
            f" {w}x{h} image: {problem}; part of the image would have no ray and rays"
            " beyond the fold would land inside it (recalibrate, or check the order"
            " k1 k2 p1 p2 k3 ...)"
        )
    return pin
