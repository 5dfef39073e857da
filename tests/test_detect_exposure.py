"""The V bound follows the frame's exposure (:mod:`loadcam.detect.exposure`): a white load
over a dark ground found at exposure 0.6, where the configured floor (V >= 120) loses its
shaded side (``detect.v_floor_contrast``); at exposure 0.68 the ground's dark no longer joins
a dark patch into a false detection (``detect.v_ceiling_contrast``); bright frames keep the
configured bounds."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from loadcam.benchmarks.accuracy import colour_thresholds, variation_scenes
from loadcam.config import Config, DetectConfig
from loadcam.detect.exposure import exposure_floor, frame_median_v
from loadcam.render import Scene, render
from loadcam.track.pipeline import Tracker
from loadcam.types import Frame

WHITE_LO, WHITE_HI = colour_thresholds("white")
WHITE = dataclasses.replace(
    Config(), detect=dataclasses.replace(Config().detect, hsv_lo=WHITE_LO, hsv_hi=WHITE_HI)
)


def _with(cfg: Config, **detect: float) -> Config:
    return dataclasses.replace(cfg, detect=dataclasses.replace(cfg.detect, **detect))


def _white_scene(gain: float, load_ned_m: tuple[float, float, float]) -> Scene:
    return Scene(
        load_ned_m=load_ned_m,
        load_bgr=(232, 232, 228),
        ground_gain=0.35,
        exposure_gain=gain,
        noise_sigma=2.0,
    )


HANGING = (0.1, -0.05, 0.99)


def test_a_white_load_at_exposure_0_6_is_found_with_the_floor_following_the_frame() -> None:
    image, truth = render(_white_scene(0.6, HANGING), WHITE)
    assert truth["visible_fraction"] == 1.0
    fixed = Tracker(_with(WHITE, v_floor_contrast=0.0)).process(Frame(image, 0, 0))
    assert not fixed.valid  # the premise: V >= 120 loses the shaded side
    msg = Tracker(WHITE).process(Frame(image, 0, 0))
    assert msg.valid and msg.pixel is not None
    assert math.dist(msg.pixel, truth["pixel"]) < 0.5


@pytest.mark.parametrize("gain", [0.6, 1.0, 1.5])
def test_the_ground_alone_is_no_load_at_any_exposure(gain: float) -> None:
    image, truth = render(_white_scene(gain, (0.0, 0.98, 0.17)), WHITE)  # swung out of view
    assert truth["visible_fraction"] == 0.0
    assert not Tracker(WHITE).process(Frame(image, 0, 0)).valid


def test_the_bounds_are_lowered_only_the_floor_for_a_light_load_the_ceiling_for_a_dark() -> None:
    dim = np.full((48, 64, 3), 40, np.uint8)
    bright = np.full((48, 64, 3), 90, np.uint8)
    white = DetectConfig(hsv_lo=[0, 0, 120], hsv_hi=[179, 90, 255])
    assert frame_median_v(dim) == 40.0
    assert exposure_floor(dim, white).hsv_lo == [0, 0, 64]  # 1.6 x 40
    assert exposure_floor(dim, white).hsv_hi == [179, 90, 255]
    assert exposure_floor(bright, white).hsv_lo == [0, 0, 120]  # 1.6 x 90 > 120: never raised
    off = dataclasses.replace(white, v_floor_contrast=0.0)
    assert exposure_floor(dim, off) is off
    black = DetectConfig()  # V <= 60
    assert exposure_floor(dim, black).hsv_hi == [179, 255, 24]  # 0.6 x 40
    assert exposure_floor(dim, black).hsv_lo == [0, 0, 0]
    assert exposure_floor(np.full((48, 64, 3), 160, np.uint8), black) is black  # 96 > 60
    off = dataclasses.replace(black, v_ceiling_contrast=0.0)
    assert exposure_floor(dim, off) is off


# White loads of the tuning seeds (our renderer) at exposure 0.60-0.63 that the fixed floor
# (V >= 120) missed: the shaded side below it left a crescent of 0.35-0.4 x the load's area.
@pytest.mark.parametrize("seed,index", [(7, 756), (8, 336), (8, 371)])
def test_white_loads_at_dark_exposure_of_the_tuning_seeds_are_found(seed: int, index: int) -> None:
    *_, (cfg, sc, values) = variation_scenes(seed, index + 1)
    assert values["load"] == "white" and values["exposure"] == "dark"
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] >= 0.7
    frame = Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad)
    assert not Tracker(_with(cfg, v_floor_contrast=0.0)).process(frame).valid
    msg = Tracker(cfg).process(frame)
    assert msg.valid and msg.load_ned_m is not None
    va, vb = np.asarray(msg.load_ned_m), np.asarray(sc.load_ned_m)
    cos = float(va @ vb / np.linalg.norm(va) / np.linalg.norm(vb))
    assert math.degrees(math.acos(min(1.0, cos))) < 0.5


def test_a_brown_ball_at_dark_exposure_is_no_load_with_the_ceiling_following_the_frame() -> None:
    """9/256 (tuning seed, exposure 0.68, the load out of view): a brown ball of the load's
    size on the ground (V 64-71 here) is inside the fixed ceiling (V <= 70) and passes as the
    load; the ceiling at 0.6 x the frame's median (59) leaves most of it out."""
    *_, (cfg, sc, values) = variation_scenes(9, 257)
    assert values["load"] == "black" and values["exposure"] == "dark"
    image, truth = render(sc, cfg)
    assert truth["visible_fraction"] == 0.0
    frame = Frame(image, 0, 0, attitude=sc.attitude, gimbal_rad=sc.gimbal_rad)
    assert Tracker(_with(cfg, v_ceiling_contrast=0.0)).process(frame).valid  # the premise
    assert not Tracker(cfg).process(frame).valid


