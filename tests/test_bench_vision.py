"""``loadcam bench vision`` splits its frames into clean and cluttered ones
(:func:`loadcam.benchmarks.vision.cluttered`): drawn frames with a known answer."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from loadcam.benchmarks.vision import cluttered, full_frame_verdict
from loadcam.config import DetectConfig

R = 27.0
LOAD = (300, 200)


def frame(*extra: tuple[str, tuple[int, int], int]) -> np.ndarray:
    img = np.full((480, 640, 3), 150, np.uint8)
    cv2.circle(img, LOAD, round(R), (20, 20, 20), -1, cv2.LINE_AA)
    for kind, centre, size in extra:
        if kind == "disc":
            cv2.circle(img, centre, size, (25, 25, 25), -1)
        else:
            x, y = centre
            cv2.rectangle(img, (x, y), (x + size, y + size // 2), (25, 25, 25), -1)
    return img


@pytest.mark.parametrize(
    ("extra", "want"),
    [
        ((), False),  # the load alone
        ((("disc", (100, 100), 6),), False),  # a speck: below a quarter of the load's area
        ((("disc", (500, 350), 27),), True),  # a dark disc of the load's size elsewhere
        ((("rect", (320, 180), 70),), True),  # a dark patch merged with the load
    ],
)
def test_cluttered_frames_are_told_from_clean_ones(extra: tuple, want: bool) -> None:
    assert cluttered(frame(*extra), DetectConfig(), R, (float(LOAD[0]), float(LOAD[1]))) is want


def _result(all_: float, hsv: float, clean: float | None, cluttered: float | None) -> dict:
    out: dict = {"ratio_full_vs_baseline": all_, "ratio_full_hsv_vs_baseline_hsv": hsv}
    for kind, ratio in (("clean", clean), ("cluttered", cluttered)):
        out[kind] = (
            {"frames": 0} if ratio is None else {"frames": 5, "ratio_full_vs_baseline": ratio}
        )
    return out


@pytest.mark.parametrize(
    ("ratios", "ok", "failed"),
    [
        # session 5's run: the median of all frames passed, the cluttered frames did not
        ((0.87, 0.61, 0.52, 2.84), False, {"cluttered"}),
        ((0.95, 0.61, 0.50, 0.98), True, set()),
        ((1.09, 0.61, 0.52, 2.7), False, {"all", "cluttered"}),
        ((0.9, 1.2, 0.5, 0.9), False, {"hsv"}),
        ((0.5, 0.6, 0.5, None), True, set()),  # no cluttered frame: that group is not checked
    ],
)
def test_full_frame_target_holds_on_each_group(ratios: tuple, ok: bool, failed: set) -> None:
    verdict = full_frame_verdict(_result(*ratios))
    assert verdict["ok_full"] is ok
    assert {g for g, good in verdict["ok_full_by_group"].items() if not good} == failed
