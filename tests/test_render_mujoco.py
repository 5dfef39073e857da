"""The second, independent renderer (MuJoCo, offscreen EGL/OSMesa): same scenes, same exact
truth; a small set (36 frames, every variation on) tracked by the real tracker. Skips with
the reason when MuJoCo cannot render offscreen here (``.ci/run`` installs what it needs)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from loadcam.benchmarks.accuracy import variation_scene
from loadcam.config import Config
from loadcam.render import Scene, render, whole_in_view
from loadcam.render.mjrender import render_mujoco, unavailable_reason
from loadcam.track.pipeline import Tracker
from loadcam.types import Frame
from tests.test_render_realism import COLUMNS, cord_widths, true_widths

REASON = unavailable_reason()
pytestmark = pytest.mark.skipif(REASON is not None, reason=f"MuJoCo offscreen: {REASON}")


def test_both_renderers_agree_on_where_the_load_is() -> None:
    cfg = Config()
    cfg = dataclasses.replace(
        cfg, mount=dataclasses.replace(cfg.mount, camera_from_attachment_m=[0.0, 0.05, -0.02])
    )
    for load in [(0.0, 0.0, 1.0), (0.3, -0.2, 0.93), (-0.35, 0.1, 0.93)]:
        n = math.sqrt(sum(x * x for x in load))
        s = Scene(load_ned_m=tuple(x / n for x in load), cable=True)  # type: ignore[arg-type]
        ours, t_ours = render(s, cfg)
        theirs, t_mj = render_mujoco(s, cfg)
        assert ours.shape == theirs.shape and theirs.dtype == np.uint8
        assert t_mj["pixel"] == t_ours["pixel"]
        # the whole load in view but for its thin cord, which hides the same share in both
        assert whole_in_view(t_mj) and whole_in_view(t_ours)
        assert t_mj["visible_fraction"] == pytest.approx(t_ours["visible_fraction"], abs=0.03)
        for img in (ours, theirs):
            msg = Tracker(cfg).process(Frame(img, 0, 0, attitude=s.attitude))
            assert msg.valid, msg.reason
            err = math.hypot(msg.pixel[0] - t_ours["pixel"][0], msg.pixel[1] - t_ours["pixel"][1])
            assert err < 0.5


# The camera 5 cm above and 2 cm beside the attachment point; a load 22 deg off the vertical
# on the line camera -> attachment point sees its cord end-on (the top end 5 cm from the lens).
ABOVE = [0.0, 0.02, -0.05]
END_ON = (0.0, -0.02 / math.hypot(0.02, 0.05), 0.05 / math.hypot(0.02, 0.05))


@pytest.mark.parametrize(
    ("load", "cord_m", "lo", "hi"),
    [
        (END_ON, 0.008, 0.0, 0.01),  # the cord's end, a disc wider than the load, over it
        (END_ON, 0.003, 0.55, 0.75),  # a 3 mm cord's end, a disc narrower than the load
        ((0.0, 0.0, 1.0), 0.003, 0.9, 0.98),  # a thin cord across the ball
        ((0.0, 0.0, 1.0), 0.008, 0.84, 0.95),
    ],
)
def test_both_renderers_count_the_cord_alike(
    load: tuple[float, float, float], cord_m: float, lo: float, hi: float
) -> None:
    cfg = Config()
    cfg = dataclasses.replace(
        cfg, mount=dataclasses.replace(cfg.mount, camera_from_attachment_m=ABOVE)
    )
    s = Scene(load_ned_m=load, cable=True, cable_diameter_m=cord_m)
    _, ours = render(s, cfg)
    _, theirs = render_mujoco(s, cfg)
    for truth in (ours, theirs):
        assert lo <= truth["visible_fraction"] <= hi
        assert truth["visible_fraction"] + truth["cord_hidden_fraction"] > 0.999
    # ours drew the cord 1.0-1.4 px too wide (cv2.fillPoly's anti-aliasing) and hid 0.027
    # more of the load than MuJoCo on the end-on 3 mm scene; its exact coverage: 0.002
    assert theirs["visible_fraction"] == pytest.approx(ours["visible_fraction"], abs=0.015)


@pytest.mark.parametrize("cord_m", [0.002, 0.003, 0.008])
def test_both_renderers_draw_the_cord_equally_wide(cord_m: float) -> None:
    """Down every column where it runs from the lens to the load (2-35 px wide), the cord
    covers the same width in both: MuJoCo's is within 0.25 px of f * d / z (its 2x
    multisampling and pixel rounding), ours exact (it was 1.0-1.4 px wider than both)."""
    theirs = cord_widths(render_mujoco, cord_m, COLUMNS)
    assert theirs == pytest.approx(true_widths(cord_m, COLUMNS), abs=0.3)
    assert cord_widths(render, cord_m, COLUMNS) == pytest.approx(theirs, abs=0.3)


def test_a_small_mujoco_set_with_every_variation() -> None:
    """36 scenes of the accuracy benchmark's variation set, rendered by MuJoCo: recall on
    frames with >= 70 % of the load in view, no detection where it is out of view, and the
    swing direction within 0.5 deg on fully visible frames."""
    rng = np.random.default_rng(10)
    seen = found = empty = false = 0
    errors = []
    for i in range(36):
        cfg, scene, _ = variation_scene(rng, i)
        img, truth = render_mujoco(scene, cfg)
        msg = Tracker(cfg).process(
            Frame(img, i, 0, attitude=scene.attitude, gimbal_rad=scene.gimbal_rad)
        )
        frac = truth["visible_fraction"]
        if frac >= 0.7:
            seen += 1
            found += msg.valid
        elif frac == 0.0:
            empty += 1
            false += msg.valid
        if whole_in_view(truth) and msg.valid:
            a, b = np.array(msg.load_ned_m), np.array(truth["load_ned_m"])
            c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
            errors.append(math.degrees(math.acos(min(1.0, c))))
    assert seen >= 20 and empty >= 2
    assert found >= seen - 1, f"recall {found}/{seen}"
    assert false <= 1, f"{false} detections on {empty} frames without the load"
    assert errors and float(np.median(errors)) < 0.1 and max(errors) < 0.5
