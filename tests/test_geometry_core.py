"""Geometry: camera round trips, load round trips, sign conventions (docs/design.md §2-3)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from loadcam.config import Config, ConfigError, replace_section
from loadcam.geometry import (
    CameraModel,
    Rig,
    body_from_camera,
    camera_from_config,
    expected_radius_px,
    load_from_pixel,
    load_from_swing,
    ned_from_body,
    ned_from_camera,
    pixel_from_load,
    rot_x,
    rot_y,
    rot_z,
    swing_from_load,
    thesis_load_from_pixel,
)
from loadcam.types import Attitude

DIST = {
    "none": [0.0, 0.0, 0.0, 0.0, 0.0],
    "barrel": [-0.25, 0.08, 0.0, 0.0, -0.01],
    "tangential": [-0.12, 0.03, 0.0015, -0.001, 0.0],
    "rational": [0.1, -0.05, 0.001, 0.0005, 0.01, 0.2, -0.02, 0.01],
    "prism": [-0.1, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.002, -0.001, 0.001, 0.0005],
}


def _cfg(model: str = "pinhole", dist: str = "none", **camera: object) -> Config:
    data = {"model": model, "dist_coeffs": DIST[dist], **camera}
    return replace_section(Config(), "camera", data)


CAMERAS = [("pinhole", d) for d in DIST] + [("fov_linear", "none")]


@pytest.mark.parametrize(("model", "dist"), CAMERAS)
def test_pixel_ray_pixel_round_trip_whole_grid(model: str, dist: str) -> None:
    cam = camera_from_config(_cfg(model, dist).camera)
    w, h = cam.image_size
    rays = cam.pixel_grid_rays()
    assert rays.shape == (h, w, 3)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1.0, atol=1e-12)
    uv, ok = cam.pixel_from_ray(rays)
    assert ok.all()
    uu, vv = np.meshgrid(np.arange(w), np.arange(h))
    np.testing.assert_allclose(uv, np.stack([uu, vv], axis=-1), atol=1e-6)


def _assert_round_trip(cam: CameraModel, u: float, v: float, *, ray_atol: float) -> None:
    """pixel -> ray -> pixel through the scalar calls; the ray agrees with the array call."""
    r1 = cam.ray_from_pixel1(u, v)
    np.testing.assert_allclose(r1, cam.ray_from_pixel(np.array([u, v])), atol=ray_atol)
    u2, v2, ok = cam.pixel_from_ray1(*r1)
    assert ok
    assert abs(u2 - u) < 1e-6 and abs(v2 - v) < 1e-6


@settings(max_examples=200, deadline=None)
@given(
    cam_i=st.integers(0, len(CAMERAS) - 1),
    u=st.floats(-0.5, 639.5),
    v=st.floats(-0.5, 479.5),
)
def test_scalar_round_trip_matches_array_path(cam_i: int, u: float, v: float) -> None:
    _assert_round_trip(_CAMS[cam_i], u, v, ray_atol=1e-12)


_CAMS = [camera_from_config(_cfg(m, d).camera) for m, d in CAMERAS]


def test_points_behind_the_camera_are_flagged_and_finite() -> None:
    for cam in _CAMS:
        pts = np.array([[0.1, 0.2, -1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 1e-12], [0.0, 0.0, 1.0]])
        uv, ok = cam.pixel_from_ray(pts)
        assert np.isfinite(uv).all()
        assert ok.tolist() == [False, False, False, True]


def test_distortion_fold_back_is_flagged() -> None:
    # k1 < 0 alone: r (1 + k1 r^2) stops growing at r^2 = -1 / (3 k1); with f = 700 the
    # image corners (normalised radius 400 / 700) stay inside the fold, so the calibration
    # is valid, and rays beyond the fold are flagged
    k = [[700.0, 0.0, 319.5], [0.0, 700.0, 239.5], [0.0, 0.0, 1.0]]
    cam = camera_from_config(_cfg(dist_coeffs=[-0.3, 0.0, 0.0, 0.0, 0.0], camera_matrix=k).camera)
    # (the limit keeps the Jacobian's determinant above 1 %, a little inside the fold)
    assert 0.97 / 0.9 < cam.r2_limit < 1.0 / 0.9  # type: ignore[attr-defined]
    uv, ok = cam.pixel_from_ray(np.array([[3.0, 0.0, 1.0], [0.5, 0.0, 1.0]]))
    assert ok.tolist() == [False, True]
    assert np.isfinite(uv).all()


def test_pinhole_matches_opencv_projectpoints() -> None:
    cv2 = pytest.importorskip("cv2")
    for name in ("barrel", "tangential", "rational", "prism"):
        cfg = _cfg(dist=name)
        cam = camera_from_config(cfg.camera)
        rng = np.random.default_rng(1)
        pts = np.column_stack([rng.uniform(-0.5, 0.5, (50, 2)), np.ones(50)])
        ref, _ = cv2.projectPoints(
            pts.reshape(-1, 1, 3),
            np.zeros(3),
            np.zeros(3),
            np.array(cfg.camera.camera_matrix),
            np.array(cfg.camera.dist_coeffs),
        )
        uv, ok = cam.pixel_from_ray(pts)
        assert ok.all()
        np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-6)


def test_fov_linear_is_the_thesis_model() -> None:
    cfg = _cfg("fov_linear", diagonal_fov_deg=78.0)
    cam = camera_from_config(cfg.camera)
    k = math.radians(78.0) / math.hypot(640, 480)  # eq 7.29
    # eq 7.28: phi = K Px, theta = K Py; eq 7.33: direction [sin phi, sin theta, cos cos]
    px, py = 100.0, -60.0
    phi, theta = k * px, k * py
    d = np.array([math.sin(phi), math.sin(theta), math.cos(phi) * math.cos(theta)])
    r = cam.ray_from_pixel(np.array([319.5 + px, 239.5 + py]))
    np.testing.assert_allclose(r, d / np.linalg.norm(d), atol=1e-12)


def test_fov_linear_matches_pinhole_near_the_centre() -> None:
    # A pinhole with the same angle per pixel at the centre (f = 1 / K) agrees near the
    # centre and drifts off-centre (tan vs linear): the thesis model is a small-angle model.
    f = math.hypot(640, 480) / math.radians(78.0)
    pin = camera_from_config(_cfg(camera_matrix=[[f, 0, 319.5], [0, f, 239.5], [0, 0, 1]]).camera)
    fov = camera_from_config(_cfg("fov_linear", diagonal_fov_deg=78.0).camera)
    near = np.array([[319.5 + du, 239.5 + dv] for du in (-20, 0, 20) for dv in (-20, 0, 20)])
    ang = np.degrees(np.arccos(np.sum(pin.ray_from_pixel(near) * fov.ray_from_pixel(near), -1)))
    assert ang.max() < 0.05
    corner = np.array([[0.0, 0.0]])
    far = np.degrees(np.arccos(np.sum(pin.ray_from_pixel(corner) * fov.ray_from_pixel(corner))))
    assert far > 0.5  # and they genuinely differ at the edges


# ---------------------------------------------------------------- rotations and signs


def test_rotation_helpers_are_right_handed() -> None:
    np.testing.assert_allclose(rot_z(math.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(rot_x(math.pi / 2) @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(rot_y(math.pi / 2) @ [0, 0, 1], [1, 0, 0], atol=1e-15)
    att = Attitude(0.3, -0.2, 1.1)
    np.testing.assert_allclose(
        ned_from_body(att), rot_z(1.1) @ rot_y(-0.2) @ rot_x(0.3), atol=1e-15
    )


def test_sign_conventions() -> None:
    # nose-up pitch: the body x axis points up (negative down component)
    fwd = ned_from_body(Attitude(pitch=0.2)) @ [1, 0, 0]
    assert fwd[2] < 0
    # roll right: the right wing points down
    right = ned_from_body(Attitude(roll=0.2)) @ [0, 1, 0]
    assert right[2] > 0
    # yaw east: the nose points east
    nose = ned_from_body(Attitude(yaw=math.pi / 2)) @ [1, 0, 0]
    np.testing.assert_allclose(nose, [0, 1, 0], atol=1e-15)
    # default mount: camera x = body y, camera y = -body x, camera z = body z
    cfg = Config()
    bc = body_from_camera(cfg.mount, cfg.camera, None)
    np.testing.assert_allclose(bc @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(bc @ [0, 1, 0], [-1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(bc @ [0, 0, 1], [0, 0, 1], atol=1e-15)
    # swing: load east of the attachment -> positive about north; north -> positive about east
    assert swing_from_load((0.0, 0.3, 0.95))[0] > 0
    assert swing_from_load((0.3, 0.0, 0.95))[1] > 0
    assert swing_from_load((0.0, 0.3, 0.95))[1] == 0


def test_image_layout_level_camera() -> None:
    # level camera, nose north: north is the image top, east the image right
    cfg = Config()
    cam = camera_from_config(cfg.camera)
    u, v = pixel_from_load((0.3, 0.0, 0.95), Rig.from_config(cfg, cam), Attitude()) or (0, 0)
    assert v < 239.5 - 50 and abs(u - 319.5) < 1e-9
    u, v = pixel_from_load((0.0, 0.3, 0.95), Rig.from_config(cfg, cam), Attitude()) or (0, 0)
    assert u > 319.5 + 50 and abs(v - 239.5) < 1e-9
    # vehicle yawed to face east: east is now the image top
    u, v = pixel_from_load(
        (0.0, 0.3, 0.95), Rig.from_config(cfg, cam), Attitude(yaw=math.pi / 2)
    ) or (0, 0)
    assert v < 239.5 - 50 and abs(u - 319.5) < 1e-6
    # level gimbal: roll and pitch do not move the image of a load straight below
    # (only the camera's small offset from the attachment point, 5 cm above it, matters)
    att = Attitude(roll=0.3, pitch=-0.2)
    a = pixel_from_load((0.0, 0.0, 1.0), Rig.from_config(cfg, cam), att)
    rel_n, rel_e, rel_d = np.array([0.0, 0.0, 1.0]) - ned_from_body(att) @ [0.0, 0.0, -0.05]
    assert a is not None
    assert a[0] == pytest.approx(319.5 + 554.26 * rel_e / rel_d, abs=1e-9)
    assert a[1] == pytest.approx(239.5 - 554.26 * rel_n / rel_d, abs=1e-9)
    # fixed camera, nose up: a load straight below appears towards the image bottom (aft)
    fixed = replace_section(cfg, "mount", {"gimbal": "fixed"})
    u, v = pixel_from_load((0.0, 0.0, 1.0), Rig.from_config(fixed, cam), Attitude(pitch=0.2)) or (
        0,
        0,
    )
    assert v > 239.5 + 50
    # fixed camera, right side down: the camera looks down-left, so a load straight below
    # appears on the image right (body +y)
    u, v = pixel_from_load((0.0, 0.0, 1.0), Rig.from_config(fixed, cam), Attitude(roll=0.2)) or (
        0,
        0,
    )
    assert u > 319.5 + 50


def test_rotation_about_axis() -> None:
    cfg = replace_section(Config(), "camera", {"rotation_about_axis_deg": 90.0})
    cam = camera_from_config(cfg.camera)
    # camera turned +90 deg about its axis: its x is now the body's aft direction
    bc = body_from_camera(cfg.mount, cfg.camera, None)
    np.testing.assert_allclose(bc @ [1, 0, 0], [-1, 0, 0], atol=1e-15)
    u, _ = pixel_from_load((0.3, 0.0, 0.95), Rig.from_config(cfg, cam), Attitude()) or (0, 0)
    assert u < 319.5 - 50  # north (nose) is now on the image left


GIMBALS = ["level", "fixed", "servo"]


@settings(max_examples=300, deadline=None)
@given(
    cam_i=st.integers(0, len(CAMERAS) - 1),
    gimbal=st.sampled_from(GIMBALS),
    roll=st.floats(-0.45, 0.45),
    pitch=st.floats(-0.45, 0.45),
    yaw=st.floats(-math.pi, math.pi),
    axis_deg=st.sampled_from([0.0, 90.0, -30.0, 180.0]),
    swing_az=st.floats(-math.pi, math.pi),
    swing=st.floats(0.0, 0.6),
    explicit=st.booleans(),
)
def test_load_round_trip(
    cam_i: int,
    gimbal: str,
    roll: float,
    pitch: float,
    yaw: float,
    axis_deg: float,
    swing_az: float,
    swing: float,
    explicit: bool,
) -> None:
    model, dist = CAMERAS[cam_i]
    cfg = _cfg(model, dist, rotation_about_axis_deg=axis_deg)
    cfg = replace_section(cfg, "mount", {"gimbal": gimbal})
    cam = _CAMS[cam_i]
    att = Attitude(roll, pitch, yaw)
    g = (0.1 - roll, -0.05 - pitch) if explicit else None
    length = cfg.load.cable_length_m
    load = (
        length * math.sin(swing) * math.cos(swing_az),
        length * math.sin(swing) * math.sin(swing_az),
        length * math.cos(swing),
    )
    px = pixel_from_load(load, Rig.from_config(cfg, cam), att, g)
    if px is None or not cam.in_image(*px):
        est = load_from_pixel(px or (-1e3, -1e3), Rig.from_config(cfg, cam), att, g)
        assert not est.valid and est.reason
        return
    est = load_from_pixel(px, Rig.from_config(cfg, cam), att, g)
    assert est.valid, est.reason
    assert est.load_ned_m is not None and est.swing_rad is not None
    np.testing.assert_allclose(est.load_ned_m, load, atol=1e-7)
    np.testing.assert_allclose(est.swing_rad, swing_from_load(load), atol=1e-7)


@pytest.mark.parametrize(
    ("pixel", "reason"),
    [
        ((700.0, 100.0), "outside"),
        ((-3.0, 100.0), "outside"),
        ((float("nan"), 1.0), "not finite"),
    ],
)
def test_bad_pixels_are_invalid_with_reason(pixel: tuple[float, float], reason: str) -> None:
    cfg = Config()
    est = load_from_pixel(pixel, Rig.from_config(cfg, camera_from_config(cfg.camera)), Attitude())
    assert not est.valid and reason in est.reason
    assert est.load_ned_m is None and est.swing_rad is None


def test_ray_missing_the_sphere_is_invalid_with_reason() -> None:
    # the camera 1.5 m from the attachment point (outside the 1 m sphere) looking away
    cfg = replace_section(Config(), "mount", {"camera_from_attachment_m": [0.0, 1.5, -0.2]})
    cam = camera_from_config(cfg.camera)
    est = load_from_pixel((639.0, 239.5), Rig.from_config(cfg, cam), Attitude())
    assert not est.valid and "misses" in est.reason
    # a fixed camera rolled 80 deg sees above the horizon on one side of the image
    fixed = replace_section(Config(), "mount", {"gimbal": "fixed"})
    est = load_from_pixel(
        (0.0, 239.5), Rig.from_config(fixed, cam), Attitude(roll=math.radians(80))
    )
    assert not est.valid and "above the attachment point" in est.reason


def test_ned_from_camera_level_mode_only_yaw_matters() -> None:
    cfg = Config()
    a = ned_from_camera(Attitude(0.3, -0.2, 0.7), cfg.mount, cfg.camera)
    b = ned_from_camera(Attitude(0.0, 0.0, 0.7), cfg.mount, cfg.camera)
    np.testing.assert_allclose(a, b, atol=1e-15)
    fixed = replace_section(cfg, "mount", {"gimbal": "fixed"})
    c = ned_from_camera(Attitude(0.3, -0.2, 0.7), fixed.mount, cfg.camera)
    assert not np.allclose(c, b)


def test_swing_round_trip_and_expected_radius() -> None:
    for sw in [(0.0, 0.0), (0.3, -0.2), (-0.5, 0.4)]:
        load = load_from_swing(sw, 1.3)
        np.testing.assert_allclose(swing_from_load(load), sw, atol=1e-12)
        assert math.isclose(math.hypot(*load), 1.3)
    cfg = Config()
    cam = camera_from_config(cfg.camera)
    # straight below at 1.05 m from the camera: f * r / sqrt(D^2 - r^2)
    expect = 554.26 * 0.05 / math.sqrt(1.05**2 - 0.05**2)
    assert expected_radius_px(Rig.from_config(cfg, cam), Attitude()) == pytest.approx(
        expect, rel=1e-3
    )
    # farther away (longer cable) looks smaller
    long = replace_section(cfg, "load", {"cable_length_m": 2.0})
    assert expected_radius_px(Rig.from_config(long, cam), Attitude()) < 0.6 * expect


def test_thesis_estimate_is_eq_7_33() -> None:
    # with the camera at the attachment point, the thesis' vector points along the
    # fov_linear ray, with length L |[sin phi, sin theta, cos phi cos theta]|
    cfg = _cfg("fov_linear")
    cfg = replace_section(cfg, "mount", {"camera_from_attachment_m": [0.0, 0.0, 0.0]})
    cam = camera_from_config(cfg.camera)
    att = Attitude(0.1, -0.2, 0.9)
    for px in [(319.5, 239.5), (500.0, 100.0), (30.0, 400.0)]:
        thesis = np.array(thesis_load_from_pixel(px, Rig.from_config(cfg), att))
        est = load_from_pixel(px, Rig.from_config(cfg, cam), att)
        assert est.valid and est.load_ned_m is not None
        ours = np.array(est.load_ned_m)
        np.testing.assert_allclose(thesis / np.linalg.norm(thesis), ours / 1.0, atol=1e-12)
        k = math.radians(78.0) / 800.0
        phi, theta = k * (px[0] - 319.5), k * (px[1] - 239.5)
        norm = math.sqrt(
            math.sin(phi) ** 2 + math.sin(theta) ** 2 + (math.cos(phi) * math.cos(theta)) ** 2
        )
        assert np.linalg.norm(thesis) == pytest.approx(norm)
    # centre pixel: straight down; a pixel right of centre: east when facing north
    np.testing.assert_allclose(
        thesis_load_from_pixel((319.5, 239.5), Rig.from_config(cfg), Attitude()),
        [0, 0, 1],
        atol=1e-15,
    )
    assert thesis_load_from_pixel((400.0, 239.5), Rig.from_config(cfg), Attitude())[1] > 0


@settings(max_examples=60, deadline=None)
@given(
    k1=st.floats(-0.4, 0.4),
    k2=st.floats(-0.15, 0.15),
    p1=st.floats(-0.004, 0.004),
    p2=st.floats(-0.004, 0.004),
    k3=st.floats(-0.05, 0.05),
    u=st.floats(-0.5, 639.5),
    v=st.floats(-0.5, 479.5),
)
def test_random_distortion_round_trip(
    k1: float, k2: float, p1: float, p2: float, k3: float, u: float, v: float
) -> None:
    # only calibrations that stay one-to-one over the image are accepted (and make sense)
    try:
        cam = camera_from_config(_cfg(dist_coeffs=[k1, k2, p1, p2, k3]).camera)
    except ConfigError as e:
        assert "camera.dist_coeffs" in str(e)
        assume(False)
        return
    _assert_round_trip(cam, u, v, ray_atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(
    radial=st.tuples(st.floats(-0.4, 0.4), st.floats(-0.15, 0.15), st.floats(-0.05, 0.05)),
    tangential=st.tuples(st.floats(-0.004, 0.004), st.floats(-0.004, 0.004)),
    rational=st.tuples(st.floats(-1.0, 1.0), st.floats(-0.2, 0.2), st.floats(-0.05, 0.05)),
    prism=st.tuples(*[st.floats(-0.01, 0.01)] * 4),
    u=st.floats(-0.5, 639.5),
    v=st.floats(-0.5, 479.5),
)
def test_random_rational_prism_round_trip(
    radial: tuple[float, float, float],
    tangential: tuple[float, float],
    rational: tuple[float, float, float],
    prism: tuple[float, float, float, float],
    u: float,
    v: float,
) -> None:
    # the 12-coefficient model, denominators with poles included
    dist = [*radial[:2], *tangential, radial[2], *rational, *prism]
    try:
        cam = camera_from_config(_cfg(dist_coeffs=dist).camera)
    except ConfigError:
        assume(False)
        return
    _assert_round_trip(cam, u, v, ray_atol=1e-9)


# a 640 x 480 image with f = 554.26 px: the corners are at normalised radius 0.722
FOLDED = {
    # r (1 + k1 r^2) peaks at 0.651 (k1 = -0.35) / 0.703 (k1 = -0.3): corners unreachable
    "k1_-0.35": ([-0.35, 0.0, 0.0, 0.0, 0.0], 554.26),
    "k1_-0.3": ([-0.3, 0.0, 0.0, 0.0, 0.0], 554.26),
    # peaks at 0.727, just beyond the corners at f = 554.26 (valid), not at f = 500 (0.8)
    "k1_-0.28_wide": ([-0.28, 0.0, 0.0, 0.0, 0.0], 500.0),
    # k2 < 0 folds back sooner than k1 alone
    "k1_k2": ([-0.2, -0.15, 0.0, 0.0, 0.0], 554.26),
    # strong tangential distortion: the Jacobian's determinant changes sign in the image
    "tangential": ([0.0, 0.0, 0.3, 0.0, 0.0], 554.26),
    # rational model r / (1 + k4 r^2): peaks at 1 / (2 sqrt(k4)) = 0.5
    "rational": ([0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0], 554.26),
    "thin_prism": ([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.8, 0.0, 0.0, 0.0], 554.26),
}
VALID = {
    "barrel": DIST["barrel"],
    "example_yaml": [-0.212159, 0.100783, 0.000755, -0.000898, -0.029644],
    "near_fold": [-0.28, 0.0, 0.0, 0.0, 0.0],  # peaks at 0.727, just beyond the corners
    "pincushion": [0.4, -0.15, 0.004, 0.004, -0.05],
    # a pole (1 - 2.5 r^2 = 0) at 32 deg: the disc inside it covers the whole image
    "rational_pole": [0.0, 0.0, 0.0, 0.0, 0.0, -2.5, 0.0, 0.0],
}


@pytest.mark.parametrize(("dist", "f"), FOLDED.values(), ids=FOLDED.keys())
def test_folded_calibration_is_rejected(dist: list[float], f: float) -> None:
    k = [[f, 0.0, 319.5], [0.0, f, 239.5], [0.0, 0.0, 1.0]]
    with pytest.raises(ConfigError, match=r"camera\.dist_coeffs .* not one-to-one") as e:
        camera_from_config(_cfg(dist_coeffs=dist, camera_matrix=k).camera)
    assert repr(dist) in str(e.value) and "folds back at r = " in str(e.value)


@pytest.mark.parametrize("dist", VALID.values(), ids=VALID.keys())
def test_valid_calibration_round_trips_at_the_border(dist: list[float]) -> None:
    cam = camera_from_config(_cfg(dist_coeffs=dist).camera)
    t = np.linspace(0.0, 1.0, 33)[:, None]
    # corners, and the image border (pixel centres +- half a pixel) between them
    c = np.array([[-0.5, -0.5], [639.5, -0.5], [639.5, 479.5], [-0.5, 479.5], [-0.5, -0.5]])
    border = np.concatenate([a + t * (b - a) for a, b in itertools.pairwise(c)])
    uv, ok = cam.pixel_from_ray(cam.ray_from_pixel(border))
    assert ok.all()
    np.testing.assert_allclose(uv, border, atol=1e-6)
    for u, v in border:
        u2, v2, ok1 = cam.pixel_from_ray1(*cam.ray_from_pixel1(u, v))
        assert ok1 and abs(u2 - u) < 1e-6 and abs(v2 - v) < 1e-6
