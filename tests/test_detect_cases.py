"""The detector, table-driven on drawn scenes with known answers: centre, edge, partly and
wholly out of view, distractors, low light, a red load across the hue wrap, blur, black,
empty and malformed images; the mask shortcut; ROI search and its fallback."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import cv2
import numpy as np
import pytest

from loadcam.config import DetectConfig
from loadcam.detect import Hint, detect, detect_baseline, half_mask, threshold

W, H = 640, 480
R = 28.0  # load radius, px (the default camera sees a 0.1 m load at ~1 m as ~27 px)
DARK = (18, 18, 18)


def ground(seed: int = 0, level: int = 185, spread: int = 35) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = rng.normal(level, spread / 3, (H, W, 3))
    return np.clip(img, 0, 255).astype(np.uint8)


def disc(
    img: np.ndarray, centre: tuple[float, float], radius: float = R, colour=DARK
) -> np.ndarray:
    """Antialiased filled circle at a sub-pixel centre (pixel-centre origin)."""
    s = 256
    c = (round(centre[0] * s), round(centre[1] * s))
    cv2.circle(img, c, round(radius * s), colour, -1, cv2.LINE_AA, shift=8)
    return img


def visible_fraction(centre: tuple[float, float], radius: float = R) -> float:
    yy, xx = np.mgrid[-64 : H + 64, -64 : W + 64]
    inside = (xx - centre[0]) ** 2 + (yy - centre[1]) ** 2 <= radius**2
    seen = inside[64:-64, 64:-64].sum()
    return float(seen / inside.sum())


def red_disc(img: np.ndarray, centre: tuple[float, float]) -> np.ndarray:
    """A red load whose hue straddles 0/180: left half hue 174, right half hue 4."""
    hsv = np.zeros((1, 2, 3), np.uint8)
    hsv[0, 0] = (174, 220, 200)
    hsv[0, 1] = (4, 220, 200)
    bgr = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0]
    mask = np.zeros((H, W), np.uint8)
    disc_mask = disc(mask[..., None].repeat(3, 2), centre, R, (255, 255, 255))[..., 0] > 127
    left = np.zeros_like(disc_mask)
    left[:, : int(centre[0])] = True
    img[disc_mask & left] = bgr[0]
    img[disc_mask & ~left] = bgr[1]
    return img


def _star(cx: float, cy: float) -> np.ndarray:
    """A lumpy outline (radius 28 px +- 12 %, 6 lobes): the load's area, not its shape."""
    t = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    r = R * (1 + 0.12 * np.cos(6 * t))
    return np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], axis=1).round().astype(np.int32)


DEFAULT = DetectConfig()
RED = dataclasses.replace(DEFAULT, hsv_lo=[170, 120, 70], hsv_hi=[8, 255, 255])
RED_NO_WRAP = dataclasses.replace(DEFAULT, hsv_lo=[170, 120, 70], hsv_hi=[179, 255, 255])
HINT = Hint(expected_radius_px=R)

Scene = Callable[[], np.ndarray]


def _blurred() -> np.ndarray:
    img = disc(ground(3), (250.3, 260.6))
    k = np.zeros((15, 15), np.float32)
    k[7, :] = 1.0 / 15  # 15 px horizontal motion blur
    return cv2.filter2D(img, -1, k)


def _low_light() -> np.ndarray:
    img = disc(ground(4), (400.2, 120.9))
    return (img.astype(np.float32) * 0.38).astype(np.uint8)  # ground V ~ 70, load ~ 7


