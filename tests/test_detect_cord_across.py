"""The cord's colour as evidence (``Hint.cord_bgr``, from ``load.cable_rgb``): a cord whose
colour is outside the load's HSV range must show across the load, from the load's top where
it is tied to the rim (:func:`loadcam.detect.core.cord_across`, ``detect.min_cord_across``);
and a cord that is not seen where the ground beside its path is sure to show it is missing
(:func:`loadcam.detect.core.cord_visible`: the candidate needs the shading of an off
outline). A flat dark patch of the load's size has neither. Rendered scenes of the
variation set's tuning seeds (with the flat ellipses, as the bench draws them); real OpenCV
throughout."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

import loadcam.detect.core as core
from loadcam.benchmarks.accuracy import CORDS, colour_thresholds, variation_scenes
from loadcam.config import Config, DetectConfig
from loadcam.detect import Hint, detect
from loadcam.detect.core import _CORD_VISIBLE, cord_across, cord_contrasts, cord_visible
from loadcam.detect.tuning import explain_miss
from loadcam.render import Scene, render
from loadcam.track.pipeline import Tracker
from loadcam.types import Frame


def _scene(seed: int, index: int) -> tuple[Config, Scene]:
    *_, (cfg, sc, _) = variation_scenes(seed, index + 1)
    return cfg, sc


def _hint(tracker: Tracker, image: np.ndarray, sc: Scene) -> Hint:
    frame = Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad)
    return tracker.hint(frame, sc.attitude, tracker._gimbal_for(frame, sc.attitude))


def _bgr(rgb: tuple[int, int, int]) -> tuple[int, int, int]:
    return rgb[2], rgb[1], rgb[0]


def _params(colour: str) -> DetectConfig:
    lo, hi = colour_thresholds(colour)
    return dataclasses.replace(Config().detect, hsv_lo=lo, hsv_hi=hi)


def test_a_cord_contrasts_with_the_load_only_outside_its_range() -> None:
    """A light cord on a black load and a dark one on a white or blue load are outside the
    load's range at every exposure; a dark cord on a black load, a light one on a white
    load, or an unknown colour are no evidence."""
    light, dark = _bgr(CORDS["light"]), _bgr(CORDS["dark"])
    assert cord_contrasts(_params("black"), light)
    assert cord_contrasts(_params("white"), dark)
    assert cord_contrasts(_params("blue"), dark)
    assert not cord_contrasts(_params("black"), dark)
    assert not cord_contrasts(_params("white"), light)
    assert not cord_contrasts(_params("black"), None)


# Loads in view: a light cord on a black load whose blob takes in part of its shadow (the
# centre a few px off, so the predicted path is beside the cord), a thin (2 px) dark cord on
# a blue load, which blends with the load's colour in the pixels (seen by its grey), and a
# light cord on a black load cut by the image's top edge.
@pytest.mark.parametrize("seed,index", [(8, 895), (8, 670), (7, 838)])
def test_the_cord_is_seen_across_the_load(seed: int, index: int) -> None:
    cfg, sc = _scene(seed, index)
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] >= 0.7
    tracker = Tracker(cfg)
    hint = _hint(tracker, image, sc)
    assert cord_contrasts(cfg.detect, hint.cord_bgr)
    msg = tracker.process(Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad))
    assert msg.valid and msg.pixel is not None
    result = tracker.last_result
    assert result is not None and result.pixel is not None
    u, v = result.pixel
    assert hint.radius_at is not None and hint.cord_at is not None
    r = hint.radius_at(u, v)
    cord = hint.cord_at(u, v, 1.2 * r)
    assert cord is not None
    circle = {"ellipse_a_px": r, "ellipse_b_px": r, "ellipse_angle_deg": 0.0}
    seen = cord_across(image, cfg.detect, cord, (u, v), circle)
    assert seen is not None and seen >= 0.9


# Coloured matte loads at the image edge whose cord leaves the frame at once (none of its
# path beyond the rim is in the image, so it is not seen running into the load), with shading
# 0.014-0.017, under the 0.02 a candidate without a cord needs: 8/42 (blue, a light cord),
# 8/447 (red, a dark cord), 12/528 (orange, a dark cord). Their contrasting cord is seen all
# the way across them, and that is their cord seen: the need is not raised (it was, and they
# were missed, `bad_shape`).
@pytest.mark.parametrize("seed,index", [(8, 42), (8, 447), (12, 528)])
def test_a_cord_seen_across_the_load_is_its_cord_seen(seed: int, index: int) -> None:
    cfg, sc = _scene(seed, index)
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] >= 0.7
    tracker = Tracker(cfg)
    hint = _hint(tracker, image, sc)
    assert cord_contrasts(cfg.detect, hint.cord_bgr)
    msg = tracker.process(Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad))
    assert msg.valid and msg.pixel is not None
    assert np.hypot(*np.subtract(msg.pixel, truth["pixel"])) < 1.0
    # the premise: the shading is below what a candidate without its cord needs
    without = detect(image, cfg.detect, dataclasses.replace(hint, cord_bgr=None))
    assert not without.found
    reject = without.best_reject
    assert reject is not None and reject["cord_unseen"] > 0.5
    assert reject["shading_raw"] < reject["shading_need"]


def test_a_need_lowered_by_the_cord_across_is_explained() -> None:
    """A candidate whose shading need was lowered by its cord seen across it (none beyond
    its rim) says so, with the share of its path that showed it."""
    factors = {
        "score": 0.1,
        "shading": 0.2,
        "shading_raw": 0.004,
        "shading_need": 0.005,
        "cord_unseen": 0.03,
        "cord_on_path_raw": 1.0,
    }
    line = explain_miss(factors, Config().detect)
    assert "weakest: shading" in line and "seen across it (1.00 of its path)" in line


# Flat dark patches of the load's apparent size with the load out of view, which detect()
# takes for the load without the cord's geometry: 8/258, a light cord over a matte black
# load's look-alike; 10/846 and 13/59, a dark cord, whose path runs over a bright ground
# with no cord on it (shading 0.010 and 0.021); 12/618, a dark cord, the rim of a patch
# merged with another (shading 0.25, its light falling off towards the centre: sphere term
# -0.63). 13/59 and 12/618 were taken by main e8bc28b (session 4's detector), as were 8/879
# and 10/671, which these replace since session 6: drawn at their true size (no longer
# ~1.4 px too wide), those patches are not taken even without the cord.
@pytest.mark.parametrize("seed,index", [(8, 258), (10, 846), (13, 59), (12, 618)])
def test_a_flat_patch_without_the_cords_evidence_is_no_load(seed: int, index: int) -> None:
    # the premise: without the cord's geometry the patch is taken for the load
    _rejected_only_with_the_cord(seed, index, "cord_at")


def _rejected_only_with_the_cord(seed: int, index: int, without: str) -> Tracker:
    """Scene ``index`` of ``seed`` (the load out of view): a bare detect() whose hint lacks
    the cord's ``without`` (``cord_at``, ``cord_bgr``) takes a look-alike for the load; the
    tracker, with it, does not. Returns the tracker."""
    cfg, sc = _scene(seed, index)
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] == 0.0
    tracker = Tracker(cfg)
    hint = _hint(tracker, image, sc)
    lacking: dict[str, Any] = {without: None}
    assert detect(image, cfg.detect, dataclasses.replace(hint, **lacking)).found
    msg = tracker.process(Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad))
    assert not msg.valid
    return tracker


@pytest.mark.parametrize("seed,index", [(10, 846), (13, 59)])
def test_a_missing_cord_is_explained(seed: int, index: int) -> None:
    cfg, sc = _scene(seed, index)
    image, _ = render(sc, cfg)
    tracker = Tracker(cfg)
    tracker.process(Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad))
    reject = tracker.last_result.best_reject if tracker.last_result else None
    assert reject is not None and reject["cord_visible"] > 0.5
    assert "the ground beside its path would show a cord" in explain_miss(reject, cfg.detect)


def test_a_cord_across_nothing_is_explained() -> None:
    """The closest blob rejected by the cord-across gate names it and its key."""
    factors = {"score": 0.02, "cord_across": 0.04, "cord_across_raw": 0.0}
    line = explain_miss(factors, Config().detect)
    assert "weakest: cord_across" in line and "detect.min_cord_across 0.1" in line


# The ground beside the cord's path decides whether a cord not seen is evidence: a dark cord
# over our renderer's bright ground is sure to show (7/2, a black load: seen, visible), a
# light cord over a bright ground may not (7/205: a black load whose light cord is lost in
# the ground beside it, not seen and not visible, so no evidence against it).
@pytest.mark.parametrize("seed,index,visible", [(7, 2, True), (7, 205, False)])
def test_the_ground_tells_whether_a_cord_would_show(seed: int, index: int, visible: bool) -> None:
    cfg, sc = _scene(seed, index)
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] >= 0.7
    u, v = truth["pixel"]
    hint = _hint(Tracker(cfg), image, sc)
    assert hint.radius_at is not None and hint.cord_at is not None and hint.cord_bgr is not None
    r = hint.radius_at(u, v)
    cord = hint.cord_at(u, v, 4.5 * r)
    assert cord is not None
    share = cord_visible(image, cord, (u, v), r, hint.cord_bgr)
    assert share is not None and (share >= _CORD_VISIBLE) == visible


# Flat dark patches with clear shading from a slope across them (a shadow's edge, the
# vignetting), no cord into them and the load out of view, taken for the load by main
# e8bc28b with confidence 0.98-0.998: 14/279 (shading 0.090) and 8/875 (cut by the image's
# bottom edge, 0.157). Their light falls off towards the centre (sphere term -0.05, -0.04),
# where a lit sphere's grows.
@pytest.mark.parametrize("seed,index", [(14, 279), (8, 875)])
def test_a_flat_patch_whose_centre_is_not_lit_as_a_spheres_is_no_load(
    seed: int, index: int
) -> None:
    cfg, sc = _scene(seed, index)
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] == 0.0
    tracker = Tracker(cfg)
    hint = _hint(tracker, image, sc)
    # the premise: without the cord's geometry (no cord can be not seen) it is taken
    assert detect(image, cfg.detect, dataclasses.replace(hint, cord_at=None)).found
    msg = tracker.process(Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad))
    assert not msg.valid
    reject = tracker.last_result.best_reject if tracker.last_result else None
    assert reject is not None and reject["sphere_raw"] < 0.0 and reject["sphere"] < 0.5
    assert "weakest: sphere" in explain_miss(reject, cfg.detect)


# A white sheet of the load's size on a dark ground (the variation set's flat look-alikes of
# a white load's colour), the load out of view, in bright light: clipped, so its shading
# cannot be judged, and a light cord (no slit across white). The dark ground beside the
# cord's path would show the cord: none is there. Taken for the load by main 2853988.
# (7/129 replaces 8/441 since session 6: with the sheet drawn at its true size, 8/441's best
# candidate is rejected by its fit first, and the cord is no longer what decides.)
@pytest.mark.parametrize("seed,index", [(7, 129), (12, 137)])
def test_a_clipped_flat_patch_without_its_cord_is_no_load(seed: int, index: int) -> None:
    # the premise: without the cord's colour the sheet is taken for the load
    tracker = _rejected_only_with_the_cord(seed, index, "cord_bgr")
    reject = tracker.last_result.best_reject if tracker.last_result else None
    assert reject is not None
    assert "weakest: cord_missing" in explain_miss(reject, tracker.cfg.detect)


# White lids of the load's size on a dark ground (the variation set's flat look-alikes of a
# white load), the load out of view, in bright light: clipped, so only the missing cord can
# judge them, and it rejects the whole lid. Its rim is then looked for in the lid's blob as a
# merged load's, and the rim's check left ``cord_missing`` out: main 3055d31 took the rim at
# score 0 (confidence 0.79, the cut table's floor), as both renderers did on session 5's
# held-out seed. (7/116 replaces 7/129 since the true-width renderer of session 6, where
# 7/129's rim is no longer taken even without the rule.)
@pytest.mark.parametrize("seed,index", [(7, 116), (7, 803)])
def test_a_clipped_lids_rim_without_its_cord_is_no_load(
    seed: int, index: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg, sc = _scene(seed, index)
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] == 0.0
    frame = Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad)
    assert not Tracker(cfg).process(frame).valid
    # the premise: with the rim's check as it was, the lid's rim is taken
    monkeypatch.setattr(core, "_MERGED_RIM_FACTORS", ("shading", "sphere", "cord_across"))
    tracker = Tracker(cfg)
    msg = tracker.process(frame)
    assert msg.valid and tracker.last_result is not None and tracker.last_result.cut


# Flat look-alikes of the load's colour with the load out of view whose shading passes (a
# blue sheet and lid half in the shade, a white lid in the drone's shadow, a yellow lid):
# no cord runs into them although the textured ground beside its path would show it. Taken
# for the load by main 3055d31 (confidence 0.6-0.99).
@pytest.mark.parametrize("seed,index", [(13, 859), (11, 17), (12, 917)])
def test_a_flat_patch_whose_cord_is_absent_is_no_load(
    seed: int, index: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg, sc = _scene(seed, index)
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] == 0.0
    frame = Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad)
    tracker = Tracker(cfg)
    assert not tracker.process(frame).valid
    reject = tracker.last_result.best_reject if tracker.last_result else None
    assert reject is not None and reject["cord_absent"] < 0.5
    assert "weakest: cord_absent" in explain_miss(reject, cfg.detect)
    # the premise: without the rule the patch is taken
    monkeypatch.setattr(core, "_cord_absent_gate", lambda cand, *args: cand)
    assert Tracker(cfg).process(frame).valid


# Loads whose cord's path runs behind a landing-gear leg from the rim on (a light cord on a
# blue load): the leg stands out from the cord's greys as the ground would, but it is even,
# so it is not ground where the cord must show, and the load is found.
@pytest.mark.parametrize("seed,index", [(11, 514), (14, 510)])
def test_a_cord_behind_a_leg_is_not_absent(
    seed: int, index: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg, sc = _scene(seed, index)
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] >= 0.7
    frame = Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad)
    assert Tracker(cfg).process(frame).valid
    # the premise: if any ground far from the cord's greys would show it, the load is lost
    monkeypatch.setattr(core, "_GROUND_TEXTURE", 0.0)
    assert not Tracker(cfg).process(frame).valid


# With the load out of view, a white disc cut by the image's edge (a light cord's rounded
# end near the lens) under 2/3 in the image, no cord seen running into it: not acquired
# (taken for the load by main 3055d31, confidence 0.99). Loads cut by the edge with at
# least 70 % of them in view are still found (8/87: 0.73 of the fitted disc in the image,
# the cord out of the frame).
def test_a_candidate_mostly_out_of_the_image_is_not_acquired(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    cfg, sc = _scene(17, 101)
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] == 0.0
    frame = Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad)
    tracker = Tracker(cfg)
    assert not tracker.process(frame).valid
    reject = tracker.last_result.best_reject if tracker.last_result else None
    assert reject is not None and reject["in_image"] < 0.5 and reject["in_image_raw"] < 0.67
    assert "weakest: in_image" in explain_miss(reject, cfg.detect)
    cfg_in, sc_in = _scene(8, 87)
    image_in, truth_in = render(sc_in, cfg_in)
    assert truth_in["visible_fraction"] >= 0.7
    load = Frame(image_in, 0, 0, attitude=sc_in.attitude, gimbal_rad=sc_in.gimbal_rad)
    assert Tracker(cfg_in).process(load).valid
    # the premise: without the rule the cord's end is taken
    monkeypatch.setattr(core, "_MIN_IN_IMAGE", 0.0)
    assert Tracker(cfg).process(frame).valid
