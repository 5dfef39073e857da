"""The tracker pipeline on frames drawn from the geometry's own projection of the load
(the exact silhouette of the sphere, antialiased): accuracy with and without the
sphere-centre correction, prediction and ROI, fallback, losing the track, attitude and
gimbal sources, live settings, and the message it returns."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from loadcam.bus.topics import TOPICS, decode, encode
from loadcam.config import Config
from loadcam.geometry import (
    Rig,
    camera_from_config,
    load_from_swing,
    load_in_camera,
    pixel_from_load,
    silhouette_rays,
)
from loadcam.schema import to_dict
from loadcam.track.pipeline import Tracker
from loadcam.types import Attitude, Frame

FPS_NS = 33_333_333


def config(gimbal: str = "fixed", **detect: object) -> Config:
    """The default config for drawn scenes: :func:`draw` fills the load's outline flat, so
    the shading gate (``detect.min_shading``, for real and rendered spheres; tested in
    test_detect_rendered.py) is off unless a test sets it."""
    cfg = Config()
    detect = {"min_shading": 0.0, **detect}
    return dataclasses.replace(
        cfg,
        mount=dataclasses.replace(cfg.mount, gimbal=gimbal),
        detect=dataclasses.replace(cfg.detect, **detect),
    )


def draw(
    cfg: Config, load: tuple[float, float, float] | None, att: Attitude, gimbal=(0.0, 0.0)
) -> np.ndarray:
    w, h = cfg.camera.image_size
    rng = np.random.default_rng(abs(hash((att.roll, att.pitch))) % 2**32)
    img = np.clip(rng.normal(190, 10, (h, w, 3)), 0, 255).astype(np.uint8)
    if load is None:
        return img
    cam = camera_from_config(cfg.camera)
    rays = silhouette_rays(
        load_in_camera(load, Rig.from_config(cfg), att, gimbal), 0.5 * cfg.load.diameter_m, 720
    )
    assert rays is not None
    pts = np.array([cam.pixel_from_ray1(*r)[:2] for r in rays])
    cv2.fillPoly(img, [np.round(pts * 256).astype(np.int32)], (15, 15, 15), cv2.LINE_AA, shift=8)
    return img


def in_view_cases(cfg: Config, n: int, seed: int = 0) -> list[tuple[tuple[float, float], Attitude]]:
    cam = camera_from_config(cfg.camera)
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        sw = tuple(rng.uniform(-0.6, 0.6, 2))
        att = Attitude(*rng.uniform(-0.4, 0.4, 2), rng.uniform(-3.0, 3.0))
        px = pixel_from_load(
            load_from_swing(sw, cfg.load.cable_length_m), Rig.from_config(cfg, cam), att, (0.0, 0.0)
        )
        if px is not None and 40 < px[0] < 600 and 40 < px[1] < 440:
            out.append((sw, att))
    return out


def swing_errors_deg(cfg: Config, cases) -> tuple[list[float], list[float]]:
    cam = camera_from_config(cfg.camera)
    tracker = Tracker(cfg)
    px_err, sw_err = [], []
    for i, (sw, att) in enumerate(cases):
        load = load_from_swing(sw, cfg.load.cable_length_m)
        tracker.reset()
        msg = tracker.process(
            Frame(draw(cfg, load, att), i, i * FPS_NS, attitude=att, gimbal_rad=(0.0, 0.0))
        )
        assert msg.valid, msg.reason
        truth = pixel_from_load(load, Rig.from_config(cfg, cam), att, (0.0, 0.0))
        assert truth is not None
        px_err.append(math.hypot(msg.pixel[0] - truth[0], msg.pixel[1] - truth[1]))
        sw_err.append(math.degrees(max(abs(a - b) for a, b in zip(msg.swing_rad, sw))))
    return px_err, sw_err


def test_sphere_correction_recovers_the_centre_projection() -> None:
    cases = in_view_cases(config(), 30)
    px_raw, _sw_raw = swing_errors_deg(config(sphere_correction=False), cases)
    px, sw = swing_errors_deg(config(), cases)
    assert max(px) < 0.2 and max(sw) < 0.03
    # Without it the off-axis ellipse biases the centroid (the correction is not a no-op).
    assert np.median(px_raw) > 3 * np.median(px) and max(px_raw) > 0.5


def _swinging(cfg: Config, n: int, att: Attitude) -> list[Frame]:
    frames = []
    for i in range(n):
        sw = (0.3 * math.sin(i / 8.0), 0.2 * math.cos(i / 8.0))
        load = load_from_swing(sw, cfg.load.cable_length_m)
        frames.append(
            Frame(
                draw(cfg, load, att),
                i,
                i * FPS_NS,
                attitude=att,
                gimbal_rad=(0.0, 0.0),
                truth={"swing": sw},
            )
        )
    return frames


def test_tracking_uses_the_roi_after_the_first_frame() -> None:
    cfg = config()
    tracker = Tracker(cfg)
    msgs = [tracker.process(f) for f in _swinging(cfg, 8, Attitude(0.05, -0.03, 0.2))]
    assert all(m.valid for m in msgs)
    assert [m.roi for m in msgs] == [False] + [True] * 7
    assert tracker.counters["roi_frames"] == 7 and tracker.counters["roi_fallbacks"] == 0


def test_a_jump_out_of_the_window_falls_back_to_the_full_frame() -> None:
    cfg = config()
    tracker = Tracker(cfg)
    att = Attitude()
    for i, sw in enumerate([(0.3, 0.3), (0.3, 0.3), (-0.3, -0.3)]):
        msg = tracker.process(
            Frame(draw(cfg, load_from_swing(sw, 1.0), att), i, i * FPS_NS, attitude=att)
        )
        assert msg.valid
        assert msg.swing_rad == pytest.approx(list(sw), abs=1e-3)
    assert not msg.roi
    assert tracker.counters["roi_fallbacks"] == 1


def test_the_track_is_dropped_after_lost_after_frames_misses() -> None:
    cfg = config(lost_after_frames=3)
    tracker = Tracker(cfg)
    att = Attitude()
    tracker.process(Frame(draw(cfg, load_from_swing((0.1, 0.0), 1.0), att), 0, 0, attitude=att))
    assert tracker.tracking
    for i in range(1, 4):
        msg = tracker.process(Frame(draw(cfg, None, att), i, i * FPS_NS, attitude=att))
        assert not msg.valid and msg.reason == "nothing" and msg.pixel is None
        assert msg.load_ned_m is None and msg.swing_rad is None
        assert tracker.tracking == (i < 3)
    assert tracker.counters["misses"] == {"nothing": 3}


def test_attitude_argument_frame_or_level() -> None:
    cfg = config()
    att = Attitude(0.2, -0.1, 0.4)
    img = draw(cfg, load_from_swing((0.1, 0.2), 1.0), att)
    with_frame = Tracker(cfg).process(Frame(img, 0, 0, attitude=att))
    with_arg = Tracker(cfg).process(Frame(img, 0, 0), att)
    level = Tracker(cfg).process(Frame(img, 0, 0))
    stale_arg = Tracker(cfg).process(
        Frame(img, 0, 0, attitude=Attitude()), att, attitude_stale=True
    )
    assert not with_frame.attitude_stale and not with_arg.attitude_stale
    assert level.attitude_stale and stale_arg.attitude_stale
    assert with_frame.swing_rad == pytest.approx([0.1, 0.2], abs=1e-3)
    assert with_arg.swing_rad == pytest.approx(with_frame.swing_rad, abs=1e-12)
    assert stale_arg.swing_rad == pytest.approx(with_frame.swing_rad, abs=1e-12)
    # A fixed camera on a tilted vehicle read as level: wrong by about the tilt.
    assert abs(level.swing_rad[1] - 0.2) > 0.05


def test_gimbal_angles_come_from_the_mount_mode_when_the_frame_has_none() -> None:
    att = Attitude(0.1, -0.2, 0.0)
    for mode, expected in (("level", [-0.1, 0.2]), ("fixed", [0.0, 0.0])):
        cfg = config(gimbal=mode)
        img = draw(cfg, load_from_swing((0.05, -0.1), 1.0), att, tuple(expected))
        msg = Tracker(cfg).process(Frame(img, 0, 0, attitude=att))
        assert msg.gimbal_rad == pytest.approx(expected)
        assert msg.swing_rad == pytest.approx([0.05, -0.1], abs=1e-3)


def test_servo_gimbal_is_stepped_between_frames() -> None:
    cfg = config(gimbal="servo")
    tracker = Tracker(cfg)
    level, tilted = Attitude(), Attitude(0.3, 0.0, 0.0)
    blank = draw(cfg, None, level)
    tracker.process(Frame(blank, 0, 0, attitude=level))
    msg = tracker.process(Frame(blank, 1, 20_000_000, attitude=tilted))  # 20 ms, tau 60 ms
    lag = 1 - math.exp(-0.02 / cfg.mount.servo.time_constant_s)
    assert msg.gimbal_rad[0] == pytest.approx(-0.3 * lag, rel=1e-6)


def test_update_detect_takes_effect_on_the_next_frame() -> None:
    cfg = config()
    tracker = Tracker(cfg)
    img = draw(cfg, load_from_swing((0.0, 0.0), 1.0), Attitude())
    assert tracker.process(Frame(img, 0, 0)).valid
    tracker.update_detect(dataclasses.replace(cfg.detect, hsv_hi=[179, 255, 5]))
    assert tracker.process(Frame(img, 1, FPS_NS)).reason == "nothing"
    with pytest.raises(TypeError):
        tracker.update_detect({"hsv_hi": [179, 255, 60]})  # type: ignore[arg-type]


def test_message_is_a_valid_load_message() -> None:
    cfg = config()
    img = draw(cfg, load_from_swing((0.1, -0.1), 1.0), Attitude())
    msg = Tracker(cfg).process(Frame(img, 7, 123_000_000), now_ns=128_000_000)
    fields = to_dict(msg)
    assert set(TOPICS["load"].required) <= set(fields)
    assert set(fields) - set(TOPICS["load"].required) == {
        "reason",
        "attitude_stale",
        "roi",
        "gimbal_rad",
        "confidence",
    }
    assert msg.latency_ms == pytest.approx(5.0)
    back = decode("load", encode("load", msg))
    assert back.seq == 7 and back.valid is True and len(back.pixel) == 2
    assert back.load_ned_m == pytest.approx(msg.load_ned_m)


def test_recording_latency_is_the_processing_time() -> None:
    cfg = config()
    img = draw(cfg, None, Attitude())
    msg = Tracker(cfg).process(Frame(img, 0, 10**18))  # a clock that is not ours
    assert 0.0 < msg.latency_ms < 10_000.0


def test_a_frame_of_another_size_than_the_camera_model_is_refused() -> None:
    tracker = Tracker(config())
    msg = tracker.process(Frame(np.full((240, 320, 3), 200, np.uint8), 0, 0))
    assert not msg.valid and msg.reason == "image_size"
    assert tracker.counters["misses"] == {"image_size": 1}