# name, scene, params, hint, found, expected pixel (or None), tolerance px, reason
CASES: list[
    tuple[str, Scene, DetectConfig, Hint | None, bool, tuple[float, float] | None, float, str]
] = [
    (
        "centre",
        lambda: disc(ground(1), (319.5, 239.5)),
        DEFAULT,
        HINT,
        True,
        (319.5, 239.5),
        0.05,
        "ok",
    ),
    (
        "subpixel",
        lambda: disc(ground(2), (101.37, 377.81)),
        DEFAULT,
        HINT,
        True,
        (101.37, 377.81),
        0.05,
        "ok",
    ),
    (
        "no_hint",
        lambda: disc(ground(2), (101.37, 377.81)),
        DEFAULT,
        None,
        True,
        (101.37, 377.81),
        0.05,
        "ok",
    ),
    # 80 % in view at the left edge: found; the centroid is that of the visible part
    (
        "edge_80pct",
        lambda: disc(ground(5), (R * 0.45, 200.0)),
        DEFAULT,
        HINT,
        True,
        None,
        0.0,
        "ok",
    ),
    # 15 % in view: a sliver, too small for the expected size
    (
        "partly_out_15pct",
        lambda: disc(ground(6), (-R * 0.55, 200.0)),
        DEFAULT,
        HINT,
        False,
        None,
        0.0,
        "wrong_size",
    ),
    (
        "out_of_view",
        lambda: disc(ground(7), (-3 * R, 200.0)),
        DEFAULT,
        HINT,
        False,
        None,
        0.0,
        "nothing",
    ),
    ("empty_ground", lambda: ground(8), DEFAULT, None, False, None, 0.0, "nothing"),
    (
        "same_area_square_beside_the_load",  # a square of the load's area: round wins
        lambda: cv2.rectangle(disc(ground(9), (450.25, 300.75)), (100, 100), (149, 149), DARK, -1),
        DEFAULT,
        HINT,
        True,
        (450.25, 300.75),
        0.05,
        "ok",
    ),
    (
        "same_area_bar_alone",  # a 100x25 bar, area of the load: not round
        lambda: cv2.rectangle(ground(10), (100, 100), (199, 124), DARK, -1),
        DEFAULT,
        HINT,
        False,
        None,
        0.0,
        "bad_shape",
    ),
    (
        "shadow_four_times_the_area",  # round and dark, but twice the radius expected
        lambda: disc(ground(11), (300.0, 240.0), 2 * R, (40, 40, 40)),
        DEFAULT,
        HINT,
        False,
        None,
        0.0,
        "wrong_size",
    ),
    (
        "speck_below_min_area",
        lambda: disc(ground(12), (300.0, 240.0), 3.0),
        DEFAULT,
        None,
        False,
        None,
        0.0,
        "too_small",
    ),
    ("low_light", _low_light, DEFAULT, HINT, True, (400.2, 120.9), 0.1, "ok"),
    ("motion_blur", _blurred, DEFAULT, HINT, True, (250.3, 260.6), 0.3, "ok"),
    (
        "red_across_hue_wrap",
        lambda: red_disc(ground(13), (200.4, 150.6)),
        RED,
        HINT,
        True,
        (200.4, 150.6),
        0.1,
        "ok",
    ),
    (
        "black_frame",
        lambda: np.zeros((H, W, 3), np.uint8),
        DEFAULT,
        None,
        False,
        None,
        0.0,
        "too_big",
    ),
    (
        "merged_with_a_patch",  # the load over a (lighter) dark bar: found from its rim
        lambda: disc(
            cv2.rectangle(ground(20), (300, 225), (420, 255), (50, 50, 50), -1), (300.4, 240.2)
        ),
        DEFAULT,
        HINT,
        True,
        (300.4, 240.2),
        0.5,
        "ok",
    ),
    (
        "irregular_blob_of_the_load_area",  # roundish, solid enough, but not an ellipse
        lambda: cv2.fillPoly(ground(21), [_star(300, 240)], DARK),
        DEFAULT,
        HINT,
        False,
        None,
        0.0,
        "bad_shape",
    ),
]


