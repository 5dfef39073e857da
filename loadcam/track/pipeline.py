"""The tracker pipeline: frame -> detection -> load vector, with tracking state (no I/O).

:class:`Tracker` holds what one frame tells the next: the last load vector and its velocity
(NED, so a vehicle attitude change does not break the prediction), the miss counter and the
servo gimbal's state. Per frame:

1. attitude: the argument, else the frame's own, else level (``attitude_stale: true``);
   gimbal angles: the frame's ``gimbal_rad``, else the mount's gimbal mode
   (:func:`loadcam.gimbal.gimbal_for_mode`; ``servo`` steps the servo model between frames);
2. the hint: the expected apparent radius from the geometry and, while tracking, the
   predicted pixel (the predicted load vector projected with this frame's attitude);
3. :func:`loadcam.detect.detect`;
4. the sphere correction (``detect.sphere_correction``): a sphere seen off the optical axis
   projects to an ellipse whose area centroid is not the projection of the sphere's
   centre (up to several px at 60° off axis); the centroid is moved by that offset, computed
   from the projected silhouette with the camera model (so lens distortion counts too);
5. :func:`loadcam.geometry.load_from_pixel`.

``process`` returns the ``load`` message (:class:`loadcam.schema.Load`). ``latency_ms``: with ``now_ns`` given, or a
live tracker (``Tracker(cfg, live=True)``: frames stamped on this host's CLOCK_MONOTONIC),
``now - t_capture_ns``; otherwise (recordings, whose clock is not ours) the time this
``process`` call took.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import Counter
from typing import Any

import numpy as np

from loadcam.config import Config, DetectConfig
from loadcam.detect import DetectResult, Hint, detect, weakest_gate
from loadcam.detect.adaptive import ADAPT_MIN_CONFIDENCE, VWindow, adapted, learn
from loadcam.detect.core import cord_contrasts
from loadcam.geometry import (
    Rig,
    camera_from_config,
    cord_pixels,
    expected_radius_px,
    load_from_pixel,
    load_in_camera,
    pixel_from_load,
    silhouette_rays,
)
from loadcam.geometry.camera import CameraModel
from loadcam.gimbal import GimbalState, gimbal_for_mode
from loadcam.gimbal import step as gimbal_step
from loadcam.schema import Load
from loadcam.timing import now_ns as monotonic_ns
from loadcam.types import Attitude, Frame

LEVEL = Attitude()
_SILHOUETTE_POINTS = 16
_MAX_PREDICT_S = 0.5  # a longer gap resets the velocity


def _polygon_centroid(points: list[tuple[float, float]]) -> tuple[float, float] | None:
    a = cx = cy = 0.0
    n = len(points)
    for i in range(n):
        x0, y0 = points[i]
        x1, y1 = points[(i + 1) % n]
        cross = x0 * y1 - x1 * y0
        a += cross
        cx += (x0 + x1) * cross
        cy += (y0 + y1) * cross
    if abs(a) < 1e-12:
        return None
    return cx / (3.0 * a), cy / (3.0 * a)


def silhouette_px(
    centre_cam: tuple[float, float, float], radius_m: float, camera: CameraModel
) -> list[tuple[float, float]] | None:
    """The projected outline (px) of a sphere (camera-frame centre, m), through the camera
    model (so lens distortion counts); None when it cannot be projected."""
    rays = silhouette_rays(centre_cam, radius_m, _SILHOUETTE_POINTS)
    if rays is None:
        return None
    pts = []
    for r in rays:
        u, v, ok_r = camera.pixel_from_ray1(*r)
        if not ok_r:
            return None
        pts.append((u, v))
    return pts


def silhouette_offset_px(
    centre_cam: tuple[float, float, float], radius_m: float, camera: CameraModel
) -> tuple[float, float] | None:
    """Area centroid of the projected silhouette of a sphere minus the projection of its
    centre, px (camera-frame centre, m). None when it cannot be projected."""
    cu, cv, ok = camera.pixel_from_ray1(*centre_cam)
    pts = silhouette_px(centre_cam, radius_m, camera) if ok else None
    if pts is None:
        return None
    c = _polygon_centroid(pts)
    if c is None:
        return None
    return c[0] - cu, c[1] - cv


def sphere_centre_pixel(
    centroid_px: tuple[float, float],
    rig: Rig,
    attitude: Attitude,
    gimbal_rad: tuple[float, float],
    iterations: int = 1,
) -> tuple[float, float]:
    """The pixel of the sphere's centre whose silhouette has ``centroid_px`` as area
    centroid (fixed-point iteration on the offset; the centroid itself if it fails)."""
    radius = 0.5 * rig.load_diameter_m
    pixel = centroid_px
    for _ in range(iterations):
        est = load_from_pixel(pixel, rig, attitude, gimbal_rad)
        if not est.valid or est.load_ned_m is None:
            return pixel
        centre = load_in_camera(est.load_ned_m, rig, attitude, gimbal_rad)
        off = silhouette_offset_px(centre, radius, rig.camera)
        if off is None:
            return pixel
        pixel = (centroid_px[0] - off[0], centroid_px[1] - off[1])
    return pixel


# Points along the cord's image that the tracker gives the detector (Hint.cord_image): its
# image is nearly straight, its width affine along it (without lens distortion).
_CORD_POINTS = 6


# _clear_of_cord: how many looks again at most, and the move (px) that needs no more
_CORD_LOOKS, _CORD_SETTLED_PX = 2, 0.1


def _wide_beside(hint: Hint, params: DetectConfig) -> bool:
    """Whether the cord's image (``hint.cord_image``) is wider than the opening's kernel
    (which removes a thinner one) within 1.5 radii of its first point, the load's top (seen
    from above, near the centre of its disc)."""
    cord, radius = hint.cord_image, hint.expected_radius_px
    if cord is None or not radius:
        return False
    centre = cord[0, :2]
    near = np.hypot(cord[:, 0] - centre[0], cord[:, 1] - centre[1]) <= 1.5 * radius
    return bool(np.any(cord[near, 2] > params.kernel_px))


class Tracker:
    """Tracking state around the pure detector and geometry; see the module docstring."""

    def __init__(self, cfg: Config, *, live: bool = False) -> None:
        self.cfg = cfg
        self.live = live
        self.camera = camera_from_config(cfg.camera)
        self.rig = Rig.from_config(cfg, self.camera)
        self.detect_cfg = cfg.detect
        self._load: tuple[float, float, float] | None = None
        self._vel = (0.0, 0.0, 0.0)
        self._t_ns: int | None = None
        self._misses = 0
        self._gimbal = GimbalState()
        self._gimbal_t_ns: int | None = None
        self.frames = 0
        self.detections = 0
        self.valid = 0
        self.roi_frames = 0
        self.fallbacks = 0
        self.misses: Counter[str] = Counter()
        # per gate: how often the closest rejected blob of a missed frame fell to it
        self.gate_misses: Counter[str] = Counter()
        self.last_result: DetectResult | None = None
        self._v_window: VWindow | None = None  # detect.adaptive's learnt V range
        r, g, b = cfg.load.cable_rgb
        self._cord_bgr = (int(b), int(g), int(r))
        self._joins: bool | None = None  # _cord_joins, for these settings

    # ------------------------------------------------------------------ settings
    def update_detect(self, params: DetectConfig) -> None:
        """Swap the detector settings (takes effect on the next frame)."""
        if not isinstance(params, DetectConfig):
            raise TypeError(f"update_detect needs a DetectConfig, got {type(params).__name__}")
        self.detect_cfg = params
        self.cfg = dataclasses.replace(self.cfg, detect=params)
        self._joins = None

    def _cord_joins(self) -> bool:
        """Whether the cord's colour may lie inside the HSV range (at some exposure), so
        that the cord can join the load's blob (:func:`cord_contrasts`, cached per
        settings): only then is its image erased from the tracking mask."""
        if self._joins is None:
            self._joins = not cord_contrasts(self.detect_cfg, self._cord_bgr)
        return self._joins

    @property
    def counters(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "detections": self.detections,
            "valid": self.valid,
            "roi_frames": self.roi_frames,
            "roi_fallbacks": self.fallbacks,
            "misses": dict(self.misses),
            "misses_by_gate": dict(self.gate_misses),
        }

    @property
    def tracking(self) -> bool:
        return self._load is not None

    def reset(self) -> None:
        """Forget the track (the next frame is searched in full)."""
        self._load, self._vel, self._t_ns, self._misses = None, (0.0, 0.0, 0.0), None, 0

    # ------------------------------------------------------------------ per frame
    def _gimbal_for(self, frame: Frame, attitude: Attitude) -> tuple[float, float]:
        if frame.gimbal_rad is not None:
            return frame.gimbal_rad
        mount = self.cfg.mount
        if mount.gimbal != "servo":
            return gimbal_for_mode(mount.gimbal, attitude, None, mount.servo)
        # Servo gimbal without measured angles: run the servo model between frames.
        dt = 0.0 if self._gimbal_t_ns is None else (frame.t_capture_ns - self._gimbal_t_ns) / 1e9
        if self._gimbal_t_ns is None or not 0.0 <= dt <= _MAX_PREDICT_S:
            self._gimbal = GimbalState(gimbal_for_mode("servo", attitude, None, mount.servo))
        else:
            self._gimbal, _ = gimbal_step(self._gimbal, attitude, mount.servo, dt)
        self._gimbal_t_ns = frame.t_capture_ns
        return self._gimbal.angle_rad

    def _predicted_load(self, t_ns: int) -> tuple[float, float, float] | None:
        if self._load is None or self._t_ns is None:
            return None
        dt = (t_ns - self._t_ns) / 1e9
        if not 0.0 <= dt <= _MAX_PREDICT_S:
            return self._load
        return (
            self._load[0] + self._vel[0] * dt,
            self._load[1] + self._vel[1] * dt,
            self._load[2] + self._vel[2] * dt,
        )

    def _update_track(self, load: tuple[float, float, float], t_ns: int) -> None:
        if self._load is not None and self._t_ns is not None:
            dt = (t_ns - self._t_ns) / 1e9
            if 0.0 < dt <= _MAX_PREDICT_S:
                self._vel = tuple((a - b) / dt for a, b in zip(load, self._load))  # type: ignore[assignment]
            else:
                self._vel = (0.0, 0.0, 0.0)
        self._load, self._t_ns, self._misses = load, t_ns, 0

    def hint(
        self,
        frame: Frame,
        attitude: Attitude,
        gimbal: tuple[float, float],
        predicted: tuple[float, float, float] | None = None,
    ) -> Hint:
        """What the detector is told before it looks at ``frame``: the load where the track
        predicts it, or at ``predicted`` (NED m from the attachment point)."""
        if predicted is None:
            predicted = self._predicted_load(frame.t_capture_ns)
        rig = self.rig
        radius = expected_radius_px(rig, attitude, gimbal, predicted)
        pixel = None
        if predicted is not None:
            pixel = pixel_from_load(predicted, rig, attitude, gimbal)

        def load_at(u: float, v: float) -> tuple[float, float, float] | None:
            """The load seen at pixel (u, v) (on the cable-length sphere), or None."""
            est = load_from_pixel((u, v), rig, attitude, gimbal)
            return est.load_ned_m if est.valid else None

        def radius_at(u: float, v: float) -> float:
            load = load_at(u, v)
            return radius if load is None else expected_radius_px(rig, attitude, gimbal, load)

        def outline_at(u: float, v: float) -> np.ndarray | None:
            load = load_at(u, v)
            if load is None:
                return None
            centre = load_in_camera(load, rig, attitude, gimbal)
            pts = silhouette_px(centre, 0.5 * rig.load_diameter_m, rig.camera)
            return None if pts is None else np.asarray(pts)

        cable_m = self.cfg.load.cable_diameter_m

        def cord_at(u: float, v: float, reach_px: float) -> np.ndarray | None:
            load = load_at(u, v)
            if load is None:
                return None
            pts = cord_pixels(load, rig, attitude, gimbal, cable_m, reach_px)
            return None if pts is None else np.asarray(pts)

        seen = self.cfg.load.cable_visible  # else the cord is no evidence either way
        cord = None
        if seen and predicted is not None and radius > 0 and self._cord_joins():
            # over the tracking window (the ROI's half-side from the load's centre)
            reach = self.detect_cfg.roi_scale * radius
            got = cord_pixels(predicted, rig, attitude, gimbal, cable_m, reach, n=_CORD_POINTS)
            cord = None if got is None else np.asarray(got)
        return Hint(
            pixel,
            radius if radius > 0 else None,
            radius_at=radius_at,
            outline_at=outline_at,
            cord_at=cord_at if seen else None,
            cord_bgr=self._cord_bgr if seen else None,
            cord_image=cord,
            cord_disc=None if cord is None or pixel is None else (pixel[0], pixel[1], radius),
        )

    def _clear_of_cord(
        self,
        frame: Frame,
        attitude: Attitude,
        gimbal: tuple[float, float],
        params: DetectConfig,
        result: DetectResult,
    ) -> DetectResult:
        """An acquired load's centre looked for again, twice at most, with its cord's image
        erased beyond the disc found (:func:`loadcam.detect.core.erase_cord`), when the cord
        is wide where it leaves the rim (its near end, beside the lens, in view next to the
        load): a cord of the load's colour joins its blob there."""
        for _ in range(_CORD_LOOKS):
            if not result.found or result.pixel is None:
                return result
            pixel = result.pixel
            if self.detect_cfg.sphere_correction and self.cfg.load.shape == "sphere":
                pixel = sphere_centre_pixel(pixel, self.rig, attitude, gimbal)
            est = load_from_pixel(pixel, self.rig, attitude, gimbal)
            if not est.valid or est.load_ned_m is None:
                return result
            hint = self.hint(frame, attitude, gimbal, est.load_ned_m)
            if not _wide_beside(hint, params):
                return result
            # the acquiring search again (its merged and tail searches, its gates), the
            # cord erased beyond the disc found
            disc = (result.pixel[0], result.pixel[1], hint.expected_radius_px or 0.0)
            again = detect(
                frame.image, params, dataclasses.replace(hint, predicted_px=None, cord_disc=disc)
            )
            if not again.found or again.pixel is None:
                return result
            # the centre only: whether it is the load, and how sure, was the acquiring
            # search's to say (its gates are not the tracking search's)
            moved = math.dist(again.pixel, result.pixel)
            result = dataclasses.replace(result, pixel=again.pixel, area_px=again.area_px)
            if moved < _CORD_SETTLED_PX:
                return result
        return result

    def process(
        self,
        frame: Frame,
        attitude: Attitude | None = None,
        *,
        attitude_stale: bool = False,
        now_ns: int | None = None,
    ) -> Load:
        t0 = time.perf_counter_ns()
        self.frames += 1
        if attitude is not None:
            att, stale = attitude, attitude_stale
        elif frame.attitude is not None:
            att, stale = frame.attitude, False
        else:
            att, stale = LEVEL, True
        gimbal = self._gimbal_for(frame, att)
        height, width = frame.image.shape[:2]
        if [width, height] != list(self.cfg.camera.image_size):
            # The camera model is for another size: a pixel would mean a wrong angle.
            w, h = self.cfg.camera.image_size
            why = f"{width}x{height}, the camera config is {w}x{h}"
            result = DetectResult(False, None, 0.0, "image_size", detail=why)
        else:
            hint = self.hint(frame, att, gimbal)
            params = self.detect_cfg
            if params.adaptive:
                params = adapted(params, self._v_window)
            result = detect(frame.image, params, hint)
            if hint.predicted_px is None and hint.cord_at is not None:
                result = self._clear_of_cord(frame, att, gimbal, params, result)
            if (
                params.adaptive
                and result.found
                and result.pixel is not None
                and result.score >= ADAPT_MIN_CONFIDENCE
                and hint.expected_radius_px
            ):
                self._v_window = learn(
                    self._v_window, frame.image, result.pixel, hint.expected_radius_px, params
                )
        self.last_result = result
        if result.roi is not None:
            self.roi_frames += 1
        if result.fallback:
            self.fallbacks += 1

        pixel: tuple[float, float] | None = None
        load = swing = None
        valid = False
        reason = result.reason
        if result.found and result.pixel is not None:
            self.detections += 1
            pixel = result.pixel
            if self.detect_cfg.sphere_correction and self.cfg.load.shape == "sphere":
                pixel = sphere_centre_pixel(pixel, self.rig, att, gimbal)
            est = load_from_pixel(pixel, self.rig, att, gimbal)
            if est.valid and est.load_ned_m is not None and est.swing_rad is not None:
                valid, load, swing = True, est.load_ned_m, est.swing_rad
                self.valid += 1
                self._update_track(est.load_ned_m, frame.t_capture_ns)
            else:
                reason = f"geometry: {est.reason}"
                self.misses["geometry"] += 1
        else:
            self.misses[reason] += 1
            if result.best_reject is not None:
                self.gate_misses[weakest_gate(result.best_reject)] += 1
        if not valid:
            self._misses += 1
            if self._misses >= self.detect_cfg.lost_after_frames:
                self.reset()

        if now_ns is not None:
            latency_ms = (now_ns - frame.t_capture_ns) / 1e6
        elif self.live:
            latency_ms = (monotonic_ns() - frame.t_capture_ns) / 1e6
        else:
            latency_ms = (time.perf_counter_ns() - t0) / 1e6
        return Load(
            seq=frame.seq,
            t_capture_ns=frame.t_capture_ns,
            valid=valid,
            pixel=None if pixel is None else (pixel[0], pixel[1]),
            area_px=result.area_px,
            confidence=round(result.confidence, 4) if valid else 0.0,
            load_ned_m=None if load is None else (load[0], load[1], load[2]),
            swing_rad=None if swing is None else (swing[0], swing[1]),
            latency_ms=latency_ms,
            reason="ok" if valid else reason,
            attitude_stale=stale,
            roi=result.roi is not None,
            gimbal_rad=(gimbal[0], gimbal[1]),
        )
