"""The default mount (camera 5 cm straight above the attachment point) sees the cable's near
end, a few centimetres from the lens, as a dark disc as wide as the load; the default cord
(40, 40, 40) is inside the black load's HSV range, so near the bottom of a swing the cord
joins the load's blob. Tracking erases the cord's image beyond the load's rim and fits the
rim without the outline the cord leaves (``loadcam.detect.core.erase_cord``, ``_off_cord``);
without that, frames at 3-4 degrees of swing were found up to 12 px off."""

from __future__ import annotations

import math

import numpy as np
import pytest

from loadcam.config import Config
from loadcam.detect.core import Hint, erase_cord
from loadcam.render import Scene, render
from loadcam.track.pipeline import Tracker
from loadcam.types import Attitude, Frame


def _pendulum(cfg: Config, amp_deg: float, frames: int, cable: bool = True):
    """A swing around an ellipse (amplitude ``amp_deg`` in x, 0.6 of it in y) at 30 fps."""
    length = cfg.load.cable_length_m
    w = math.sqrt(9.81 / length)
    for k in range(frames):
        t = k / 30
        sx = math.sin(math.radians(amp_deg) * math.cos(w * t))
        sy = math.sin(math.radians(amp_deg) * 0.6 * math.sin(w * t))
        load = (length * sx, length * sy, length * math.sqrt(1.0 - sx * sx - sy * sy))
        scene = Scene(
            attitude=Attitude(),
            gimbal_rad=(0.0, 0.0),
            load_ned_m=load,
            height_above_ground_m=10.0,
            ground_seed=1,
            noise_sigma=2.0,
            noise_seed=k,
            cable=cable,
        )
        image, truth = render(scene, cfg)
        yield Frame(image, k, int(t * 1e9), attitude=scene.attitude, gimbal_rad=(0.0, 0.0)), truth


@pytest.mark.parametrize("amp_deg", [3.0, 4.0])
def test_a_load_coloured_cord_beside_the_lens_does_not_pull_the_tracked_centre(amp_deg):
    cfg = Config()
    tracker = Tracker(cfg)
    errors = []
    for frame, truth in _pendulum(cfg, amp_deg, 40):
        msg = tracker.process(frame)
        assert msg.valid, msg.reason
        if frame.seq:  # the first frame is acquired, not tracked
            errors.append(math.dist(msg.pixel, truth["pixel"]))
    # the same frames without the cable: median 0.05 px, max 0.10
    assert np.median(errors) < 0.3
    assert max(errors) < 1.0


def test_erase_cord_clears_the_cord_beyond_the_rim_only():
    mask = np.zeros((100, 100), np.uint8)
    mask[40:60, 10:90] = 255  # a bar along the cord's image and beyond
    # from the load's top to the attachment, 2 px wide there, 10 px here
    cord = np.array([(50.0, 50.0, 2.0), (30.0, 50.0, 6.0), (10.0, 50.0, 10.0)])
    hint = Hint(cord_image=cord, cord_disc=(50.0, 50.0, 20.0))  # the disc kept: centre, radius
    erase_cord(mask, (0, 0), hint)
    assert mask[50, 40] == 255  # inside the disc: left alone
    assert mask[50, 25] == 0  # the cord's image beyond the rim: cleared
    assert mask[42, 20] == 255  # beside the cord's narrow part, beyond its width: kept
    assert mask[50, 80] == 255  # the other side, no cord: kept
    # a window elsewhere in the image: the same pixels, by the window's origin
    window = np.full((30, 30), 255, np.uint8)
    erase_cord(window, (10, 35), hint)
    assert window[15, 15] == 0 and window[0, 29] == 255
