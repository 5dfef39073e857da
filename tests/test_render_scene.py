"""Renderer: truth matches the geometry's projection, visibility, imaging effects."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from loadcam.config import Config, replace_section
from loadcam.geometry import (
    Rig,
    camera_from_config,
    load_from_pixel,
    load_in_camera,
    pixel_from_load,
    silhouette_rays,
)
from loadcam.render import (
    GroundPatch,
    Scene,
    SceneObject,
    load_equivalent_ground_m,
    random_scene,
    render,
)
from loadcam.types import Attitude

DARK_V = 60  # the default detect.hsv_hi V


def _dark(img: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(img, cv2.COLOR_BGR2HSV)[..., 2] <= DARK_V


def _centroid(mask: np.ndarray) -> tuple[float, float]:
    m = cv2.moments(mask.astype(np.uint8), binaryImage=True)
    return m["m10"] / m["m00"], m["m01"] / m["m00"]


def _silhouette_centroid(cfg: Config, scene: Scene) -> tuple[float, float]:
    """Centroid of the load's projected outline, computed from the geometry alone."""
    cam = camera_from_config(cfg.camera)
    c = load_in_camera(scene.load_ned_m, Rig.from_config(cfg), scene.attitude, scene.gimbal_rad)
    rays = silhouette_rays(c, 0.5 * cfg.load.diameter_m, 360)
    assert rays is not None
    uv, ok = cam.pixel_from_ray(np.array(rays))
    assert ok.all()
    m = cv2.moments(uv.astype(np.float32))
    return m["m10"] / m["m00"], m["m01"] / m["m00"]


CFGS = {
    "pinhole": Config(),
    "distorted": replace_section(
        Config(), "camera", {"dist_coeffs": [-0.25, 0.08, 0.001, -0.001, -0.01]}
    ),
    "fov_linear": replace_section(Config(), "camera", {"model": "fov_linear"}),
    "rotated": replace_section(Config(), "camera", {"rotation_about_axis_deg": 30.0}),
}


@pytest.mark.parametrize("name", list(CFGS))
@pytest.mark.parametrize(
    ("att", "load"),
    [
        (Attitude(), (0.0, 0.0, 1.0)),
        (Attitude(0.2, -0.15, 0.8), (0.25, -0.15, math.sqrt(1 - 0.25**2 - 0.15**2))),
        (Attitude(-0.3, 0.1, -2.0), (-0.2, 0.3, math.sqrt(1 - 0.2**2 - 0.3**2))),
    ],
)
def test_rendered_load_is_where_the_geometry_projects_it(
    name: str, att: Attitude, load: tuple[float, float, float]
) -> None:
    cfg = CFGS[name]
    scene = Scene(attitude=att, load_ned_m=load, shadows=False)
    img, truth = render(scene, cfg)
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
    cam = camera_from_config(cfg.camera)
    px = pixel_from_load(load, Rig.from_config(cfg, cam), att)
    assert px is not None and truth["pixel"] == pytest.approx(list(px), abs=1e-9)
    assert truth["visible"] and truth["visible_fraction"] == pytest.approx(1.0, abs=0.01)
    # the dark blob in the image is the projected silhouette (to a tenth of a pixel)
    mask = _dark(img)
    cu, cv = _centroid(mask)
    su, sv = _silhouette_centroid(cfg, scene)
    assert math.hypot(cu - su, cv - sv) < 0.1
    # and the geometry recovers the load from the truth pixel
    est = load_from_pixel(truth["pixel"], Rig.from_config(cfg, cam), att)
    assert est.valid and np.allclose(est.load_ned_m or (), load, atol=1e-6)


def test_centroid_bias_off_axis_is_real_and_small() -> None:
    # an off-centre sphere projects to an ellipse whose centroid lies outward of the
    # centre's projection: the renderer must show that (it is not a disc painted at px)
    cfg = CFGS["pinhole"]
    load = (0.3, 0.3, math.sqrt(1 - 0.18))
    scene = Scene(load_ned_m=load, shadows=False)
    img, truth = render(scene, cfg)
    cu, cv = _centroid(_dark(img))
    off = math.hypot(cu - truth["pixel"][0], cv - truth["pixel"][1])
    assert 0.1 < off < 3.0


