"""The cord as a depth cue (``Hint.cord_at``, :func:`loadcam.detect.core.cord_seen`): a load
hangs on its cord, a flat dark patch of its size on the ground has none running into it.
Rendered scenes of the variation set's tuning seeds (with the flat ellipses, as the bench
draws them); real OpenCV throughout."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from loadcam.benchmarks.accuracy import variation_scenes
from loadcam.config import Config
from loadcam.detect import detect
from loadcam.detect.core import CORD_SEEN, cord_seen
from loadcam.detect.tuning import explain_miss
from loadcam.geometry import Rig, camera_from_config, cord_pixels, load_in_camera
from loadcam.render import Scene, render
from loadcam.track.pipeline import Tracker
from loadcam.types import Frame


def _scene(seed: int, index: int) -> tuple[Config, Scene]:
    *_, (cfg, sc, _) = variation_scenes(seed, index + 1)
    return cfg, sc


def _frame(image: np.ndarray, sc: Scene) -> Frame:
    return Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad)


# Flat dark patches of the load's apparent size with the load out of view, which passed
# every other gate (the detector of main fa809e4 took them, confidence 0.68-0.88): a round
# disc near the image centre (8/559, shading 0.009) and one cut by the image's top edge
# (7/249, shading 0.013, where the outline cannot be checked; another blob, rejected by
# its shape, is then the closest to passing, so the miss is explained by that one); two
# whose outline is a little off the sphere's, with shading 0.031 and 0.050 (8/479, 10/388:
# the off outline's raise counts twice without a cord). Since session 5 10/388's light also
# falls off towards its centre (sphere term -0.20), which takes its score to 0, so another
# blob is the closest to passing and explains the miss.
@pytest.mark.parametrize(
    "seed,index,closest", [(8, 559, True), (7, 249, False), (8, 479, True), (10, 388, False)]
)
def test_a_flat_patch_with_no_cord_into_it_is_no_load(seed: int, index: int, closest: bool) -> None:
    cfg, sc = _scene(seed, index)
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] == 0.0
    tracker = Tracker(cfg)
    frame = _frame(image, sc)
    hint = tracker.hint(frame, sc.attitude, tracker._gimbal_for(frame, sc.attitude))
    # the premise: without the cord's geometry the patch passes every gate
    assert detect(image, cfg.detect, dataclasses.replace(hint, cord_at=None)).found
    msg = tracker.process(frame)
    assert not msg.valid and msg.reason == "bad_shape"
    reject = tracker.last_result.best_reject if tracker.last_result else None
    assert reject is not None
    if closest:
        assert reject["cord_unseen"] > 0.5 and reject["shading_raw"] < reject["shading_need"]
        assert "no cord is seen running into it" in explain_miss(reject, cfg.detect)


def test_a_matte_load_whose_cord_is_seen_needs_less_shading() -> None:
    """7/895: a matte black load under a high sun and a bright sky, its inner disc evenly
    lit (shading 0.007, below detect.min_shading 0.01): a miss before; its cord is seen
    running into it, so it needs half the shading, and it is found."""
    cfg, sc = _scene(7, 895)
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] >= 0.7
    msg = Tracker(cfg).process(_frame(image, sc))
    assert msg.valid and msg.load_ned_m is not None
    va, vb = np.asarray(msg.load_ned_m), np.asarray(sc.load_ned_m)
    cos = float(va @ vb / np.linalg.norm(va) / np.linalg.norm(vb))
    assert math.degrees(math.acos(min(1.0, cos))) < 0.5


@pytest.mark.parametrize("seed,index", [(7, 2), (7, 35), (7, 18)])
def test_the_cord_is_seen_where_the_geometry_puts_it(seed: int, index: int) -> None:
    """Loads in view (a dark cord on a black load, one widening to the image edge, a light
    cord on a white load): at the true load's pixel the cord's predicted image is a line that
    stands out from the ground; render the same scene without the cord and it is not seen
    (below the share the detector takes for a cord, ``CORD_SEEN``)."""
    cfg, sc = _scene(seed, index)
    image, truth = render(sc, cfg)
    bare, _ = render(dataclasses.replace(sc, cable=False), cfg)
    u, v = truth["pixel"]
    tracker = Tracker(cfg)
    frame = _frame(image, sc)
    hint = tracker.hint(frame, sc.attitude, tracker._gimbal_for(frame, sc.attitude))
    assert hint.cord_at is not None and hint.radius_at is not None
    r = hint.radius_at(u, v)
    cord = hint.cord_at(u, v, 4.5 * r)
    assert cord is not None
    with_cord, without = cord_seen(image, cord, (u, v), r), cord_seen(bare, cord, (u, v), r)
    assert with_cord is not None and without is not None
    assert with_cord >= 0.8 and without < CORD_SEEN


def test_the_cords_image_starts_at_the_top_of_the_load() -> None:
    """cord_pixels: the first point is the projection of the load's top (its surface point
    towards the attachment), with the cord's width there; the points run away from the
    load, evenly spaced in the image."""
    cfg, sc = _scene(7, 2)
    rig = Rig.from_config(cfg, camera_from_config(cfg.camera))
    g = Tracker(cfg)._gimbal_for(_frame(np.zeros((1, 1, 3), np.uint8), sc), sc.attitude)
    load = np.asarray(sc.load_ned_m)
    pts = cord_pixels(sc.load_ned_m, rig, sc.attitude, g, 0.004, 100.0)
    assert pts is not None and len(pts) >= 10
    top = load * (1.0 - 0.5 * cfg.load.diameter_m / np.linalg.norm(load))
    x, y, z = load_in_camera(tuple(top), rig, sc.attitude, g)
    u, v, _ = rig.camera.pixel_from_ray1(x, y, z)
    assert math.dist(pts[0][:2], (u, v)) < 1e-6
    assert pts[0][2] == pytest.approx(cfg.camera.camera_matrix[0][0] * 0.004 / z, rel=0.05)
    steps = np.hypot(*np.diff(np.asarray(pts)[:, :2], axis=0).T)
    assert steps.min() > 0.5 * steps.mean() and steps.max() < 2.0 * steps.mean()
    assert 80.0 < math.dist(pts[0][:2], pts[-1][:2]) < 130.0
