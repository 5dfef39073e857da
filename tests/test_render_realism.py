"""loadcam's renderer, issue 10's realism: the cable from the real attachment point with
its true width and colour, specular highlights, body-fixed legs that hide the load (and
count in the truth), vignetting, white balance, motion blur from the angular rate, and
OpenCV lens distortion end to end (render -> track -> truth)."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from loadcam.config import Config
from loadcam.render import Scene, render, whole_in_view
from loadcam.render.renderer import blur_from_rate
from loadcam.track.pipeline import Tracker
from loadcam.types import Frame

BESIDE = [0.0, 0.05, -0.02]  # the camera 5 cm to the right of the attachment point


def config(**camera: object) -> Config:
    cfg = Config()
    mount = dataclasses.replace(cfg.mount, camera_from_attachment_m=BESIDE)
    cam = dataclasses.replace(cfg.camera, **camera) if camera else cfg.camera
    return dataclasses.replace(cfg, mount=mount, camera=cam)


def unit(v: tuple[float, float, float]) -> tuple[float, float, float]:
    n = math.sqrt(sum(x * x for x in v))
    return (v[0] / n, v[1] / n, v[2] / n)


def test_the_cable_has_its_true_width_and_colour() -> None:
    cfg = config()
    base = Scene(load_ned_m=(0.0, 0.0, 1.0), shadows=False, ambient=1.0)
    plain, _ = render(base, cfg)
    img, _ = render(dataclasses.replace(base, cable=True, cable_rgb=(250, 10, 10)), cfg)
    red = (img[..., 2].astype(int) - img[..., 1].astype(int)) > 150
    assert red.any(), "no cable drawn"
    # The camera is 5 cm right of the attachment point, so the cable runs along image -x
    # (body y = camera x) from the left edge to the load; at column u its distance from the
    # camera is known, and its width there must be f * d / z.
    fx = cfg.camera.camera_matrix[0][0]
    cx = cfg.camera.camera_matrix[0][2]
    for u in (60, 150, 240):
        x_n = (u - cx) / fx  # normalised image x of that column
        # the cable is the line from (-0.05, 0, 0.02) to (-0.05 + 0, 0, 0.97) in camera x,y,z
        # (the load straight down), so x = -0.05 at every depth: z = -0.05 / x_n
        z = -0.05 / x_n
        if not 0.02 < z < 0.95:
            continue
        width = red[:, u].sum()
        expected = fx * cfg.load.cable_diameter_m / z
        assert width == pytest.approx(expected, abs=2.0), (u, width, expected)
    assert not (((plain[..., 2].astype(int) - plain[..., 1].astype(int)) > 150).any())


def cord_coverage(img: np.ndarray, bare: np.ndarray) -> np.ndarray:
    """Each pixel's share of the cord, from the image with and without it: the step from
    the ground's colour towards the cord's own (the median of the pixels it changes most:
    where it covers whole pixels, near the lens)."""
    step = img.astype(float) - bare.astype(float)
    size = np.linalg.norm(step, axis=2)
    whole = size >= np.percentile(size[size > 0], 99)
    cord = np.median(img[whole].astype(float), axis=0)
    towards = cord[None, None, :] - bare.astype(float)
    reach = (towards * towards).sum(axis=2)
    share = (step * towards).sum(axis=2) / np.maximum(reach, 1.0)
    return np.where(reach > 60.0**2, share, 0.0)  # only where the cord stands out


def cord_widths(draw: object, cord_m: float, columns: tuple[int, ...]) -> list[float]:
    """The cord's width (px, its coverage summed down each column) where it runs along
    image -x from the camera 5 cm beside the attachment point to a load straight below."""
    cfg = config()
    s = Scene(
        load_ned_m=(0.0, 0.0, 1.0),
        shadows=False,
        ambient=1.0,
        cable=True,
        cable_diameter_m=cord_m,
        cable_rgb=(250, 10, 10),
    )
    img, _ = draw(s, cfg)  # type: ignore[operator]
    bare, _ = draw(dataclasses.replace(s, cable=False), cfg)  # type: ignore[operator]
    share = cord_coverage(img, bare)
    return [float(share[:, u].sum()) for u in columns]


def true_widths(cord_m: float, columns: tuple[int, ...]) -> list[float]:
    """f * d / z at each column (the cord's axis is at camera x = -0.05 at every depth)."""
    cfg = config()
    fx, cx = cfg.camera.camera_matrix[0][0], cfg.camera.camera_matrix[0][2]
    return [fx * cord_m / (-0.05 / ((u - cx) / fx)) for u in columns]


COLUMNS = (100, 150, 200, 240, 270)  # 9 px (2 mm cord) down to 2 px wide near the load


@pytest.mark.parametrize("cord_m", [0.002, 0.003, 0.008])
def test_the_cord_covers_exactly_its_width(cord_m: float) -> None:
    """A 2-8 mm cord is 2-35 px wide along its length: its coverage down every column is
    f * d / z (cv2.fillPoly's anti-aliasing drew it 1.0-1.4 px wider)."""
    got = cord_widths(render, cord_m, COLUMNS)
    assert got == pytest.approx(true_widths(cord_m, COLUMNS), abs=0.05)


def test_a_glossy_load_shows_a_highlight_a_matte_one_does_not() -> None:
    cfg = config()
    s = Scene(load_ned_m=unit((0.1, 0.05, 1.0)), sun_elevation_deg=75.0)
    matte, t = render(s, cfg)
    glossy, _ = render(dataclasses.replace(s, load_gloss=1.0, load_shininess=30.0), cfg)
    u, v = (round(c) for c in t["pixel"])
    r = 12
    assert matte[v - r : v + r, u - r : u + r].max() < 80
    assert glossy[v - r : v + r, u - r : u + r].max() > 200


def test_legs_hide_the_load_and_the_truth_says_so() -> None:
    cfg = config()
    s = Scene(load_ned_m=unit((0.3, 0.4, 0.87)), leg_length_m=0.25, leg_spread_m=0.3)
    _, free = render(dataclasses.replace(s, leg_length_m=0.0), cfg)
    _, hidden = render(s, cfg)
    assert free["visible_fraction"] == pytest.approx(1.0, abs=1e-3)
    assert 0.3 < hidden["visible_fraction"] < 0.9


# The camera 5 cm above and 2 cm beside the attachment point: a load hanging 22 deg off the
# vertical on the line camera -> attachment point sees its cord end-on.
ABOVE = [0.0, 0.02, -0.05]
END_ON = unit((0.0, -0.02, 0.05))
RED_CORD = (230, 30, 30)  # R, G, B: nothing else in the scene is red


def end_on_scene(load: tuple[float, float, float], cord_m: float) -> tuple[Config, Scene]:
    cfg = Config()
    cfg = dataclasses.replace(
        cfg, mount=dataclasses.replace(cfg.mount, camera_from_attachment_m=ABOVE)
    )
    return cfg, Scene(load_ned_m=load, cable=True, cable_diameter_m=cord_m, cable_rgb=RED_CORD)


def test_the_cord_hides_what_it_covers_and_the_truth_says_so() -> None:
    """An 8 mm cord seen end-on, its top end 5 cm from the lens, is a disc wider than the
    load right over it: nothing of the load is seen. A thin cord across the ball hides a
    few per cent, and the frame still counts as showing the whole load."""
    cfg, s = end_on_scene(END_ON, 0.008)
    img, truth = render(s, cfg)
    u, v = (round(c) for c in truth["pixel"])
    b, _, r = img[v - 20 : v + 20, u - 20 : u + 20].reshape(-1, 3).T.astype(int)
    assert (r - b > 100).all()  # the load's disc is all cord
    assert truth["visible_fraction"] < 0.01 and truth["cord_hidden_fraction"] > 0.99
    assert truth["visible"] is False and not whole_in_view(truth)
    for load, cord_m, most in [((0.0, 0.0, 1.0), 0.003, 0.08), ((0.0, 0.0, 1.0), 0.008, 0.15)]:
        cfg, s = end_on_scene(load, cord_m)
        _, truth = render(s, cfg)
        assert 0.02 < truth["cord_hidden_fraction"] < most
        assert truth["visible_fraction"] + truth["cord_hidden_fraction"] > 0.999
        assert whole_in_view(truth)
        _, bare = render(dataclasses.replace(s, cable=False), cfg)
        assert bare["visible_fraction"] > 0.999 and bare["cord_hidden_fraction"] == 0.0


def test_the_cords_end_over_the_load_is_no_whole_view() -> None:
    """recorded_frames/hard_light #83: the cord's rounded end (5 cm below the lens on the
    default mount) lies over the load and hides 14.9 % of it (the detected centre is 11 px
    off): not a whole view. red #81, the most a cord across the load hides in the
    recordings (12.4 %), is one."""
    root = Path(__file__).resolve().parents[1] / "recorded_frames"

    def truth(name: str, seq: int) -> dict[str, float]:
        lines = (root / name / "meta.jsonl").read_text().splitlines()
        return dict(json.loads(lines[seq])["truth"])

    end, across = truth("hard_light", 83), truth("red", 81)
    assert 0.14 < end["cord_hidden_fraction"] < 0.16 and not whole_in_view(end)
    assert 0.12 < across["cord_hidden_fraction"] < 0.13 and whole_in_view(across)


def test_vignetting_white_balance_and_rate_blur() -> None:
    cfg = config()
    s = Scene(shadows=False, ambient=1.0)
    flat, _ = render(s, cfg)
    dark, _ = render(dataclasses.replace(s, vignette=0.4), cfg)
    ratio = dark[:20, :20].mean() / flat[:20, :20].mean()
    assert 0.55 < ratio < 0.75  # 1 - 0.4 x (r / r_corner)^2 near the corner
    assert dark[230:250, 310:330].mean() == pytest.approx(flat[230:250, 310:330].mean(), abs=1.5)
    cast, _ = render(dataclasses.replace(s, wb_gain_bgr=(1.3, 1.0, 0.8)), cfg)
    assert cast[..., 0].mean() > 1.2 * flat[..., 0].mean()
    assert cast[..., 2].mean() < 0.85 * flat[..., 2].mean()
    length, angle = blur_from_rate((0.0, 2.0, 0.0), 0.01, 554.0)  # turning about camera y
    assert length == pytest.approx(11.08) and abs(math.cos(angle)) == pytest.approx(1.0)
    blurred, _ = render(dataclasses.replace(s, rate_cam_rad_s=(0.0, 2.0, 0.0)), cfg)
    gx = np.abs(np.diff(blurred.astype(float), axis=1)).mean()
    assert gx < 0.7 * np.abs(np.diff(flat.astype(float), axis=1)).mean()


@pytest.mark.parametrize("k1", [-0.3, 0.15])
def test_lens_distortion_end_to_end(k1: float) -> None:
    """A wide lens (k1 -0.3): the load rendered through OpenCV's model is tracked back to
    the truth by the tracker's own (distorted) camera model."""
    cfg = config(dist_coeffs=[k1, 0.08 if k1 < 0 else 0.0, 0.0, 0.0, 0.0])
    errors = []
    for load in [(0.3, 0.4, 0.866), (-0.25, 0.2, 0.95), (0.1, -0.4, 0.91), (0.05, 0.0, 1.0)]:
        s = Scene(load_ned_m=unit(load), cable=True, noise_sigma=2.0)
        img, truth = render(s, cfg)
        assert whole_in_view(truth)
        msg = Tracker(cfg).process(Frame(img, 0, 0, attitude=s.attitude))
        assert msg.valid, msg.reason
        errors.append(math.hypot(*(a - b for a, b in zip(msg.pixel, truth["pixel"]))))
    assert max(errors) < 0.6, errors