@pytest.mark.parametrize(
    ("name", "scene", "params", "hint", "found", "pixel", "tol", "reason"),
    CASES,
    ids=[c[0] for c in CASES],
)
def test_detection_cases(
    name: str,
    scene: Scene,
    params: DetectConfig,
    hint: Hint | None,
    found: bool,
    pixel: tuple[float, float] | None,
    tol: float,
    reason: str,
) -> None:
    result = detect(scene(), params, hint)
    assert result.found is found, result
    assert result.reason == reason
    if found:
        assert result.pixel is not None and result.area_px >= params.min_area_px
        if pixel is not None:
            assert np.hypot(result.pixel[0] - pixel[0], result.pixel[1] - pixel[1]) <= tol, (
                result.pixel
            )
    else:
        assert result.pixel is None


def test_red_load_needs_the_wrapped_range() -> None:
    img = red_disc(ground(13), (200.4, 150.6))
    full = detect(img, RED, None)
    assert full.found and full.area_px == pytest.approx(math.pi * R * R, rel=0.05)
    half = detect(img, RED_NO_WRAP, None)  # only the hue-174 half: not a round blob
    assert not half.found and half.reason == "bad_shape"
    mask = threshold(img, RED_NO_WRAP)
    assert 0.4 < (mask > 0).sum() / full.area_px < 0.6


@pytest.mark.parametrize(("fraction", "x"), [(0.64, R * 0.2), (0.79, R * 0.45), (0.98, R * 0.87)])
def test_a_load_cut_by_the_edge_keeps_its_centre(fraction: float, x: float) -> None:
    centre = (x, 200.3)
    img = disc(ground(5), centre)
    assert visible_fraction(centre) == pytest.approx(fraction, abs=0.05)
    fitted = detect(img, DEFAULT, HINT)
    assert fitted.pixel == pytest.approx(centre, abs=0.5)
    # Without the edge fit the centroid of the visible part is pulled into the image.
    plain = detect(img, dataclasses.replace(DEFAULT, edge_fit=False), HINT)
    assert plain.pixel is not None and fitted.pixel is not None
    assert plain.pixel[0] - centre[0] > 2 * abs(fitted.pixel[0] - centre[0])


@pytest.mark.parametrize(
    "image",
    [
        None,
        np.zeros((0, 0, 3), np.uint8),
        np.zeros((H, W), np.uint8),
        np.zeros((H, W, 3), np.float32),
        np.zeros((H, W, 4), np.uint8),
        "not an image",
    ],
    ids=["none", "empty", "gray", "float", "bgra", "str"],
)
def test_malformed_images_give_a_reason(image: object) -> None:
    result = detect(image, DEFAULT, HINT)  # type: ignore[arg-type]
    assert not result.found and result.reason == "bad_image" and result.detail


@pytest.mark.parametrize(
    "params",
    [
        DEFAULT,
        dataclasses.replace(DEFAULT, hsv_hi=[179, 255, 90]),
        dataclasses.replace(DEFAULT, hsv_lo=[0, 0, 20]),
        dataclasses.replace(DEFAULT, hsv_lo=[20, 40, 0], hsv_hi=[100, 255, 200]),
        RED,
    ],
    ids=["default", "v90", "v_lo", "green", "red_wrap"],
)
def test_mask_matches_the_plain_hsv_in_range(params: DetectConfig) -> None:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    h, s, v = hsv[..., 0].astype(int), hsv[..., 1].astype(int), hsv[..., 2].astype(int)
    lo, hi = params.hsv_lo, params.hsv_hi
    in_h = (lo[0] <= h) & (h <= hi[0]) if lo[0] <= hi[0] else (h >= lo[0]) | (h <= hi[0])
    ref = in_h & (lo[1] <= s) & (s <= hi[1]) & (lo[2] <= v) & (v <= hi[2])
    assert np.array_equal(threshold(img, params) > 0, ref)


