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
from loadcam.render import Scene, render
from loadcam.render.mjrender import render_mujoco, unavailable_reason
from loadcam.track.pipeline import Tracker
from loadcam.types import Frame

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
        assert t_mj["visible_fraction"] == pytest.approx(1.0, abs=1e-6)
        for img in (ours, theirs):
            msg = Tracker(cfg).process(Frame(img, 0, 0, attitude=s.attitude))
            assert msg.valid, msg.reason
            err = math.hypot(msg.pixel[0] - t_ours["pixel"][0], msg.pixel[1] - t_ours["pixel"][1])
            assert err < 0.5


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
        if frac >= 0.999 and msg.valid:
            a, b = np.array(msg.load_ned_m), np.array(truth["load_ned_m"])
            c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
            errors.append(math.degrees(math.acos(min(1.0, c))))
    assert seen >= 20 and empty >= 2
    assert found >= seen - 1, f"recall {found}/{seen}"
    assert false <= 1, f"{false} detections on {empty} frames without the load"
    assert errors and float(np.median(errors)) < 0.1 and max(errors) < 0.5
