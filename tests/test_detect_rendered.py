"""The detector and tracker on rendered scenes with known truth (loadcam.render), table
driven: centre, edge, partly and wholly out of view, a dark patch of the load's area, low
light, a red load across the hue wrap, motion blur, JPEG, a black frame."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from loadcam.benchmarks.accuracy import LOAD_COLOURS, variation_scene, variation_scenes
from loadcam.config import Config
from loadcam.detect import Hint, core, detect
from loadcam.detect.tuning import explain_miss
from loadcam.geometry import Rig, camera_from_config, load_from_swing, pixel_from_load
from loadcam.render import GroundPatch, Scene, render
from loadcam.track.pipeline import Tracker
from loadcam.types import Attitude, Frame

CFG = Config()
RED_CFG = dataclasses.replace(
    CFG, detect=dataclasses.replace(CFG.detect, hsv_lo=[170, 100, 60], hsv_hi=[8, 255, 255])
)
CAM = camera_from_config(CFG.camera)
F = CFG.camera.camera_matrix[0][0]


def at_pixel(u: float, v: float) -> tuple[float, float, float]:
    """The load vector whose centre projects to (u, v) with a level camera and vehicle."""
    x, y = (u - CFG.camera.camera_matrix[0][2]) / F, (v - CFG.camera.camera_matrix[1][2]) / F
    # camera x = east, camera y = south (image top to the nose = north) at yaw 0.
    swing_about_north, swing_about_east = math.atan(x), math.atan(-y)
    for _ in range(20):  # refine with the exact projection (camera 5 cm above the attachment)
        load = load_from_swing((swing_about_north, swing_about_east), CFG.load.cable_length_m)
        p = pixel_from_load(load, Rig.from_config(CFG, CAM), Attitude(), None)
        assert p is not None
        swing_about_north += (u - p[0]) / F * 0.9
        swing_about_east -= (v - p[1]) / F * 0.9
    return load


def scene(u: float, v: float, **kw: object) -> Scene:
    """The load at pixel (u, v) on its cord, as every real view has it (the detector looks
    for the cord: ``load.cable_visible``)."""
    kw = {"cable": True, **kw}
    return Scene(load_ned_m=at_pixel(u, v), noise_sigma=2.0, **kw)  # type: ignore[arg-type]


def patch_beside(u: float, v: float, shape: str, aspect: float) -> GroundPatch:
    # A ground patch ~1.8 m below, north-east of the load's ground point, about the load's
    # apparent area (a 0.1 m disc at 1.05 m looks like a 0.18 m disc at 1.85 m).
    return GroundPatch(
        ne_m=(0.35, 0.4), size_m=0.18 / math.sqrt(aspect), shape=shape, aspect=aspect
    )


# name, scene, config, valid expected, reason, pixel tolerance vs truth (px)
CASES = [
    ("centre", scene(319.5, 239.5), CFG, True, "ok", 0.3),
    ("off_centre", scene(520.0, 90.0), CFG, True, "ok", 0.3),
    ("edge_70pct", scene(12.0, 240.0), CFG, True, "ok", 1.0),
    ("partly_out_20pct", scene(-18.0, 240.0), CFG, False, None, 0.0),
    # (no cord: the cord into a load beyond the edge crosses the view, a blob: bad_shape)
    ("out_of_view", scene(-120.0, 240.0, cable=False), CFG, False, "nothing", 0.0),
    (
        "bar_of_the_load_area",
        scene(200.0, 200.0, patches=(patch_beside(200, 200, "rect", 0.3),)),
        CFG,
        True,
        "ok",
        0.3,
    ),
    (
        "cross_of_the_load_area",
        scene(200.0, 200.0, patches=(patch_beside(200, 200, "cross", 1.0),)),
        CFG,
        True,
        "ok",
        0.3,
    ),
    ("low_light", scene(400.0, 300.0, exposure_gain=0.45), CFG, True, "ok", 0.5),
    # with its cord, as every real view has it: a dark cord must show across a red load
    # (detect.min_cord_across; a red load without one is taken for a flat red patch)
    (
        "red_load_hue_wrap",
        scene(250.0, 180.0, load_bgr=(20, 10, 200), cable=True),
        RED_CFG,
        True,
        "ok",
        0.5,
    ),
    ("motion_blur", scene(300.0, 260.0, blur_px=8.0, blur_angle_rad=0.4), CFG, True, "ok", 0.6),
    ("jpeg_60", scene(330.0, 220.0, jpeg_quality=60), CFG, True, "ok", 0.5),
]


@pytest.mark.parametrize(
    ("name", "sc", "cfg", "valid", "reason", "tol"), CASES, ids=[c[0] for c in CASES]
)
def test_rendered_cases(
    name: str, sc: Scene, cfg: Config, valid: bool, reason: str | None, tol: float
) -> None:
    image, truth = render(sc, cfg)
    msg = Tracker(cfg).process(Frame(image, 0, 0, attitude=sc.attitude))
    assert msg.valid is valid, (msg.reason, truth)
    if reason is not None:
        assert msg.reason == reason
    if valid:
        assert math.dist(msg.pixel, truth["pixel"]) <= tol
        err = math.degrees(max(abs(a - b) for a, b in zip(msg.swing_rad, truth["swing_rad"])))
        assert err < 0.1
    else:
        assert msg.pixel is None and msg.load_ned_m is None


def test_the_red_load_is_not_seen_by_the_black_thresholds() -> None:
    sc = scene(250.0, 180.0, load_bgr=(20, 10, 200))
    image, _ = render(sc, CFG)
    assert not detect(image, CFG.detect, None).found


def test_a_rendered_patch_alone_is_rejected() -> None:
    for shape, aspect in (("rect", 0.3), ("cross", 1.0)):
        sc = scene(-300.0, 240.0, patches=(patch_beside(200, 200, shape, aspect),))
        image, truth = render(sc, CFG)
        assert not truth["visible"]
        assert (image.max(axis=2) <= 60).sum() > 1000  # the patch is there and dark
        msg = Tracker(CFG).process(Frame(image, 0, 0))
        assert not msg.valid and msg.reason in ("bad_shape", "wrong_size")


def test_black_and_malformed_frames_are_misses_with_reasons() -> None:
    tracker = Tracker(CFG)
    black = tracker.process(Frame(np.zeros((480, 640, 3), np.uint8), 0, 0))
    assert not black.valid and black.reason == "too_big"
    assert detect(np.zeros((0, 0, 3), np.uint8), CFG.detect, None).reason == "bad_image"
    assert tracker.counters["misses"] == {"too_big": 1}


def test_the_coarse_pass_finds_what_the_full_frame_search_finds() -> None:
    from loadcam.benchmarks.accuracy import bench_scene
    from loadcam.geometry import expected_radius_px

    rng = np.random.default_rng(11)
    found = 0
    for i in range(30):
        cfg, sc = bench_scene(rng, i)
        image, _ = render(sc, cfg)
        hint = Hint(
            None, expected_radius_px(Rig.from_config(cfg, CAM), sc.attitude, sc.gimbal_rad, None)
        )
        for params in (
            cfg.detect,
            RED_CFG.detect,
            dataclasses.replace(cfg.detect, hsv_lo=[0, 0, 5]),
        ):
            coarse = detect(image, params, hint)
            full = detect(image, dataclasses.replace(params, coarse=False), hint)
            assert (coarse.found, coarse.reason, coarse.pixel) == (
                full.found,
                full.reason,
                full.pixel,
            )
            found += coarse.found
    assert found > 20


def test_coarse_boxes_cover_small_blobs_and_give_up_on_black() -> None:
    from loadcam.detect import coarse_boxes

    assert coarse_boxes(np.zeros((480, 640, 3), np.uint8), CFG.detect) is None
    image, truth = render(scene(100.5, 400.5), CFG)
    boxes = coarse_boxes(image, CFG.detect)
    assert boxes is not None and any(
        x <= truth["pixel"][0] < x + w and y <= truth["pixel"][1] < y + h for x, y, w, h in boxes
    )
    speck = np.full((480, 640, 3), 200, np.uint8)
    speck[300:307, 200:207] = 10  # 49 px: above min_area_px, a 3-4 px dot at half size
    boxes = coarse_boxes(speck, CFG.detect)
    assert boxes is not None and len(boxes) == 1
    x, y, w, h = boxes[0]
    assert x <= 200 and x + w >= 207 and y <= 300 and y + h >= 307


def _variation(seed: int, index: int, flat: bool = False) -> tuple[Config, Scene]:
    """Scene ``index`` of the variation set's ``seed``; ``flat``: with the flat ellipses
    (as the bench draws it, :func:`variation_scenes`)."""
    if flat:
        *_, (cfg, sc, _) = variation_scenes(seed, index + 1)
        return cfg, sc
    rng = np.random.default_rng(seed)
    for i in range(index + 1):
        cfg, sc, _ = variation_scene(rng, i)
    return cfg, sc


def _assert_found_within(seed: int, index: int, deg: float, flat: bool = False) -> None:
    """Scene ``index`` of tuning seed ``seed`` (>= 70 % of the load in view but for its
    cord: 8/284's load is 74 % inside the image and its light cord hides 6 % of it): found,
    its direction within ``deg`` of the truth."""
    cfg, sc = _variation(seed, index, flat)
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] + truth["cord_hidden_fraction"] >= 0.7
    msg = Tracker(cfg).process(Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad))
    assert msg.valid, msg.reason
    assert msg.load_ned_m is not None
    va, vb = np.asarray(msg.load_ned_m), np.asarray(sc.load_ned_m)
    err = math.degrees(
        math.acos(min(1.0, float(va @ vb / np.linalg.norm(va) / np.linalg.norm(vb))))
    )
    assert err < deg


# Scenes of the accuracy bench's tuning seeds (7, 8; never the reported seed 2026) that
# the detector of session 1 missed: a light cord half the load's radius wide at the rim on a
# white load (8/161, 8/284), a dark cord widening to the image edge on a glossy black
# load at the image corner (7/315). Session 1's tail cut (one opening, 0.6 R across) left
# the cord on; the wider openings cut it off.
@pytest.mark.parametrize("seed,index", [(8, 161), (8, 284), (7, 315)])
def test_wide_cords_in_the_loads_colour_are_cut_off(seed: int, index: int) -> None:
    _assert_found_within(seed, index, 0.5)


def test_a_lumpy_patch_trimmed_round_by_a_wide_opening_is_no_load() -> None:
    """7/11: the load is out of view; a lumpy dark patch of its size, which the widest
    opening trims into a round core (a false detection before the tail's reach and extent
    were checked), is no load."""
    cfg, sc = _variation(7, 11)
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] == 0.0
    msg = Tracker(cfg).process(Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad))
    assert not msg.valid


def _off(**detect: float) -> Config:
    return dataclasses.replace(CFG, detect=dataclasses.replace(CFG.detect, **detect))


def test_an_elliptic_patch_of_the_loads_size_is_not_the_sphere() -> None:
    """A flat dark ellipse (aspect 0.6) of the load's apparent size near the image centre:
    a sphere there would project to a near circle, so the outline gate
    (``detect.max_outline_mismatch``) rejects it (the shading gate off, to see this one).
    With both gates off it is a false detection."""
    sc = scene(-300.0, 240.0, patches=(patch_beside(200, 200, "ellipse", 0.6),))
    image, truth = render(sc, CFG)
    assert not truth["visible"]
    off = _off(max_outline_mismatch=0, min_shading=0)
    assert Tracker(off).process(Frame(image, 0, 0)).valid  # the premise: shape alone passes it
    tracker = Tracker(_off(min_shading=0))
    msg = tracker.process(Frame(image, 0, 0))
    assert not msg.valid and msg.reason == "bad_shape"
    assert tracker.counters["misses_by_gate"] == {"outline": 1}


def test_a_flat_round_patch_of_the_loads_size_is_not_the_sphere() -> None:
    """A flat dark ellipse of aspect 0.9 (a stain, a lid) of the load's apparent size: its
    outline is close enough to a sphere's to pass the outline gate, but off it enough
    (mismatch 0.13) that the shading gate (``detect.min_shading``) wants clear shading, and
    it is evenly dark, where a lit sphere is brighter towards the sun. The gate rejects it
    and says so; the load itself passes it."""
    sc = scene(-300.0, 240.0, patches=(patch_beside(200, 200, "ellipse", 0.9),))
    image, truth = render(sc, CFG)
    assert not truth["visible"]
    assert Tracker(_off(min_shading=0)).process(Frame(image, 0, 0)).valid  # the premise
    tracker = Tracker(CFG)
    msg = tracker.process(Frame(image, 0, 0))
    assert not msg.valid and msg.reason == "bad_shape"
    assert tracker.counters["misses_by_gate"] == {"shading": 1}
    reject = tracker.last_result.best_reject
    assert reject is not None and reject["shading_raw"] < reject["shading_need"]
    assert "weakest: shading" in explain_miss(reject, CFG.detect)
    assert "detect.min_shading" in explain_miss(reject, CFG.detect)
    load, truth = render(scene(200.0, 200.0), CFG)
    found = Tracker(CFG).process(Frame(load, 0, 0))
    assert found.valid and found.pixel is not None
    assert math.dist(found.pixel, truth["pixel"]) < 1.0


# Black loads of the tuning seeds (7, 8, 9) merged with a dark rectangle, a cross or a big
# dark disc, most with a light cord's slit and a highlight as well, which session 2's
# detector missed: the rim search in the image's edges needed 70 % of the circle and a
# full disc. 7/366, 8/330 and 8/454 (at the image edge) are found by the rim in the blob's
# outline; 8/732 and 9/670 by the edges with the slit and highlight allowed.
# Since session 6 our renderer draws the cord and the patches at their true width (they were
# ~1.4 px too wide), and the detector missed two of them until session 7: 9/670 (the load
# inside a big dark disc, 4.3x the expected area: a circle on the disc's outline passed as
# its rim, the sphere's gates rejected it, and its own rim in the image's edges was not looked
# for; now it is, when the outline's rim fails them) and 8/454 (at the left edge through the
# pincushion lens, where the sphere's image is an ellipse of axis ratio 0.83: the outline's
# rim fitted as a circle had a residual of 1.002 px, over the 1 px limit, and now is fitted
# with the sphere's shape there: 0.1 px from the truth).
@pytest.mark.parametrize(
    "seed,index",
    [
        (7, 366),
        (8, 330),
        (8, 454),
        (8, 732),
        (9, 670),
    ],
)
def test_a_black_load_merged_with_a_dark_patch_is_found(seed: int, index: int) -> None:
    _assert_found_within(seed, index, 0.5)


# Lumpy dark patches of the load's size (tuning seeds; the load out of view), whose outline
# has half a circle of the load's radius in it: the merged rim search must not take them
# (a dent inside the ring, too little beyond the circle, or flat shading).
@pytest.mark.parametrize("seed,index", [(7, 11), (7, 249), (9, 212), (9, 740)])
def test_a_lumpy_patch_is_no_merged_load(seed: int, index: int) -> None:
    cfg, sc = _variation(seed, index)
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] == 0.0
    msg = Tracker(cfg).process(Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad))
    assert not msg.valid


def test_the_look_alikes_come_from_streams_of_their_own() -> None:
    """The variation set's flat ellipses (black loads, the second stream) and look-alikes in
    the load's colour (the other loads, the third) do not change the scenes drawn from the
    seed's first stream: the same seed gives the same scenes with and without them, but for
    the added patches; a black load's scene is what it was before the third stream."""
    plain, first = np.random.default_rng(7), np.random.default_rng(7)
    flat = np.random.default_rng([7, 1])
    added = {"black": 0, "colour": 0}
    for i, (cfg, sc, values) in enumerate(variation_scenes(7, 60)):
        cfg0, sc0, values0 = variation_scene(plain, i)
        _, sc_flat, _ = variation_scene(first, i, flat)
        assert values == values0 and cfg == cfg0
        assert dataclasses.replace(sc, patches=sc0.patches) == sc0
        extra = sc.patches[len(sc0.patches) :]
        assert sc.patches[: len(sc0.patches)] == sc0.patches
        if values["load"] == "black":
            assert sc == sc_flat
            assert all(p.shape == "ellipse" and p.aspect >= 0.6 for p in extra)
            added["black"] += len(extra)
        else:
            assert sc_flat == sc0
            colour = np.array(LOAD_COLOURS[values["load"]], float)
            for p in extra:
                assert p.shape in ("ellipse", "rect") and p.aspect >= 0.6
                ratio = np.array(p.bgr, float) / np.maximum(colour, 1.0)
                assert ((ratio > 0.45) & (ratio < 1.15)).all()  # the load's paint, lit or shaded
            added["colour"] += len(extra)
    assert added["black"] > 0 and added["colour"] > 0


@pytest.mark.parametrize("seed,index", [(7, 778), (8, 273)])
def test_a_patch_cut_by_the_image_edge_does_not_hide_the_load(seed: int, index: int) -> None:
    """Tuning seeds 7 and 8 with the flat ellipses: a flat patch cut by the image's top
    edge fits a centre just outside the image and passes, while the load, merged with a dark
    patch, is found only by the merged rim search. The frame was a miss ("geometry: pixel
    ... is outside the image"); a candidate centred in the image is now preferred, and the
    merged search runs when there is none."""
    _assert_found_within(seed, index, 0.5, flat=True)


def _found_off_by(seed: int, index: int) -> float:
    """Scene ``index`` of tuning seed ``seed`` with the look-alikes in the load's colour
    (:func:`variation_scenes`), acquired: the angle (deg) between the answer's direction
    and the load's (>= 70 % of whose disc is in view)."""
    cfg, sc = _variation(seed, index, flat=True)
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] >= 0.7
    msg = Tracker(cfg).process(Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad))
    assert msg.valid, msg.reason
    assert msg.load_ned_m is not None
    va, vb = np.asarray(msg.load_ned_m), np.asarray(sc.load_ned_m)
    return math.degrees(
        math.acos(min(1.0, float(va @ vb / np.linalg.norm(va) / np.linalg.norm(vb))))
    )