@pytest.mark.parametrize(
    ("load", "lo", "hi"),
    [
        ((0.0, 0.0, 1.0), 0.99, 1.0),
        # centre projected onto the left image edge: about half the disc is in view
        (None, 0.4, 0.6),
        ((0.0, -0.9, math.sqrt(1 - 0.81)), 0.0, 0.0),  # far to the west: out of view
    ],
)
def test_visible_fraction(load: tuple[float, float, float] | None, lo: float, hi: float) -> None:
    cfg = Config()
    if load is None:
        # find the swing east-west that puts the centre on u = -0.5
        cam = camera_from_config(cfg.camera)
        ray = np.array(cam.ray_from_pixel1(-0.5, 239.5))
        ned = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]) @ ray  # level camera, yaw 0
        o = np.array([0, 0, -0.05])
        b = o @ ned
        t = -b + math.sqrt(b * b - (o @ o - 1.0))
        load = tuple(o + t * ned)
    img, truth = render(Scene(load_ned_m=load, shadows=False), cfg)
    assert lo <= truth["visible_fraction"] <= hi
    assert truth["visible"] == (hi > 0)
    dark = int(_dark(img).sum())
    if hi == 0:
        assert dark == 0
        assert truth["pixel"] is not None  # the projection exists, outside the image
        assert not camera_from_config(cfg.camera).in_image(*truth["pixel"])


def test_load_behind_the_camera_has_no_pixel() -> None:
    cfg = replace_section(Config(), "mount", {"gimbal": "fixed"})
    # rolled 100 deg: the camera looks sideways-up, the load below is behind it
    img, truth = render(Scene(attitude=Attitude(roll=math.radians(100)), shadows=False), cfg)
    assert truth["pixel"] is None and not truth["visible"] and truth["visible_fraction"] == 0.0
    assert img.shape == (480, 640, 3)


def test_occlusion_by_a_nearer_object() -> None:
    cfg = Config()
    ball = SceneObject(ned_m=(0.0, 0.02, 0.6), size_m=0.12, bgr=(40, 40, 220))
    _, clear = render(Scene(shadows=False), cfg)
    _, hidden = render(Scene(shadows=False, objects=(ball,)), cfg)
    assert clear["visible_fraction"] > 0.99
    assert hidden["visible_fraction"] < 0.2


def test_ground_and_shadows_are_not_load_coloured() -> None:
    # no distractors: with the default random ranges the only dark pixels are the load's
    cfg = Config()
    rng = np.random.default_rng(5)
    for _ in range(12):
        scene = random_scene(rng, cfg, distractors=False, noise=False)
        img, truth = render(scene, cfg)
        dark = _dark(img)
        if not truth["visible"]:
            assert dark.sum() == 0
            continue
        # everything dark lies within the load's silhouette (grown by 2 px)
        n, _ = cv2.connectedComponents(dark.astype(np.uint8))
        assert n - 1 <= 1


@pytest.mark.parametrize("shape", ["rect", "blob", "cross", "ellipse"])
def test_ground_patches_are_drawn_where_projected(shape: str) -> None:
    cfg = Config()
    patch = GroundPatch(ne_m=(0.6, -0.4), size_m=0.4, shape=shape, aspect=0.5, bgr=(20, 20, 20))
    scene = Scene(load_ned_m=(0.0, 0.3, math.sqrt(1 - 0.09)), patches=(patch,), shadows=False)
    img, _ = render(scene, cfg)
    cam = camera_from_config(cfg.camera)
    # the ground point under the patch centre (depth 1.8 m below the attachment point)
    px = pixel_from_load((0.6, -0.4, 1.8), Rig.from_config(cfg, cam), Attitude())
    assert px is not None
    assert _dark(img)[round(px[1]), round(px[0])]


