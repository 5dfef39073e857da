"""The detector against what a real downward camera sees across the load (issue 10): a cord
of 1-6 px from the rim to the top of the load (light on dark, dark on light), a specular
highlight up to 15 % of the disc, up to 30 % of the disc hidden by a leg. Drawn scenes
with a known centre; the cord and the highlight must not move the centre by > 0.3 px."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from loadcam.config import DetectConfig
from loadcam.detect import FACTORS, Hint, detect

W, H = 640, 480
R = 27.0
BLACK = DetectConfig()
WHITE = dataclasses.replace(BLACK, hsv_lo=[0, 0, 190], hsv_hi=[179, 60, 255])
S = 256  # sub-pixel drawing: 8 fractional bits


def _pt(p: tuple[float, float]) -> tuple[int, int]:
    return round(p[0] * S), round(p[1] * S)


def scene(
    centre: tuple[float, float],
    *,
    load=(22, 22, 22),
    ground=150,
    cord_px: float = 0.0,
    cord=(225, 225, 220),
    cord_angle_deg: float = 200.0,
    highlight: float = 0.0,
    hidden: float = 0.0,
    seed: int = 0,
) -> np.ndarray:
    """A noisy ground, the load disc, a cord from beyond the image edge to the disc's top
    point (0.3 R from the centre towards the attachment point, as a camera beside the
    attachment sees it), a highlight
    of ``highlight`` x the disc's area, and a grey leg hiding ``hidden`` of the disc."""
    rng = np.random.default_rng(seed)
    img = np.clip(rng.normal(ground, 8, (H, W, 3)), 0, 255).astype(np.uint8)
    cv2.circle(img, _pt(centre), round(R * S), load, -1, cv2.LINE_AA, 8)
    if highlight > 0:
        r = R * math.sqrt(highlight)
        c = (centre[0] + 0.35 * R, centre[1] - 0.35 * R)
        cv2.circle(img, _pt(c), round(r * S), (250, 250, 250), -1, cv2.LINE_AA, 8)
    if cord_px > 0:
        a = math.radians(cord_angle_deg)
        top = (centre[0] + 0.3 * R * math.cos(a), centre[1] + 0.3 * R * math.sin(a))
        far = (centre[0] + 900 * math.cos(a), centre[1] + 900 * math.sin(a))
        ux, uy = math.cos(a), math.sin(a)
        nx, ny = -uy, ux
        half_near, half_far = 0.5 * cord_px, 0.5 * cord_px * 4  # widens towards the camera
        poly = np.array(
            [
                (top[0] + nx * half_near, top[1] + ny * half_near),
                (far[0] + nx * half_far, far[1] + ny * half_far),
                (far[0] - nx * half_far, far[1] - ny * half_far),
                (top[0] - nx * half_near, top[1] - ny * half_near),
            ]
        )
        cv2.fillPoly(img, [np.round(poly * 16).astype(np.int32)], cord, cv2.LINE_AA, 4)
    if hidden > 0:
        # a vertical leg edge at the chord that leaves ``hidden`` of the disc behind it
        lo, hi = -R, R
        for _ in range(60):
            d = 0.5 * (lo + hi)
            seg = R * R * math.acos(d / R) - d * math.sqrt(R * R - d * d)
            lo, hi = (d, hi) if seg / (math.pi * R * R) > hidden else (lo, d)
        x0 = centre[0] + d
        leg = np.array([(x0, -10), (x0 + 40, -10), (x0 + 40, H + 10), (x0, H + 10)])
        cv2.fillPoly(img, [np.round(leg * 16).astype(np.int32)], (150, 150, 150), cv2.LINE_AA, 4)
    return img


CENTRE = (301.37, 233.81)
CASES = {
    "textbook": {},
    **{f"light cord {w} px": {"cord_px": w} for w in (1, 2, 3, 4, 6)},
    "light cord 3 px, other side": {"cord_px": 3, "cord_angle_deg": 20},
    "highlight 8 %": {"highlight": 0.08},
    "highlight 15 %": {"highlight": 0.15},
    "cord 4 px + highlight 10 %": {"cord_px": 4, "highlight": 0.10},
}


@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("tracking", [False, True], ids=["full-frame", "roi"])
def test_cord_and_highlight_do_not_lose_or_move_the_load(name: str, tracking: bool) -> None:
    img = scene(CENTRE, **CASES[name])
    hint = Hint((CENTRE[0] + 4, CENTRE[1] - 3) if tracking else None, R)
    r = detect(img, BLACK, hint)
    assert r.found, f"{name}: {r.reason} {r.best_reject}"
    err = math.hypot(r.pixel[0] - CENTRE[0], r.pixel[1] - CENTRE[1])
    assert err <= 0.3, f"{name}: centre off by {err:.2f} px"
    assert 0.5 < r.confidence <= 1.0