# Loads of the tuning seeds merged with a look-alike of their own colour (a lid, a sheet):
# the union's ellipse passed the gates weakly (score 0.35-0.44, 1.40-1.78 x the expected
# area, 0.55-0.72 of its outline on it), so the merged search never ran and the answer was
# the union's centre, 10-17 px (1.06-1.70 deg) off. Now a weak pass that looks merged is
# searched for the load's rim (``_may_be_merged``): found 0.04-0.21 px from the truth. 7/707's
# cord is wide beside it, so the tracker looks for its centre again (``_clear_of_cord``), and
# that look must split the rim out too.
@pytest.mark.parametrize("seed,index", [(7, 53), (10, 993), (12, 744), (17, 826), (7, 707)])
def test_a_load_merged_with_a_look_alike_of_its_colour_is_split_out(
    seed: int, index: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert _found_off_by(seed, index) < 0.1
    monkeypatch.setattr(core, "_SPLIT_SCORE", 0.0)  # the premise: the union alone is > 1 deg off
    assert _found_off_by(seed, index) > 1.0


# Loads found alone but larger than the expected size (1.37-1.49 x, near the image's edge)
# pass at 0.77-0.79 with every outline point on their ellipse: no merge, and the rim search
# in their outline would move the answer to a wrong place (both > 1 deg off with the score
# bound lifted to 0.9 and no ``_SPLIT_INLIERS`` bound).
@pytest.mark.parametrize("seed,index", [(8, 931), (12, 516)])
def test_a_lone_load_larger_than_expected_is_not_split(
    seed: int, index: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert _found_off_by(seed, index) < 0.1
    monkeypatch.setattr(core, "_SPLIT_INLIERS", 1.01)
    monkeypatch.setattr(core, "_SPLIT_SCORE", 0.9)
    assert _found_off_by(seed, index) > 1.0
