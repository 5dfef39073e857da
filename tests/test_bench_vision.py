"""``loadcam bench vision`` splits its frames into clean and cluttered ones
(:func:`loadcam.benchmarks.vision.cluttered`): drawn frames with a known answer."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from loadcam.benchmarks.vision import cluttered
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
