"""The tail cut's disc opening (``loadcam.detect.core.disc_opening``): by erode/dilate with a
disc kernel (cheaper for the small discs) and through the exact distance transform (cheaper
for the wide ones) it must give exactly the same pixels, so the choice is speed only."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from loadcam.detect.core import disc_opening


@pytest.mark.parametrize("seed", range(6))
def test_the_tail_cut_opening_is_the_same_by_kernel_and_by_distance_transform(seed: int) -> None:
    """``disc_opening`` by erode/dilate with a disc (small discs: cheaper) gives exactly the
    pixels of the exact distance transform's opening, also for a blob cut by the patch edge."""
    rng = np.random.default_rng(seed)
    for trial in range(40):
        h, w = (int(v) for v in rng.integers(40, 140, 2))
        blob = np.zeros((h, w), np.uint8)
        for _ in range(int(rng.integers(1, 5))):
            centre = (int(rng.integers(0, w)), int(rng.integers(0, h)))
            axes = (int(rng.integers(5, 40)), int(rng.integers(3, 30)))
            cv2.ellipse(blob, centre, axes, float(rng.uniform(0, 180)), 0, 360, 255, -1)
        if trial % 2:
            blob[:, :3] = 255  # the blob runs off the patch
        rho = int(rng.integers(2, 14))
        a = disc_opening(blob, rho, None, by_kernel=True)
        b = disc_opening(blob, rho, None, by_kernel=False)
        assert (a is None) == (b is None)
        if a is not None and b is not None:
            assert np.array_equal(a, b), f"trial {trial} rho {rho}"
