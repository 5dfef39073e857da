"""``load.cable_visible``: a user whose camera cannot see the cable (a monofilament line, or
a scene drawn without one) tells the detector, which then takes no evidence from the cord.
Real OpenCV on scenes of the accuracy benchmark's synthetic set (drawn without a cable)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from loadcam.benchmarks.accuracy import bench_scene
from loadcam.config import Config
from loadcam.render import Scene, render
from loadcam.track.pipeline import Tracker
from loadcam.types import Frame


def _synthetic(index: int) -> tuple[Config, Scene]:
    """Scene ``index`` of the synthetic set (``accuracy.synthetic``'s stream)."""
    rng = np.random.default_rng(2017)
    for i in range(index + 1):
        cfg, scene = bench_scene(rng, i)
    return cfg, scene


def _valid(cfg: Config, scene: Scene, image: np.ndarray) -> bool:
    frame = Frame(image, 0, 0, attitude=scene.attitude, gimbal_rad=scene.gimbal_rad)
    return bool(Tracker(cfg).process(frame).valid)


# Black loads with no cable drawn over a ground that would show the default dark cable: the
# missing-cord rule takes them for flat patches unless the config says no cable can be seen.
@pytest.mark.parametrize("index", [36, 42])
def test_a_load_whose_cable_cannot_be_seen_is_found_when_the_config_says_so(index: int) -> None:
    cfg, scene = _synthetic(index)
    assert not scene.cable
    image, truth = render(scene, cfg)
    assert truth["visible_fraction"] >= 0.7
    assert not _valid(cfg, scene, image)  # the premise: the cord is missing where it would show
    unseen = dataclasses.replace(cfg, load=dataclasses.replace(cfg.load, cable_visible=False))
    assert _valid(unseen, scene, image)


def test_without_the_cable_the_hint_carries_no_cord() -> None:
    cfg, scene = _synthetic(36)
    unseen = dataclasses.replace(cfg, load=dataclasses.replace(cfg.load, cable_visible=False))
    image, _ = render(scene, cfg)
    for c, has_cord in ((cfg, True), (unseen, False)):
        tracker = Tracker(c)
        frame = Frame(image, 0, 0, attitude=scene.attitude, gimbal_rad=scene.gimbal_rad)
        hint = tracker.hint(frame, scene.attitude, tracker._gimbal_for(frame, scene.attitude))
        assert (hint.cord_at is not None, hint.cord_bgr is not None) == (has_cord, has_cord)