@pytest.mark.parametrize(
    ("height", "width"), [(480, 640), (720, 1280), (64, 64), (70, 66), (481, 640), (480, 641)]
)
@pytest.mark.parametrize(
    "params", [DEFAULT, dataclasses.replace(DEFAULT, hsv_hi=[179, 255, 90]), RED]
)
def test_half_mask_is_the_mask_of_the_nearest_half_size_copy(
    height: int, width: int, params: DetectConfig
) -> None:
    rng = np.random.default_rng(height * width)
    img = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    img[rng.uniform(size=(height, width)) < 0.3] //= 4  # more pixels inside the range
    small = cv2.resize(img, (width // 2, height // 2), interpolation=cv2.INTER_NEAREST)
    assert np.array_equal(half_mask(img, params), threshold(small, params))
    view = img[1:-1, 2:-2]  # not contiguous
    small = cv2.resize(
        view, (view.shape[1] // 2, view.shape[0] // 2), interpolation=cv2.INTER_NEAREST
    )
    assert np.array_equal(half_mask(view, params), threshold(small, params))


def test_roi_search_gives_the_full_frame_answer() -> None:
    img = disc(ground(14), (333.3, 222.2))
    full = detect(img, DEFAULT, HINT)
    roi = detect(img, DEFAULT, Hint((340.0, 215.0), R))
    assert roi.roi is not None and full.roi is None
    _x, _y, w, h = roi.roi
    side = DEFAULT.roi_scale * 2 * R  # roi_scale x the expected diameter
    assert w == h and side <= w <= side + 2
    # tracking takes a clean view's centroid from its outline (``_filled_centroid``: within
    # 0.011 px of the pixels' moments, which the full frame's acquiring search reads)
    assert roi.pixel == pytest.approx(full.pixel, abs=0.011)
    assert roi.area_px == full.area_px


def test_the_tight_window_gives_the_roi_windows_answer(monkeypatch: pytest.MonkeyPatch) -> None:
    """Tracking looks first in a window hugging the predicted blob (``_tight_search``), for
    fewer pixels; whenever it answers, the answer is the ROI window's, field for field
    (rendered scenes with the bench's distractors, predictions 3 px to 1.2 R off; the
    blob read from the mask when it is alone and hole-free, ``lone``)."""
    from loadcam.benchmarks.vision import _frames
    from loadcam.config import Config
    from loadcam.detect import core

    cfg = Config()
    used = []
    tight = core._tight_search

    def spy(*args: object) -> object:
        got = tight(*args)  # type: ignore[arg-type]
        used.append(got is not None)
        return got

    answers = []
    for image, truth, _scene in _frames(cfg, 12, seed=5):
        u, v = truth["pixel"]
        for off in (3.0, 0.1 * R, 1.2 * R):
            hint = Hint((u + off, v - 0.5 * off), R)
            monkeypatch.setattr(core, "_tight_search", spy)
            first = detect(image, cfg.detect, hint)
            monkeypatch.setattr(core, "_tight_search", lambda *a: None)
            answers.append((first, detect(image, cfg.detect, hint)))
    assert all(a == b for a, b in answers)
    assert sum(used) >= 0.5 * len(used) and not all(used)  # both ways were taken


def test_roi_window_is_clipped_to_the_image() -> None:
    img = disc(ground(15), (20.0, 460.0))
    r = detect(img, DEFAULT, Hint((20.0, 460.0), R))
    assert r.found and r.roi is not None
    x, y, _w, h = r.roi
    assert x == 0 and y + h == H


def test_roi_miss_falls_back_to_the_full_frame() -> None:
    img = disc(ground(16), (500.0, 400.0))
    far = Hint((100.0, 100.0), R)
    r = detect(img, DEFAULT, far)
    assert r.found and r.fallback and r.roi is None
    assert r.pixel == pytest.approx((500.0, 400.0), abs=0.05)
    strict = detect(img, DEFAULT, dataclasses.replace(far, fallback=False))
    assert not strict.found and strict.reason == "lost_in_roi" and strict.roi is not None


def test_tracking_prefers_the_candidate_nearest_the_prediction(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from loadcam.detect import core

    img = disc(disc(ground(17), (200.0, 200.0)), (260.0, 200.0), R * 0.9)
    r = detect(img, DEFAULT, Hint((262.0, 198.0), R))
    assert r.pixel == pytest.approx((260.0, 200.0), abs=0.05)
    assert r.candidates == 1  # tracking stops at the first blob that passes, nearest first
    # acquiring stops at the first certain candidate, the most textbook blob first: the disc
    # of the expected radius; every blob scored, the same answer out of two candidates
    first = detect(img, DEFAULT, HINT)
    assert first.candidates == 1 and first.pixel == pytest.approx((200.0, 200.0), abs=0.05)
    monkeypatch.setattr(core, "_CERTAIN_SCORE", math.inf)
    both = detect(img, DEFAULT, HINT)
    assert both.candidates == 2 and both.pixel == first.pixel and both.score == first.score


def test_baseline_reports_the_largest_blob_and_detect_rejects_it() -> None:
    img = cv2.rectangle(disc(ground(18), (450.0, 300.0)), (50, 50), (129, 129), DARK, -1)
    assert detect_baseline(img, DEFAULT) == pytest.approx((89.5, 89.5), abs=0.5)  # the square
    assert detect(img, DEFAULT, HINT).pixel == pytest.approx((450.0, 300.0), abs=0.05)


def test_mask_is_returned_for_previews() -> None:
    img = disc(ground(19), (300.0, 200.0))
    r = detect(img, DEFAULT, Hint((300.0, 200.0), R), return_mask=True)
    assert r.mask is not None and r.mask.shape == (H, W) and r.mask[200, 300] == 255


def test_the_new_gates_are_what_decides() -> None:
    merged = disc(
        cv2.rectangle(ground(20), (300, 205), (420, 275), (50, 50, 50), -1), (300.4, 240.2)
    )
    # Without the rim search, the load merged with a bar too wide for the tail cut (wider
    # than its widest opening) is a blob whose hull is not round: the miss names the
    # weakest soft gate, and the factors say by how much.
    r = detect(merged, dataclasses.replace(DEFAULT, merged_fit=False), HINT)
    assert not r.found and r.reason == "bad_shape" and r.best_reject is not None
    assert r.best_reject["score"] < DEFAULT.min_score
    assert r.best_reject["fit"] < 0.5 and r.best_reject["inliers_raw"] < 0.55
    assert detect(merged, DEFAULT, HINT).found  # the rim search finds it
    lumpy = cv2.fillPoly(ground(21), [_star(300, 240)], DARK)
    assert detect(lumpy, dataclasses.replace(DEFAULT, max_ellipse_residual_px=0), HINT).found


def test_whole_arc_is_known_only_when_every_sector_holds_a_point() -> None:
    """``_whole_arc`` (arc = 1 without the angles) never claims a sector that the counted
    angles (``_arc_share``) leave empty, and it does apply to plain discs and ellipses."""
    from loadcam.detect.core import _arc_share, _robust_ellipse, _whole_arc

    rng = np.random.default_rng(10)
    claimed = 0
    for _ in range(300):
        img = np.zeros((200, 200), np.uint8)
        a, b = rng.uniform(3, 60), rng.uniform(3, 60)
        cv2.ellipse(img, (100, 100), (int(a), int(b)), rng.uniform(0, 180), 0, 360, 255, -1)
        if rng.uniform() < 0.3:  # a notch: some points off the ellipse
            cv2.circle(img, (100 + int(a), 100), max(2, int(0.3 * a)), 0, -1)
        contours, _ = cv2.findContours(img, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not contours:
            continue
        c = max(contours, key=len)
        pts = c.reshape(-1, 2)
        hull = cv2.convexHull(c).reshape(-1, 2)
        fit = _robust_ellipse(pts, hull)
        if fit is None or not fit[4].all():
            continue
        (cx, cy), (da, db), _, _, keep = fit
        if _whole_arc(c, (cx, cy), da, db):
            claimed += 1
            assert _arc_share(pts[keep], (cx, cy)) == 1.0
    assert claimed > 50


def _outline(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mask = cv2.inRange(img, (0, 0, 0), (60, 60, 60))
    c = max(cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0], key=len)
    return c.reshape(-1, 2), cv2.convexHull(c).reshape(-1, 2)


def test_tracking_fits_a_clean_view_through_its_whole_outline() -> None:
    """While tracking, the ellipse through every outline point is the fit when every point
    is on it: an elongated view keeps its ends, which the acquiring fit (points near the
    hull's circle first) leaves out; a slit's points are off it and the robust fit runs."""
    from loadcam.detect.core import _robust_ellipse

    img = ground(30)
    cv2.ellipse(img, (300, 200), (34, 24), 30.0, 0, 360, DARK, -1, cv2.LINE_AA)
    pts, hull = _outline(img)
    tracked = _robust_ellipse(pts, hull, outline_first=True)
    acquired = _robust_ellipse(pts, hull)
    assert tracked is not None and acquired is not None
    assert bool(tracked[4].all())
    (cx, cy), (da, db), angle = cv2.fitEllipseDirect(pts)
    assert tracked[:3] == ((cx, cy), (da, db), angle)
    assert tracked[:2] != acquired[:2]  # the acquiring fit left the ends out
    assert math.dist(tracked[0], (300, 200)) < 0.1 and math.dist(acquired[0], (300, 200)) < 0.1
    cv2.line(img, (300, 200), (300, 150), (200, 200, 200), 3)  # a light cord's slit
    pts, hull = _outline(img)
    slit = _robust_ellipse(pts, hull, outline_first=True)
    assert slit is not None and slit[:4] == _robust_ellipse(pts, hull)[:4]


def test_the_whole_outline_fit_measures_as_the_residuals_do() -> None:
    """``_whole_outline_fit`` takes its residuals in fewer array operations than
    ``_ellipse_residuals``: on drawn ellipses it answers exactly when every outline point is
    within ``_inlier_tol`` of ``cv2.fitEllipseDirect``'s ellipse by those residuals (a
    notch's points are not: no answer), with their RMS to 1e-9 px."""
    from loadcam.detect.core import _ellipse_residuals, _inlier_tol, _whole_outline_fit

    rng = np.random.default_rng(11)
    answered = refused = 0
    for _ in range(300):
        img = np.zeros((200, 200), np.uint8)
        a, b = rng.uniform(5, 60), rng.uniform(5, 60)
        centre = (int(rng.uniform(80, 120)), int(rng.uniform(80, 120)))
        cv2.ellipse(img, centre, (int(a), int(b)), rng.uniform(0, 180), 0, 360, 255, -1)
        if rng.uniform() < 0.3:
            cv2.circle(img, (centre[0] + int(a), centre[1]), max(2, int(0.3 * a)), 0, -1)
        c = max(cv2.findContours(img, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0], key=len)
        pts = c.reshape(-1, 2)
        q = pts.astype(np.float64)
        fit = cv2.fitEllipseDirect(pts)
        res = _ellipse_residuals(q, fit)
        got = _whole_outline_fit(pts, q)
        if float(np.abs(res).max()) < _inlier_tol(*fit[1]):
            assert got is not None and got[:3] == (tuple(fit[0]), tuple(fit[1]), fit[2])
            assert got[3] == pytest.approx(math.sqrt(float(res @ res) / len(res)), abs=1e-9)
            assert bool(got[4].all()) and len(got[4]) == len(pts)
            answered += 1
        else:
            assert got is None
            refused += 1
    assert answered > 100 and refused > 30


def test_tracking_takes_a_clean_views_centroid_from_its_outline(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """While tracking, a clean view's centre (fill and solidity >= ``_CLEAN_FILL``) is its
    filled region's centroid computed from the outline (``_filled_centroid``): within
    0.011 px of the region's pixel moments, the same area and confidence, on rendered
    scenes with the bench's distractors; a view that is not clean (a light cord's slit)
    keeps the ellipse's centre, untouched by it."""
    from loadcam.benchmarks.vision import _frames
    from loadcam.config import Config
    from loadcam.detect import core

    def by_pixels(contour: np.ndarray, pm: dict[str, float]) -> tuple[float, float]:
        x, y, w, h = cv2.boundingRect(contour)
        m = core._blob_moments(contour, x, y, w, h)
        return x + m["m10"] / m["m00"], y + m["m01"] / m["m00"]

    cfg = Config()
    used = []
    fast = core._filled_centroid

    def spy(contour: np.ndarray, pm: dict[str, float]) -> tuple[float, float]:
        used.append(math.dist(fast(contour, pm), by_pixels(contour, pm)))
        return fast(contour, pm)

    pairs = []
    for image, truth, _scene in _frames(cfg, 12, seed=5):
        u, v = truth["pixel"]
        hint = Hint((u + 3.0, v - 1.5), R)
        monkeypatch.setattr(core, "_filled_centroid", spy)
        got = detect(image, cfg.detect, hint)
        monkeypatch.setattr(core, "_filled_centroid", by_pixels)
        pairs.append((got, detect(image, cfg.detect, hint)))
    assert len(used) >= 6 and max(used) < 0.011
    for got, want in pairs:
        assert got.found == want.found and got.area_px == want.area_px
        assert got.confidence == want.confidence
        if got.found:
            assert math.dist(got.pixel, want.pixel) < 0.011
    img = disc(ground(31), (300.0, 200.0))
    cv2.line(img, (300, 200), (300, 150), (200, 200, 200), 3)  # a light cord's slit
    monkeypatch.setattr(core, "_filled_centroid", spy)
    used.clear()
    slit = detect(img, DEFAULT, Hint((302.0, 198.0), R))
    assert slit.found and not used


def test_the_region_moments_give_the_binary_centroid_bit_for_bit() -> None:
    from loadcam.detect.core import _region_moments

    rng = np.random.default_rng(31)
    for _ in range(300):
        h, w = int(rng.integers(5, 300)), int(rng.integers(5, 300))
        patch = np.zeros((h, w), np.uint8)
        centre = (int(rng.integers(0, w)), int(rng.integers(0, h)))
        axes = (int(rng.integers(1, 150)), int(rng.integers(1, 150)))
        cv2.ellipse(patch, centre, axes, float(rng.uniform(0, 180)), 0, 360, 255, -1)
        patch[rng.uniform(size=(h, w)) < 0.05] = 255
        want, got = cv2.moments(patch, binaryImage=True), _region_moments(patch)
        assert got["m10"] / got["m00"] == want["m10"] / want["m00"]
        assert got["m01"] / got["m00"] == want["m01"] / want["m00"]


def test_acquiring_stops_at_a_certain_candidate(monkeypatch: pytest.MonkeyPatch) -> None:
    """While acquiring, the most textbook blob is scored first and a certain candidate
    (``core._CERTAIN_SCORE``) ends the search: the dark patches of the load's size elsewhere
    (a bar, an irregular blob) are not scored, and the answer is the one that scoring them
    all gives."""
    from loadcam.detect import core

    img = disc(ground(23), (420.0, 300.0))
    cv2.rectangle(img, (60, 60), (60 + 70, 60 + 30), DARK, -1)  # a bar of the load's area
    cv2.fillPoly(img, [np.array([[200, 80], [260, 70], [250, 130], [215, 110]])], DARK)
    scored: list[int] = []
    score_blob = core._score_blob

    def spy(*args: object, **kwargs: object) -> object:
        scored.append(1)
        return score_blob(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(core, "_score_blob", spy)
    first = detect(img, DEFAULT, HINT)
    assert first.found and first.score >= core._CERTAIN_SCORE
    n_first = len(scored)
    monkeypatch.setattr(core, "_CERTAIN_SCORE", math.inf)
    scored.clear()
    every = detect(img, DEFAULT, HINT)
    assert first.pixel == every.pixel and first.score == every.score
    assert first.confidence == every.confidence
    assert n_first == 1 and len(scored) >= 3


@pytest.mark.parametrize(
    ("pixel", "score", "cut", "want"),
    [
        ((300.0, 200.0), 0.9, False, True),
        ((300.0, 200.0), 0.8, False, False),  # not certain
        ((300.0, 200.0), 0.95, True, False),  # cut by the window's edge: its centre is a fit
        ((-3.0, 200.0), 0.95, False, False),  # centred outside the image
    ],
)
def test_only_an_uncut_high_scoring_candidate_in_the_image_is_certain(
    pixel: tuple[float, float], score: float, cut: bool, want: bool
) -> None:
    from loadcam.detect import core

    cand = core.Candidate(pixel, 2400.0, 0.99, 0.99, score, cut=cut)
    assert core._certain(cand, (W, H)) is want


def test_coarse_windows_are_the_coarse_boxes_with_their_blobs_sizes() -> None:
    from loadcam.detect import coarse_boxes, core

    img = disc(disc(ground(24), (150.0, 150.0)), (175.0, 160.0))  # two overlapping discs
    cv2.rectangle(img, (400, 300), (470, 330), DARK, -1)
    windows = core.coarse_windows(img, DEFAULT)
    assert windows is not None
    assert [box for box, _sizes in windows] == coarse_boxes(img, DEFAULT)
    sizes = sorted(n for _box, n in windows)
    assert [len(n) for n in sizes] == [1, 1]
    bar = next(n[0] for box, n in windows if box[0] > 300)
    assert bar == pytest.approx((72, 32), abs=4)  # full-size width and height of the bar


@pytest.mark.parametrize("shape", ["disc", "ellipse", "notched", "speckled"])
def test_a_lone_hole_free_blob_is_scored_from_the_mask_as_if_drawn(shape: str) -> None:
    """``_score_blob(lone=True)`` reads the filled blob from the mask (the tight window's only
    blob, without holes) instead of drawing its outline: the same candidate and factors."""
    from loadcam.detect import core

    mask = np.zeros((90, 90), np.uint8)
    if shape == "disc":
        cv2.circle(mask, (45, 44), 28, 255, -1)
    elif shape == "ellipse":
        cv2.ellipse(mask, (44, 45), (30, 21), 35.0, 0, 360, 255, -1)
    elif shape == "notched":  # a slit and a bite out of the rim
        cv2.circle(mask, (45, 45), 28, 255, -1)
        cv2.line(mask, (45, 45), (80, 30), 0, 3)
        cv2.circle(mask, (22, 60), 8, 0, -1)
    else:  # the opened mask of a noisy disc
        rng = np.random.default_rng(3)
        img = rng.normal(150, 40, (90, 90)).clip(0, 255).astype(np.uint8)
        cv2.circle(img, (45, 45), 27, 20, -1, cv2.LINE_AA)
        mask = core.open_mask(np.where(img < 60, 255, 0).astype(np.uint8), DEFAULT)
    found, levels = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE, offset=(200, 100))
    assert len(found) == 1 and levels[0][0][3] < 0  # alone, no hole
    c = found[0]
    pm = cv2.moments(c)
    est = pm["m00"] + len(c) / 2 + 1
    args = (mask, c, pm, est, R, (200, 100, 90, 90), (W, H), DEFAULT, Hint((245.0, 145.0), R))
    drawn = core._score_blob(*args)
    read = core._score_blob(*args, lone=True)
    assert drawn == read