def test_the_count_tells_whether_the_bound_stands_as_the_median_would() -> None:
    """``exposure_floor`` first counts the sample's pixels below the least median that keeps
    the configured bound; it must decide as the median itself does, at any exposure."""
    from loadcam.detect.exposure import _least_keeping, _median_at_least, _median_v, _sample

    rng = np.random.default_rng(10)
    for _ in range(300):
        h, w = int(rng.integers(16, 200)), int(rng.integers(16, 200))
        image = rng.normal(rng.integers(0, 256), rng.uniform(1, 60), (h, w, 3))
        sample = _sample(np.clip(image, 0, 255).astype(np.uint8))
        median = _median_v(sample)
        for contrast, bound in ((0.6, 60), (1.6, 120), (1.6, 1), (2.5, 200), (0.01, 3)):
            keeps = max(int(contrast * median), 1) >= bound
            assert _median_at_least(sample, _least_keeping(contrast, bound)) == keeps


def test_one_channel_read_in_place_never_decides_otherwise(monkeypatch: pytest.MonkeyPatch) -> None:
    """``exposure_floor`` first reads the green of the sampled pixels in place
    (``_green_at_least``): it may only say that the bound stands where the sample's count
    says so, it reads the sample's very pixels when the sides are multiples of the step (and
    declines otherwise), and it settles most bright frames; the lowered config is the same
    with it or without it, on frames from dark to bright."""
    from loadcam.detect import exposure

    rng = np.random.default_rng(12)
    settled = lowered = 0
    dark, light = Config().detect, WHITE.detect
    for _ in range(300):
        h, w = (int(rng.integers(2, 20)) * 16 for _ in range(2))
        if rng.uniform() < 0.2:
            h, w = h + int(rng.integers(1, 16)), w + int(rng.integers(1, 16))
        base = rng.integers(0, 256, 3)
        image = rng.normal(base, rng.uniform(1, 60), (h, w, 3))
        image = np.clip(image, 0, 255).astype(np.uint8)
        if h % 16 == 0 and w % 16 == 0:
            assert np.array_equal(exposure._sample(image), image[::16, ::16])
        else:
            assert not exposure._green_at_least(image, 1)
        for m in (1, 40, 120, 200, 255):
            if exposure._green_at_least(image, m):
                settled += 1
                assert exposure._median_at_least(exposure._sample(image), m)
        got = [exposure_floor(image, p) for p in (dark, light)]
        lowered += sum(g is not p for g, p in zip(got, (dark, light)))
        monkeypatch.setattr(exposure, "_green_at_least", lambda *a: False)
        assert [exposure_floor(image, p) for p in (dark, light)] == got
        monkeypatch.undo()
    assert settled > 300 and lowered > 10  # the lowered configs too