@pytest.mark.parametrize("height", [1.5, 3.0, 5.0])
def test_load_equivalent_ground_disc_looks_as_big_as_the_load(height: float) -> None:
    # apparent size goes as size / distance: a disc D H / L across on the ground H below
    # covers as many pixels as the load (D across, L below); the camera sits 5 cm above the
    # attachment point, so the disc looks up to ~10 % bigger
    cfg = Config()
    disc = GroundPatch(ne_m=(0.0, 0.0), size_m=load_equivalent_ground_m(cfg, height))
    common = {"height_above_ground_m": height, "shadows": False}
    img_load, _ = render(Scene(**common), cfg)  # type: ignore[arg-type]
    away = (0.9, 0.0, math.sqrt(1.0 - 0.81))  # 64 deg off the axis: out of view
    img_disc, truth = render(Scene(load_ned_m=away, patches=(disc,), **common), cfg)  # type: ignore[arg-type]
    assert not truth["visible"]
    ratio = _dark(img_disc).sum() / _dark(img_load).sum()
    assert 0.9 < ratio < 1.2, ratio  # (the old D H / (H - L): 4.2, 0.28, 0.08)


def test_box_load() -> None:
    cfg = Config()
    img, truth = render(Scene(load_shape="box", shadows=False, load_yaw_rad=0.4), cfg)
    cu, cv = _centroid(_dark(img))
    assert math.hypot(cu - truth["pixel"][0], cv - truth["pixel"][1]) < 0.5
    assert truth["visible_fraction"] == pytest.approx(1.0, abs=0.05)


def test_imaging_effects() -> None:
    cfg = Config()
    base = Scene(load_ned_m=(0.1, 0.1, math.sqrt(0.98)))
    clean, _ = render(base, cfg)
    again, _ = render(base, cfg)
    assert np.array_equal(clean, again)  # deterministic
    noisy, _ = render(Scene(**{**base.__dict__, "noise_sigma": 4.0, "noise_seed": 3}), cfg)
    diff = noisy.astype(np.float64) - clean
    assert 3.0 < diff.std() < 5.0
    dim, _ = render(Scene(**{**base.__dict__, "exposure_gain": 0.5}), cfg)
    assert dim.mean() == pytest.approx(0.5 * clean.mean(), rel=0.02)
    jpg, _ = render(Scene(**{**base.__dict__, "jpeg_quality": 60}), cfg)
    assert 0 < np.abs(jpg.astype(int) - clean).mean() < 6
    blurred, truth = render(Scene(**{**base.__dict__, "blur_px": 9.0, "blur_angle_rad": 0.3}), cfg)
    assert np.abs(blurred.astype(int) - clean).mean() > 0.5
    cu, cv = _centroid(_dark(blurred))
    assert math.hypot(cu - truth["pixel"][0], cv - truth["pixel"][1]) < 1.0  # blur is centred


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"height_above_ground_m": -1.0}, "height_above_ground_m"),
        ({"load_ned_m": (0.0, 0.0, 2.0)}, "above the ground"),
        ({"ambient": 1.5}, "ambient"),
        ({"jpeg_quality": 0}, "jpeg_quality"),
        ({"load_shape": "cone"}, "load_shape"),
        ({"load_bgr": (0, 0, 300)}, "load_bgr"),
        ({"load_ned_m": (0.0, float("nan"), 1.0)}, "finite"),
    ],
)
def test_scene_validation(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Scene(**kwargs)  # type: ignore[arg-type]


def test_random_scene_respects_its_ranges() -> None:
    for mode in ("level", "fixed", "servo"):
        cfg = replace_section(Config(), "mount", {"gimbal": mode})
        rng = np.random.default_rng(2)
        for _ in range(50):
            s = random_scene(rng, cfg, swing_max_deg=20, attitude_max_deg=10)
            d = s.load_ned_m[2]
            assert math.degrees(math.acos(d / cfg.load.cable_length_m)) <= 20 + 1e-9
            assert abs(s.attitude.roll) <= math.radians(10) and abs(
                s.attitude.pitch
            ) <= math.radians(10)
            assert s.gimbal_rad is not None
            if mode == "fixed":
                assert s.gimbal_rad == (0.0, 0.0)
            if mode == "level":
                assert s.gimbal_rad == (-s.attitude.roll, -s.attitude.pitch)