@pytest.mark.parametrize("cord_px", [1, 3, 6])
def test_dark_cord_on_a_white_load(cord_px: float) -> None:
    img = scene(CENTRE, load=(235, 235, 235), ground=70, cord_px=cord_px, cord=(30, 30, 30))
    r = detect(img, WHITE, Hint(None, R))
    assert r.found, f"{r.reason} {r.best_reject}"
    assert math.hypot(r.pixel[0] - CENTRE[0], r.pixel[1] - CENTRE[1]) <= 0.3


@pytest.mark.parametrize("hidden", [0.1, 0.2, 0.3])
def test_a_leg_hiding_up_to_30_percent(hidden: float) -> None:
    img = scene(CENTRE, hidden=hidden, cord_px=2)
    r = detect(img, BLACK, Hint(None, R))
    assert r.found, f"{r.reason} {r.best_reject}"
    # the robust fit ignores the chord: the centre is the disc's, not the visible part's
    assert math.hypot(r.pixel[0] - CENTRE[0], r.pixel[1] - CENTRE[1]) <= 1.5


def test_mostly_hidden_is_not_a_load_and_the_miss_says_why() -> None:
    img = scene(CENTRE, hidden=0.6)
    r = detect(img, BLACK, Hint(None, R))
    assert not r.found and r.reason == "bad_shape"
    assert r.best_reject is not None and r.best_reject["score"] < BLACK.min_score
    # (the outline, shading, sphere and cord factors and the in-image share are computed
    # only for a blob that passes the others, and need the tracker's geometry)
    acquiring = {"shape", "outline", "shading", "sphere", "cord_missing", "cord_absent"}
    acquiring |= {"cord_across", "in_image"}
    assert set(FACTORS) - acquiring <= set(r.best_reject)


def test_confidence_falls_with_the_damage() -> None:
    clean = detect(scene(CENTRE), BLACK, Hint(None, R))
    hurt = detect(scene(CENTRE, hidden=0.25, highlight=0.1), BLACK, Hint(None, R))
    assert 0.0 < hurt.score < clean.score <= 1.0  # the raw score
    assert 0.0 < hurt.confidence <= clean.confidence <= 1.0  # its monotone calibration


def test_the_tracker_counts_misses_by_gate() -> None:
    """The closest rejected blob of each missed frame is counted under its weakest gate
    (``status`` counters and the ``track`` summary show ``misses_by_gate``)."""
    from loadcam.config import Config
    from loadcam.track.pipeline import Tracker
    from loadcam.types import Frame

    tracker = Tracker(Config())
    for seq in range(3):
        tracker.process(Frame(scene(CENTRE, hidden=0.6, seed=seq), seq, seq * 33_000_000))
    gates = tracker.counters["misses_by_gate"]
    assert sum(gates.values()) == 3 and set(gates) <= set(FACTORS)


def test_adaptive_window_follows_the_load_and_stays_in_reach() -> None:
    """``detect.adaptive``: a load brighter than the configured V bound (overexposed) moves
    the window up, a highlight on it does not, and the window never leaves the reach."""
    from loadcam.detect.adaptive import ADAPT_REACH_V, adapted, learn

    params = dataclasses.replace(BLACK, hsv_hi=[179, 255, 60], adaptive=True)
    img = scene(CENTRE, load=(70, 70, 70), highlight=0.1)
    window = None
    for _ in range(10):
        window = learn(window, img, CENTRE, R, adapted(params, window))
    moved = adapted(params, window)
    assert 60 < moved.hsv_hi[2] <= 60 + ADAPT_REACH_V
    assert detect(img, moved, Hint(None, R)).found
    assert adapted(params, None) is params


@pytest.mark.parametrize("cord_px", [18, 22])
def test_a_wide_cord_in_the_loads_colour_is_cut_off(cord_px: float) -> None:
    """A light cord on a white load seen from a camera 2 cm beside the attachment is about
    half the load's radius wide where it leaves the rim and wider towards the lens: the
    tail cut separates it and the centre is the disc's."""
    white = (235, 235, 235)
    img = scene(CENTRE, load=white, ground=70, cord_px=cord_px, cord=white)
    r = detect(img, WHITE, Hint(None, R))
    assert r.found, f"{r.reason} {r.best_reject}"
    assert math.hypot(r.pixel[0] - CENTRE[0], r.pixel[1] - CENTRE[1]) <= 1.0


def test_a_lumpy_patch_is_not_trimmed_into_a_load() -> None:
    """A lumpy dark patch of the load's size (a disc with three lobes): the tail cut must not
    trim it into a load."""
    img = np.clip(np.random.default_rng(5).normal(150, 8, (H, W, 3)), 0, 255).astype(np.uint8)
    for dx, dy, rr in ((0, 0, 0.9), (0.75, 0.3, 0.55), (-0.5, 0.7, 0.5), (-0.3, -0.8, 0.5)):
        c = (CENTRE[0] + dx * R, CENTRE[1] + dy * R)
        cv2.circle(img, _pt(c), round(rr * R * S), (22, 22, 22), -1, cv2.LINE_AA, 8)
    r = detect(img, BLACK, Hint(None, R))
    assert not r.found, f"found at {r.pixel}, confidence {r.confidence:.2f}"
