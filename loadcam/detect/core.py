"""The six-step colour detector of thesis §7.3.1, as one pure function.

Steps: (1) a BGR frame, (2) BGR → HSV, (3) ``inRange`` between ``detect.hsv_lo`` and
``detect.hsv_hi`` (two ranges OR'ed when the hue range wraps, ``hsv_lo[0] > hsv_hi[0]``, for
red loads), (4) an opening (erode, then dilate) with an elliptic kernel, (5) external
contours (Suzuki 1985, ``cv2.findContours``), (6) gates and the centroid.

Beyond the thesis: blobs are gated on area (``min_area_px``/``max_area_px`` and a share of
the frame), the apparent size the geometry expects (``Hint``: area within [1/g, g] × the
expected area, ``size_gate``), and shape: circularity 4πA/P², solidity A/hull, the axis
ratio of the second moments, and the RMS distance of the outline from its fitted ellipse
(a projected sphere is an ellipse; irregular dark patches, crosses, bars and a load merged
with a patch are not), so dark patches and shadows are rejected. The centroid comes from
the image moments of the blob's filled region (m10/m00, m01/m00): pixel coordinates with
the origin at the top-left pixel's centre (docs/design.md §2), sub-pixel. The original code
reported the bounding box corner. A blob cut by the image edge takes the centre of the
ellipse fitted to its uncut outline instead (``edge_fit``): the visible part's centroid is
pulled into the image.

While tracking (``Hint.predicted_px``) only a window around the prediction is searched
(side ``roi_scale`` × the expected diameter, clipped to the image); when nothing is found
there the whole frame is searched. A lone blob in a tight window hugging the prediction is
that window's answer for a fraction of its pixels (``_tight_search``), and a clean view is
fitted through its whole outline (``_whole_outline_fit``). Every miss carries a reason
(``MISS_REASONS``).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import cv2
import numpy as np

from loadcam.config import DetectConfig
from loadcam.detect.confidence import calibrated
from loadcam.detect.exposure import exposure_floor

# Reasons a frame gives no detection, in the order the gates run (a later gate is "closer"
# to a detection: the result names the gate the best candidate failed).
MISS_REASONS = (
    "bad_image",  # not a BGR uint8 HxWx3 array, or empty
    "nothing",  # no pixel inside the HSV range survived the opening
    "too_small",  # blobs below min_area_px
    "too_big",  # blobs above max_area_px or max_frame_fraction of the image
    "wrong_size",  # area outside [1/g, g] x the expected apparent area
    "bad_shape",  # circularity or solidity below the gate
    "lost_in_roi",  # nothing in the tracking window and the full-frame fallback was off
)
_STAGE = {r: i for i, r in enumerate(MISS_REASONS)}
# The factors of a blob's score (see ``_score_blob``), each a soft gate in 0..1.
FACTORS = (
    "size",
    "circularity",
    "solidity",
    "fill",
    "axis",
    "residual",
    "fit",
    "distance",
    "outline",
    "shading",
    "sphere",
    "cord_missing",
    "cord_absent",
    "cord_across",
    "in_image",
    "shape",
)


# The type of Hint.cord_at (below).
CordAt = Callable[[float, float, float], np.ndarray | None]


@dataclass(frozen=True)
class Hint:
    """What the tracker knows before looking: the predicted pixel of the load (tracking),
    the apparent radius the geometry expects (px; sizes the ROI and, without ``radius_at``,
    the size gate) and optionally ``radius_at(u, v)``: the radius expected for a load seen
    at pixel (u, v) (a pinhole image of a sphere grows off-axis), for the size gate."""

    predicted_px: tuple[float, float] | None = None
    expected_radius_px: float | None = None
    fallback: bool = True  # search the full frame when the ROI has nothing
    radius_at: Callable[[float, float], float] | None = None
    # outline_at(u, v): the outline (N x 2 px) a sphere of the load's size seen at (u, v)
    # projects to, for the outline gate (``detect.max_outline_mismatch``); None if unknown.
    outline_at: Callable[[float, float], np.ndarray | None] | None = None
    # cord_at(u, v, reach_px): the cord's image (N x 3: u, v, width px) from a load seen at
    # (u, v) towards the attachment point, out to about reach_px (:func:`cord_seen`).
    cord_at: CordAt | None = None
    # the cord's colour (B, G, R; ``load.cable_rgb``), for the cord-across gate
    # (``detect.min_cord_across``); None if unknown.
    cord_bgr: tuple[int, int, int] | None = None
    # the cord's image for the load at ``cord_disc`` (N x 3: u, v, width px, from the load's
    # top towards the attachment point, as ``cord_at`` gives it, over the tracking window),
    # erased from the mask beyond that disc (u, v, radius px: the predicted load while
    # tracking, an acquired one whose centre is looked for again) (:func:`erase_cord`).
    # None when the cord is not seen or cannot join the load's blob.
    cord_image: np.ndarray | None = None
    cord_disc: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Candidate:
    """One blob that passed every gate."""

    pixel: tuple[float, float]
    area_px: float
    circularity: float
    solidity: float
    score: float
    axis_ratio: float = 1.0
    ellipse_residual_px: float = 0.0
    cut: bool = False  # touches the image edge (or the ROI's): centre from the ellipse fit
    factors: dict[str, float] | None = None  # the score's factors and raw measures
    # the image box (x0, y0, x1, y1, unclipped) the measures read: the blob's and its
    # fitted ellipse's (``_tight_search`` checks that it lies where its mask is the ROI's)
    extent: tuple[int, int, int, int] | None = None


@dataclass(frozen=True)
class DetectResult:
    """The detector's answer. ``pixel`` is (u, v) with the origin at the top-left pixel's
    centre; ``roi`` is the searched window (x, y, w, h) when the answer came from a
    tracking window, else None; ``candidates`` counts blobs that passed every gate."""

    found: bool
    pixel: tuple[float, float] | None
    area_px: float
    reason: str
    roi: tuple[int, int, int, int] | None = None
    candidates: int = 0
    fallback: bool = False  # the ROI missed and the full-frame search answered
    mask: np.ndarray | None = None  # the opened mask (full frame), when asked for
    detail: str = ""  # the one-line explanation of a ``bad_image`` reason
    # the probability that the answer is right (``confidence.calibrated`` of the chosen
    # candidate's score); 0 on a miss
    confidence: float = 0.0
    # On a miss: the factors of the best-scoring rejected blob (``explain`` reads them).
    best_reject: dict[str, float] | None = None
    score: float = 0.0  # the chosen candidate's raw score (0..1); 0 on a miss
    cut: bool = False  # the chosen candidate's outline touches the searched window's edge


def _bad_image_reason(image: object) -> str | None:
    if not isinstance(image, np.ndarray):
        return f"expected a numpy array, got {type(image).__name__}"
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        return f"expected BGR uint8 HxWx3, got shape={image.shape} dtype={image.dtype}"
    if image.shape[0] == 0 or image.shape[1] == 0:
        return f"empty image {image.shape}"
    return None


_KERNELS: dict[int, np.ndarray] = {}


_DISCS: dict[int, np.ndarray] = {}
# Up to this radius an erosion with a disc kernel costs less than a distance transform (a
# patch of the load's size: 38 vs 115 µs at rho 8; 148 vs 114 µs at rho 17).
_KERNEL_MAX_RHO = 12


def _disc(rho: int) -> np.ndarray:
    """The pixels within ``rho`` (Euclidean, inclusive) of the centre, as a kernel."""
    k = _DISCS.get(rho)
    if k is None:
        r = np.arange(-rho, rho + 1)
        k = _DISCS[rho] = ((r[:, None] ** 2 + r[None, :] ** 2) <= rho * rho).astype(np.uint8)
    return k


def _kernel(size: int) -> np.ndarray:
    k = _KERNELS.get(size)
    if k is None:
        k = _KERNELS[size] = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    return k


def _value_bound(params: DetectConfig) -> int | None:
    """The upper V bound when it is the whole HSV range (hue and saturation full, V from
    0: the default black load), else None."""
    lo, hi = params.hsv_lo, params.hsv_hi
    if lo[0] == 0 and hi[0] >= 179 and lo[1] == 0 and hi[1] >= 255 and lo[2] == 0:
        return hi[2]
    return None


def threshold(image_bgr: np.ndarray, params: DetectConfig) -> np.ndarray:
    """Steps 2-3: the binary mask (uint8 0/255) of pixels inside the HSV range.

    When the hue and saturation ranges are full (the default black load: only V matters)
    the HSV conversion is skipped: V = max(B, G, R), so ``V <= hi`` is exactly ``B, G, R
    <= hi`` and ``inRange`` on the BGR image gives the same mask at a third of the cost."""
    lo, hi = params.hsv_lo, params.hsv_hi
    v = _value_bound(params)
    if v is not None:
        return cv2.inRange(image_bgr, (0, 0, 0), (v, v, v))
    hsv = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV)
    if lo[0] <= hi[0]:
        return cv2.inRange(hsv, tuple(lo), tuple(hi))
    # Hue wraps (red): [lo_h, 179] or [0, hi_h].
    upper = cv2.inRange(hsv, (lo[0], lo[1], lo[2]), (179, hi[1], hi[2]))
    lower = cv2.inRange(hsv, (0, lo[1], lo[2]), (hi[0], hi[1], hi[2]))
    return cv2.bitwise_or(upper, lower, dst=upper)


def open_mask(mask: np.ndarray, params: DetectConfig) -> np.ndarray:
    """Step 4: erode then dilate (an opening) with an elliptic kernel."""
    k = _kernel(params.kernel_px)
    if params.erode_iterations and params.erode_iterations == params.dilate_iterations:
        # one call for both (the same pixels; an ROI window's opening: ~34 against ~38 µs)
        return cv2.morphologyEx(mask, cv2.MORPH_OPEN, k, iterations=params.erode_iterations)
    if params.erode_iterations:
        mask = cv2.erode(mask, k, iterations=params.erode_iterations)
    if params.dilate_iterations:
        mask = cv2.dilate(mask, k, iterations=params.dilate_iterations)
    return mask


def _region_moments(patch: np.ndarray) -> dict[str, float]:
    """Image moments of a 0/255 region: 255 x the binary ones, so the centroid m10/m00,
    m01/m00 is the binary one, bit for bit (integer sums, exact in doubles, of the same
    ratio), in a third of the time (OpenCV's grey moments are vectorised, its binary ones
    are not: ~8 against ~20 us for a load's 66 x 65 patch)."""
    return cv2.moments(patch)


def _filled_centroid(contour: np.ndarray, pm: dict[str, float]) -> tuple[float, float]:
    """The centroid of a contour's filled region (its pixels, holes filled) from the
    moments ``pm`` of its polygon (through the outline's pixel centres) and the sum of its
    points, without the region: by Pick's theorem and its first-moment form a region of N
    pixels with an outline of B points around a polygon of area A has N = A + B / 2 + 1, and
    its pixels sum to the polygon's first moment + half the outline's sum + the outline's
    points weighted by their turn (1 / 2 pi of it; the turns add up to 2 pi), taken here as
    their mean. Within 0.011 px of the pixels' centroid (:func:`_region_moments`) on every
    lone tight-window blob of the recordings and the bench's frames (median < 0.001 px), at
    a fifth of the cost (tracking's clean views)."""
    n = len(contour)
    sx, sy, _, _ = cv2.sumElems(contour)
    count = pm["m00"] + 0.5 * n + 1.0
    k = 0.5 + 1.0 / n
    return (pm["m10"] + k * sx) / count, (pm["m01"] + k * sy) / count


def _blob_moments(contour: np.ndarray, x: int, y: int, w: int, h: int) -> dict[str, float]:
    """Image moments of the contour's filled region (holes such as a highlight filled), in
    the coordinates of the bounding box (x, y, w, h); see :func:`_region_moments`."""
    patch = np.zeros((h, w), np.uint8)
    cv2.drawContours(patch, [contour], 0, 255, thickness=cv2.FILLED, offset=(-x, -y))
    return _region_moments(patch)


def _axis_ratio(m: dict[str, float]) -> float:
    """sqrt(minor / major eigenvalue) of the second central moments: 1 for a disc."""
    a, b, c = m["mu20"], m["mu02"], m["mu11"]
    half = 0.5 * (a + b)
    d = math.sqrt(0.25 * (a - b) ** 2 + c * c)
    return math.sqrt(max(half - d, 0.0) / (half + d)) if half + d > 0 else 0.0


def _circle_by_edges(
    image_bgr: np.ndarray,
    bbox: tuple[int, int, int, int],
    radius: float,
    window: tuple[int, int, int, int],
) -> tuple[tuple[float, float], float] | None:
    """Find a disc of about ``radius`` px inside a blob's bounding box from the image's
    edges: the load merged with (or lying on) a dark patch or shadow still has an edge
    against it. Every edge pixel votes for the centres one radius away along its gradient;
    the edge pixels on a circle around the strongest vote, facing it, must cover at least
    60 % of the circle; they are fitted with an ellipse. Returns (centre, RMS residual px)
    or None. ``window`` is the searched part of the image (the ROI or the whole frame)."""
    wx, wy, ww, wh = window
    pad = 3
    x0, y0 = max(bbox[0] - pad, wx), max(bbox[1] - pad, wy)
    x1 = min(bbox[0] + bbox[2] + pad, wx + ww)
    y1 = min(bbox[1] + bbox[3] + pad, wy + wh)
    if radius < 4 or x1 - x0 < radius or y1 - y0 < radius:
        return None
    gray = cv2.cvtColor(image_bgr[y0:y1, x0:x1], cv2.COLOR_BGR2GRAY)
    gray = cv2.GaussianBlur(gray, (5, 5), 1.0)
    edges = cv2.Canny(gray, 20, 40)
    ys, xs = np.nonzero(edges)
    if len(xs) < 8:
        return None
    gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3)[ys, xs]
    gy = cv2.Sobel(gray, cv2.CV_32F, 0, 1, ksize=3)[ys, xs]
    mag = np.hypot(gx, gy)
    mag[mag == 0] = 1.0
    nx, ny = gx / mag, gy / mag
    px, py = xs.astype(np.float64), ys.astype(np.float64)
    vx = np.concatenate([px + radius * nx, px - radius * nx])
    vy = np.concatenate([py + radius * ny, py - radius * ny])
    h, w = gray.shape
    hist, _, _ = np.histogram2d(vy, vx, bins=(h, w), range=[[0, h], [0, w]])
    hist = cv2.GaussianBlur(hist.astype(np.float32), (0, 0), 1.5)
    iy, ix = np.unravel_index(int(np.argmax(hist)), hist.shape)
    cx, cy = float(ix) + 0.5, float(iy) + 0.5
    tol = max(1.5, 0.12 * radius)
    da = db = angle = 0.0
    rx = ry = px[:0]
    for _ in range(2):
        dx, dy = px - cx, py - cy
        d = np.hypot(dx, dy)
        d[d == 0] = 1.0
        facing = np.abs(dx * nx + dy * ny) / d > 0.8  # the gradient points along the radius
        on = (np.abs(d - radius) < tol) & facing
        rx, ry = px[on], py[on]
        if len(rx) < 12:
            return None
        bins = np.unique(
            ((np.arctan2(ry - cy, rx - cx) + math.pi) / (2 * math.pi) * 36).astype(int) % 36
        )
        if len(bins) < 0.7 * 36:
            return None
        rim = np.stack([rx, ry], axis=1).astype(np.float32)
        (cx, cy), (da, db), angle = cv2.fitEllipseDirect(rim)
        if not (math.isfinite(cx) and math.isfinite(cy) and da > 1 and db > 1):
            return None
        radius = 0.25 * (da + db)
    if min(da, db) / max(da, db) < 0.6:
        return None
    t = math.radians(angle)
    ct, st = math.cos(t), math.sin(t)
    dx, dy = rx - cx, ry - cy
    r = np.sqrt(((dx * ct + dy * st) / (0.5 * da)) ** 2 + ((-dx * st + dy * ct) / (0.5 * db)) ** 2)
    residual = float(np.sqrt(np.mean((r - 1.0) ** 2))) * 0.5 * min(da, db)
    return (float(x0 + cx), float(y0 + cy)), residual


# The rim of a load merged with a dark patch (``_circle_by_outline``): the share of the
# circle's 32 sectors (inside the window) the blob's outline must follow, the share of the
# disc the filled blob must cover, and the radii voted for (x the expected radius).
_RIM_MIN_ARC = 0.5
_RIM_MIN_COVER = 0.9
_RIM_MIN_BEYOND = 0.15
_RIM_RADII = (0.9, 1.0, 1.1)
# The disc of a rim found in the image's edges must be this full of the mask (a cord's slit
# and a highlight take some of it: two loads of seeds 8 and 9 were at 0.72 and 0.83).
_EDGE_MIN_FILL = 0.7
_EDGE_MIN_FILL_UNJUDGED = 0.97  # without the shading gate to check the rim (bare detect())
# A sphere's projected outline rounder than this (minor / major axis) is fitted as a circle.
_ROUND_OUTLINE = 0.98


def _filled_blob(
    mask: np.ndarray, contour: np.ndarray, window: tuple[int, int, int, int], pad: int
) -> tuple[np.ndarray, tuple[int, int]]:
    """The contour's region with its holes filled, on a patch of ``mask`` (whose corner is
    the ``window``'s) around its bounding box widened by ``pad``: (patch, its corner in mask
    coordinates)."""
    x0, y0 = window[0], window[1]
    bx, by, bw, bh = cv2.boundingRect(contour)
    px0, py0 = max(bx - x0 - pad, 0), max(by - y0 - pad, 0)
    px1 = min(bx - x0 + bw + pad, mask.shape[1])
    py1 = min(by - y0 + bh + pad, mask.shape[0])
    blob = np.zeros((py1 - py0, px1 - px0), np.uint8)
    cv2.drawContours(blob, [contour], 0, 255, cv2.FILLED, offset=(-x0 - px0, -y0 - py0))
    return blob, (px0, py0)


def _circle_by_outline(
    mask: np.ndarray,
    contour: np.ndarray,
    radius: float,
    window: tuple[int, int, int, int],
    image_wh: tuple[int, int],
) -> tuple[tuple[float, float], float, float, float, np.ndarray] | None:
    """Find a disc of about ``radius`` px in a blob that is more than the load (the load
    merged with a dark rectangle, a cross or a big disc, often with a cord's slit and a
    highlight as well): the blob's outline follows the load's rim where the load meets the
    ground. Each outline point votes for the centres ``_RIM_RADII`` x radius inside along
    its normal; around the strongest vote the outline points on a circle, facing it, are
    fitted with a circle. It must follow ``_RIM_MIN_ARC`` of the circle (the sectors inside
    the window) and the filled blob must cover ``_RIM_MIN_COVER`` of its disc. Returns
    (centre, radius, RMS residual px, arc share, the rim's outline points) in image
    pixels, or None."""
    if radius < 4:
        return None
    x0, y0 = window[0], window[1]
    blob, (px0, py0) = _filled_blob(mask, contour, window, 3)
    pts = contour.reshape(-1, 2) - (x0 + px0, y0 + py0)
    # the window's (or image's) own edge is no rim
    lo_x, lo_y = -px0, -py0
    hi_x = min(window[2], image_wh[0] - x0) - 1 - px0
    hi_y = min(window[3], image_wh[1] - y0) - 1 - py0
    keep = (pts[:, 0] > lo_x) & (pts[:, 1] > lo_y) & (pts[:, 0] < hi_x) & (pts[:, 1] < hi_y)
    pts = pts[keep]
    if len(pts) < 16:
        return None
    smooth = cv2.GaussianBlur(blob.astype(np.float32), (0, 0), 2.0)
    gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3)[pts[:, 1], pts[:, 0]]
    gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3)[pts[:, 1], pts[:, 0]]
    mag = np.hypot(gx, gy)
    ok = mag > 1e-3
    pts, gx, gy, mag = pts[ok], gx[ok], gy[ok], mag[ok]
    if len(pts) < 16:
        return None
    nx, ny = gx / mag, gy / mag  # the inward normal (the blob is 255 inside)
    p = pts.astype(np.float64)
    h, w = blob.shape
    votes = np.zeros((h, w), np.float32)
    for k in _RIM_RADII:
        vx = np.round(p[:, 0] + k * radius * nx).astype(np.intp)
        vy = np.round(p[:, 1] + k * radius * ny).astype(np.intp)
        inb = (vx >= 0) & (vy >= 0) & (vx < w) & (vy < h)
        np.add.at(votes, (vy[inb], vx[inb]), 1.0)
    peak = cv2.GaussianBlur(votes, (0, 0), max(1.0, 0.06 * radius))
    iy, ix = np.unravel_index(int(np.argmax(peak)), peak.shape)
    cx, cy, rad = float(ix), float(iy), radius
    tol = max(1.5, 0.1 * radius)
    sel = np.zeros(len(p), bool)
    for _ in range(3):
        dx, dy = p[:, 0] - cx, p[:, 1] - cy
        d = np.hypot(dx, dy)
        d[d == 0] = 1.0
        facing = -(dx * nx + dy * ny) / d > 0.7  # the inward normal points at the centre
        sel = (np.abs(d - rad) < tol) & facing
        if int(sel.sum()) < 12:
            return None
        circle = _circle_fit(p[sel])
        if circle is None or not 0.8 * radius <= circle[2] <= 1.2 * radius:
            return None
        cx, cy, rad = circle
        tol = max(1.0, 0.06 * rad)
    # the sectors of the circle inside the window, and those the outline follows
    t = (np.arange(32) + 0.5) * (2 * math.pi / 32) - math.pi
    sx, sy = cx + rad * np.cos(t), cy + rad * np.sin(t)
    inside = (sx > lo_x) & (sy > lo_y) & (sx < hi_x) & (sy < hi_y)
    if inside.sum() < 16:
        return None
    ang = np.arctan2(p[sel, 1] - cy, p[sel, 0] - cx)
    sectors = ((ang + math.pi) * (32 / (2 * math.pi))).astype(np.intp) % 32
    followed = np.zeros(32, bool)
    followed[sectors] = True
    arc = float((followed & inside).sum()) / float(inside.sum())
    if arc < _RIM_MIN_ARC:
        return None
    # The load is dark all over: a ring just inside the rim must lie in the blob (but for a
    # cord's slit), where a lumpy patch has dents; and the blob must be more than the load
    # (else it was scored as itself).
    ring = (np.arange(64) + 0.5) * (2 * math.pi / 64)
    rx = np.round(cx + 0.88 * rad * np.cos(ring)).astype(np.intp)
    ry = np.round(cy + 0.88 * rad * np.sin(ring)).astype(np.intp)
    seen = (rx > lo_x) & (ry > lo_y) & (rx < hi_x) & (ry < hi_y)
    seen &= (rx >= 0) & (ry >= 0) & (rx < w) & (ry < h)
    if seen.sum() < 32:
        return None
    ring_cover = float((blob[ry[seen], rx[seen]] > 0).mean())
    yy, xx = np.mgrid[0:h, 0:w]
    far = (xx - cx) ** 2 + (yy - cy) ** 2 > (1.15 * rad) ** 2
    beyond = float(np.count_nonzero(blob[far])) / (math.pi * rad * rad)
    if ring_cover < _RIM_MIN_COVER or beyond < _RIM_MIN_BEYOND:
        return None
    res = np.hypot(p[sel, 0] - cx, p[sel, 1] - cy) - rad
    rms = float(np.sqrt(np.mean(res * res)))
    return (cx + x0 + px0, cy + y0 + py0), rad, rms, arc, p[sel] + (x0 + px0, y0 + py0)


def _sphere_rim(
    rim: np.ndarray, outline: np.ndarray | None
) -> tuple[tuple[float, float], float] | None:
    """The centre and RMS residual (px) of the outline points ``rim`` fitted with the
    shape of ``outline`` (the sphere's projected outline there, ``Hint.outline_at``): a
    circle fitted where that ellipse is mapped to a circle of the same area. Off the image
    centre, and more so through a pincushion lens, the sphere's image is an ellipse (axis
    ratio 0.83 at the image's side), which a circle does not follow. None when the outline
    is unknown or all but round (the circle's fit stands)."""
    if outline is None or len(outline) < 5:
        return None
    (_ox, _oy), (da, db), angle = cv2.fitEllipseDirect(np.asarray(outline, np.float32))
    if not (da > 0 and db > 0) or min(da, db) > _ROUND_OUTLINE * max(da, db):
        return None
    t = math.radians(angle)
    c, s = math.cos(t), math.sin(t)
    g = math.sqrt(da * db)
    ka, kb = g / da, g / db  # along the ellipse's two axes: to the circle of its area
    q = np.asarray(rim, np.float64)
    mx, my = float(q[:, 0].mean()), float(q[:, 1].mean())
    dx, dy = q[:, 0] - mx, q[:, 1] - my
    u, v = ka * (dx * c + dy * s), kb * (dy * c - dx * s)
    circle = _circle_fit(np.stack([u, v], axis=1))
    if circle is None:
        return None
    cu, cv, rad = circle
    res = np.hypot(u - cu, v - cv) - rad
    cu, cv = cu / ka, cv / kb  # back to the image
    return (mx + cu * c - cv * s, my + cu * s + cv * c), float(np.sqrt(np.mean(res * res)))


def _filled_share(mask: np.ndarray, centre: tuple[float, float], radius: float) -> float:
    """Share of the pixels within ``radius`` of ``centre`` (mask coordinates) that are set,
    over the part of that disc inside the mask (0 when less than half of it is)."""
    h, w = mask.shape
    r = math.ceil(radius)
    cx, cy = round(centre[0]), round(centre[1])
    x0, y0 = max(cx - r, 0), max(cy - r, 0)
    x1, y1 = min(cx + r + 1, w), min(cy + r + 1, h)
    if x1 <= x0 or y1 <= y0:
        return 0.0
    yy, xx = np.mgrid[y0:y1, x0:x1]
    inside = (xx - centre[0]) ** 2 + (yy - centre[1]) ** 2 <= radius * radius
    if inside.sum() < 0.5 * math.pi * radius * radius:
        return 0.0
    return float((mask[y0:y1, x0:x1][inside] > 0).mean())


# Each factor's raw measure, the config key that sets its gate, and whether the measure
# must be above (+1) or below (-1) the gate ("size" is |ln(area / expected)| <= ln g).
GATES: dict[str, tuple[str, str, int]] = {
    "size": ("size_ratio_raw", "size_gate", -1),
    "circularity": ("circularity_raw", "min_circularity", +1),
    "solidity": ("solidity_raw", "min_solidity", +1),
    "fill": ("fill_raw", "min_fill", +1),
    "axis": ("axis_raw", "min_axis_ratio", +1),
    "residual": ("residual_px_raw", "max_ellipse_residual_px", -1),
    "fit": ("inliers_raw", "", +1),
    "outline": ("outline_raw", "max_outline_mismatch", -1),
    "shading": ("shading_raw", "min_shading", +1),
    "sphere": ("sphere_raw", "", +1),
    "cord_missing": ("cord_visible_raw", "", -1),
    "cord_absent": ("cord_ground_raw", "", -1),
    "cord_across": ("cord_across_raw", "min_cord_across", +1),
    "in_image": ("in_image_raw", "", +1),
}


def weakest_gate(factors: dict[str, float]) -> str:
    """The factor of a blob's score that is lowest: the gate that rejected it."""
    return min(FACTORS, key=lambda k: factors.get(k, 1.0))


def _logistic(x: float) -> float:
    if x >= 30.0:
        return 1.0
    if x <= -30.0:
        return 0.0
    return 1.0 / (1.0 + math.exp(-x))


# The soft gates: each factor is logistic((measure - gate) / width), 0.5 at the gate.
_W_SIZE = 0.15  # in |ln(area / expected)|
_W_SHAPE = 0.04  # circularity, axis ratio
_W_FILL = 0.02
_MAX_EXCESS, _W_EXCESS = 0.03, 0.008  # blob area outside the fitted ellipse / its area
_W_RESIDUAL_PX = 0.25
_MIN_INLIERS, _W_INLIERS = 0.45, 0.04  # share of the outline on the fitted ellipse
_MIN_ARC_CUT = 0.35
_MIN_ARC, _W_ARC = 0.55, 0.015  # share of the angles around the centre the inliers cover
_CLEAN_FILL = 0.985  # fill above this and uncut: the filled region's centroid is the centre
# The tail cut's openings: discs of these shares of the expected radius, smallest first (a
# cord narrower than the first is cut where it meets the load; a cord seen from a camera
# right beside the attachment is wide at the rim and needs the wider ones). After a wide
# opening, each part cut off must reach _TAIL_REACH x the radius from the centre.
_TAIL_OPENINGS = (0.3, 0.6, 0.85)
_TAIL_REACH = 1.6
# On tuning seed 9 every load found by a tail cut had >= 1.03 x its area and reached
# >= 1.53 x its radius from the centre of its enclosing circle: the wide openings are
# tried only above these margins.
_TAIL_MIN_AREA, _TAIL_MIN_EXTENT = 0.85, 1.35


def _ellipse_residuals(q: np.ndarray, fit: Any) -> np.ndarray:
    """Signed radial distance (px, approximately) of points (N, 2) from an ellipse."""
    (cx, cy), (da, db), angle = fit
    t = math.radians(angle)
    ct, st = math.cos(t), math.sin(t)
    dx, dy = q[:, 0] - cx, q[:, 1] - cy
    # ((dx ct + dy st) 2/da)^2 + ((dy ct - dx st) 2/db)^2, in place (the same arithmetic)
    xr = dx * ct
    xr += dy * st
    xr *= 2.0 / da
    yr = dy * ct
    yr -= dx * st
    yr *= 2.0 / db
    xr *= xr
    yr *= yr
    xr += yr
    r = np.sqrt(xr, out=xr)
    r -= 1.0
    r *= 0.25 * (da + db)
    return r


def _circle_fit(q: np.ndarray) -> tuple[float, float, float] | None:
    """Algebraic least-squares circle (Kasa) through points (N, 2): (cx, cy, radius),
    solved in closed form on centred coordinates (a 2x2 system, no lstsq)."""
    q = np.asarray(q, np.float64)
    n = len(q)
    if n < 3:
        return None
    mx, my = float(np.add.reduce(q[:, 0])) / n, float(np.add.reduce(q[:, 1])) / n
    u, v = q[:, 0] - mx, q[:, 1] - my
    uu, vv, uv = float(u @ u), float(v @ v), float(u @ v)
    r2 = u * u + v * v
    bu, bv = 0.5 * float(u @ r2), 0.5 * float(v @ r2)
    det = uu * vv - uv * uv
    if abs(det) < 1e-9:
        return None
    uc = (bu * vv - bv * uv) / det
    vc = (bv * uu - bu * uv) / det
    rad2 = uc * uc + vc * vc + (uu + vv) / n
    if not (rad2 > 1.0 and math.isfinite(rad2)):
        return None
    return mx + uc, my + vc, math.sqrt(rad2)


def _ransac_circle(q: np.ndarray, tries: int = 24) -> tuple[float, float, float] | None:
    """The circle through three outline points (a third of the outline apart, at ``tries``
    offsets) that the most points lie on."""
    n = len(q)
    if n < 12:
        return None
    i = (np.arange(tries) * n) // tries
    a, b, c = q[i], q[(i + n // 3) % n], q[(i + 2 * n // 3) % n]
    # circumcentres of the triangles (a, b, c)
    ax, ay, bx, by, cx, cy = a[:, 0], a[:, 1], b[:, 0], b[:, 1], c[:, 0], c[:, 1]
    bc, ca, ab = by - cy, cy - ay, ay - by
    d = 2.0 * (ax * bc + bx * ca + cx * ab)
    ok = np.abs(d) > 1e-6
    if not ok.any():
        return None
    d = np.where(ok, d, 1.0)
    a2, b2, c2 = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
    ux = (a2 * bc + b2 * ca + c2 * ab) / d
    uy = (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / d
    r = np.hypot(ax - ux, ay - uy)
    # |distance of every point from every centre - its radius|, in place (points x tries)
    dist = q[:, None, 0] - ux[None]
    np.hypot(dist, q[:, None, 1] - uy[None], out=dist)
    dist -= r[None]
    np.abs(dist, out=dist)
    votes = np.where(ok, (dist < np.maximum(1.0, 0.08 * r)[None]).sum(axis=0), -1)
    k = int(np.argmax(votes))
    if votes[k] < 8:
        return None
    return float(ux[k]), float(uy[k]), float(r[k])


def _inlier_tol(da: float, db: float) -> float:
    """How far (px) an outline point may be from a fitted ellipse (axes da, db) and count
    as on it: 6 % of its mean radius, at least 1 px."""
    return max(1.0, 0.06 * 0.25 * (da + db))


# The sectors around a fitted centre whose share the arc measure counts (``_score_blob``).
_ARC_SECTORS = 32


def _arc_share(pts: np.ndarray, centre: tuple[float, float]) -> float:
    """The share of the ``_ARC_SECTORS`` sectors around ``centre`` that hold a point."""
    ang = np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0])
    sectors = ((ang + math.pi) * (_ARC_SECTORS / (2 * math.pi))).astype(np.intp) % _ARC_SECTORS
    return np.count_nonzero(np.bincount(sectors, minlength=_ARC_SECTORS)) / _ARC_SECTORS


def _whole_arc(contour: np.ndarray, centre: tuple[float, float], da: float, db: float) -> bool:
    """True when every sector of :func:`_arc_share` holds a point of ``contour`` (a blob's
    closed 8-connected outline) whose points are all inliers of the uncut ellipse fit
    (centre, axes da, db), known without their angles: an inlier lies at least d = (1 -
    tol / mean radius) x min(da, db) / 2 from the centre (``_inlier_tol``), so consecutive
    points (<= sqrt 2 px apart) are at most g = 2 asin(sqrt 2 / 2d) apart in angle; when
    the centre is inside the outline it winds around it, and with g below 0.8 of a sector
    some point lies within g / 2 of each sector's middle. False when that cannot be told
    (then the angles are counted)."""
    mean = 0.25 * (da + db)
    d_min = (1.0 - _inlier_tol(da, db) / mean) * 0.5 * min(da, db)
    if d_min <= 1.0:
        return False
    gap = 2.0 * math.asin(min(1.0, math.sqrt(2.0) / (2.0 * d_min)))
    if gap >= 0.8 * 2.0 * math.pi / _ARC_SECTORS:
        return False
    return cv2.pointPolygonTest(contour, (float(centre[0]), float(centre[1])), False) > 0


def _share(keep: np.ndarray) -> float:
    """The share of True in a boolean array."""
    if keep.base is _ALL_KEPT:  # a whole-outline fit's (:func:`_whole_outline_fit`)
        return 1.0
    return np.count_nonzero(keep) / len(keep)


def _robust_ellipse(
    pts: np.ndarray, seed: np.ndarray, cut: bool = False, outline_first: bool = False
) -> tuple[tuple[float, float], tuple[float, float], float, float, np.ndarray] | None:
    """Fit an ellipse to outline points (N, 2), dropping the points off it (a slit cut by
    a cord, a notch from a highlight, the chord where a leg hides the load, a tail) and
    refitting with a shrinking tolerance. ``seed`` (the hull's vertices, which slits and
    notches do not reach) gives the first fit. With ``outline_first`` (tracking) the
    ellipse through the whole uncut outline is tried before: when every point is an inlier
    of it (the textbook view) it is the answer. Returns (centre, (axis a, axis b) px, angle
    deg, RMS radial residual of the inliers px, the inlier mask) or None."""
    q = pts.astype(np.float64)
    if outline_first and not cut:
        whole = _whole_outline_fit(pts, q)
        if whole is not None:
            return whole
    # A circle first (three parameters cannot bend round a chord or a slit the way an
    # ellipse's five can): from the hull's vertices, then the outline's points near it.
    circle = _circle_fit(seed if len(seed) >= 6 else q)
    if circle is not None and not cut:
        # A clean view (the textbook case, and most frames): nearly every outline point is
        # on the hull's circle; one ellipse fit through them is the answer.
        cx, cy, rad = circle
        d = np.abs(np.hypot(q[:, 0] - cx, q[:, 1] - cy) - rad)
        near = d < max(1.0, 0.08 * rad)
        n_near = np.count_nonzero(near)
        if n_near >= 0.97 * len(near):
            # every point near: the integer points themselves (the same fit, without the
            # float copy: OpenCV converts them alike)
            e = cv2.fitEllipseDirect(pts if n_near == len(near) else q[near].astype(np.float32))
            (ex, ey), (da, db), angle = e
            if da > 1.0 and db > 1.0 and math.isfinite(ex) and math.isfinite(ey):
                res = _ellipse_residuals(q, e)
                keep = np.abs(res) < _inlier_tol(da, db)
                if np.count_nonzero(keep) >= 0.95 * len(keep):
                    r = res[keep]
                    rms = math.sqrt(float(r @ r) / len(r))
                    return (float(ex), float(ey)), (float(da), float(db)), float(angle), rms, keep
    fit = None if circle is None else _refine(q, circle, cut)
    if fit is None or _share(fit[4]) < 0.8:
        # Something joined the load (a patch, a leg) and moved the hull: start again from
        # the circle through three outline points that most of the outline lies on.
        start = _ransac_circle(q)
        other = None if start is None else _refine(q, start, cut)
        if other is not None and (fit is None or _share(other[4]) > _share(fit[4])):
            fit = other
    return fit


# Read-only all-True inlier masks (views of one array): a whole-outline fit keeps every point.
_ALL_KEPT = np.ones(1 << 14, bool)
_ALL_KEPT.flags.writeable = False


def _whole_outline_fit(
    pts: np.ndarray, q: np.ndarray
) -> tuple[tuple[float, float], tuple[float, float], float, float, np.ndarray] | None:
    """The ellipse through every outline point (integer ``pts``, float ``q``) when every
    point is an inlier of it, as :func:`_robust_ellipse` returns a fit; else None. It is the
    clean view's fit whenever every point is also near the hull's circle (most views); an
    elongated view's ends may be off that circle, and then this fit keeps them. The
    residuals are :func:`_ellipse_residuals`' in fewer array operations (one affine map to
    the unit circle, then the distance from its centre): the same to ~1e-13 px."""
    e = cv2.fitEllipseDirect(pts)
    (ex, ey), (da, db), angle = e
    n = len(q)
    if not (da > 1.0 and db > 1.0 and math.isfinite(ex) and math.isfinite(ey)) or n > len(
        _ALL_KEPT
    ):
        return None
    t = math.radians(angle)
    ct, st = math.cos(t), math.sin(t)
    ka, kb = 2.0 / da, 2.0 / db
    to_unit = np.array(
        [
            [ka * ct, ka * st, -ka * (ex * ct + ey * st)],
            [-kb * st, kb * ct, -kb * (ey * ct - ex * st)],
        ]
    )
    z: np.ndarray = cv2.transform(q.reshape(-1, 1, 2), to_unit).reshape(-1, 2)
    np.multiply(z, z, out=z)
    r = z[:, 0] + z[:, 1]
    np.sqrt(r, out=r)
    r -= 1.0  # the residuals over the mean radius 0.25 (da + db)
    mean = 0.25 * (da + db)
    if mean * cv2.norm(r, cv2.NORM_INF) >= _inlier_tol(da, db):
        return None
    rms = mean * cv2.norm(r, cv2.NORM_L2) / math.sqrt(n)
    return (float(ex), float(ey)), (float(da), float(db)), float(angle), rms, _ALL_KEPT[:n]


def _ellipse_inliers(q: np.ndarray, fit: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """The outline's residuals to an OpenCV ellipse ``fit`` and the points within 6 % of its
    mean radius (at least 1 px); None for a degenerate fit or fewer than 8 such points."""
    (cx, cy), (da, db), _angle = fit
    if not (da > 1.0 and db > 1.0 and math.isfinite(cx) and math.isfinite(cy)):
        return None
    res = _ellipse_residuals(q, fit)
    keep = np.abs(res) < _inlier_tol(da, db)
    if np.count_nonzero(keep) < 8:
        return None
    return res, keep


def _refine(
    q: np.ndarray, circle: tuple[float, float, float] | None, cut: bool
) -> tuple[tuple[float, float], tuple[float, float], float, float, np.ndarray] | None:
    """From a first circle: the outline's points near it, a circle through them, then an
    ellipse through the points near that (a circle for a short arc at the image edge)."""
    near = q
    for share in (0.25, 0.12):
        if circle is None:
            return None
        cx, cy, rad = circle
        d = np.abs(np.hypot(q[:, 0] - cx, q[:, 1] - cy) - rad)
        near = q[d < max(1.0, share * rad)]
        if len(near) < 8:
            return None
        circle = _circle_fit(near)
    if circle is None:
        return None
    fit = cv2.fitEllipseDirect(near.astype(np.float32))
    inliers = _ellipse_inliers(q, fit)
    if inliers is None:
        return None
    fit = cv2.fitEllipseDirect(q[inliers[1]].astype(np.float32))
    inliers = _ellipse_inliers(q, fit)
    if inliers is None:
        return None
    res, keep = inliers
    (cx, cy), (da, db), angle = fit
    if cut and min(da, db) < 0.75 * max(da, db):
        # Part of an arc bends an ellipse's five parameters: take the circle through it.
        circle = _circle_fit(q[keep])
        if circle is None:
            return None
        cx, cy, rad = circle
        da = db = 2.0 * rad
        angle = 0.0
        res = np.hypot(q[:, 0] - cx, q[:, 1] - cy) - rad
        keep = np.abs(res) < max(1.0, 0.12 * rad)
        if np.count_nonzero(keep) < 8:
            return None
    r = res[keep]
    rms = math.sqrt(float(r @ r) / len(r))
    return (float(cx), float(cy)), (float(da), float(db)), float(angle), rms, keep


def _score_blob(
    mask: np.ndarray,
    contour: np.ndarray,
    pm: dict[str, float],
    est_area: float,
    radius: float | None,
    window: tuple[int, int, int, int],
    image_wh: tuple[int, int],
    params: DetectConfig,
    hint: Hint | None,
    fit_pts: np.ndarray | None = None,
    lone: bool = False,
    occluded: bool = False,
) -> tuple[Candidate | None, dict[str, float]]:
    """Score one blob: size x shape x distance to the prediction, each factor a soft gate
    (:func:`_logistic`, 0.5 at the configured gate), so no single measure rejects a view
    whose other measures are textbook. Shape is measured on an ellipse fitted robustly to
    the outline (so a cord's slit, a highlight's notch or a leg's chord do not count) and
    on the hull. ``lone``: the mask holds this blob alone, without holes, so its pixels are
    the filled blob (not drawn again); ``occluded``: part of its outline is an occluder's
    (``fit_pts`` leave it out), so its centre is the fit's, never its pixels'. Returns (the
    candidate or None when no ellipse fits, the factors)."""
    x, y, w, h = cv2.boundingRect(contour)
    x0, y0, ww, wh = window
    lo_x, lo_y = x0, y0  # the window's first column/row is the image edge or the ROI's
    hi_x, hi_y = min(x0 + ww, image_wh[0]) - 1, min(y0 + wh, image_wh[1]) - 1
    cut = x <= lo_x or y <= lo_y or x + w - 1 >= hi_x or y + h - 1 >= hi_y
    pts = contour.reshape(-1, 2) if fit_pts is None else fit_pts
    if cut:
        xs, ys = pts[:, 0], pts[:, 1]
        pts = pts[(xs > lo_x) & (ys > lo_y) & (xs < hi_x) & (ys < hi_y)]
    factors: dict[str, float] = {"area_px": est_area}
    hull = cv2.convexHull(contour)
    seed = hull.reshape(-1, 2)
    if cut:
        sx, sy = seed[:, 0], seed[:, 1]
        seed = seed[(sx > lo_x) & (sy > lo_y) & (sx < hi_x) & (sy < hi_y)]
    tracking = hint is not None and hint.predicted_px is not None
    fit = _robust_ellipse(pts, seed, cut, tracking) if len(pts) >= 8 else None
    if fit is None:
        factors["shape"] = 0.0
        return None, factors
    (cx, cy), (da, db), angle, residual, keep = fit
    inliers = _share(keep)
    whole = inliers == 1.0 and not cut and fit_pts is None
    arc = (
        1.0 if whole and _whole_arc(contour, (cx, cy), da, db) else _arc_share(pts[keep], (cx, cy))
    )
    axis = min(da, db) / max(da, db)
    ell_area = 0.25 * math.pi * da * db
    # Fill: the share of the fitted ellipse (inside the window) that the blob covers, over
    # the ellipse's box (image coordinates ex0..ex1, ey0..ey1; clipped to the window)
    half_major = 0.5 * max(da, db)
    ex0, ey0 = math.floor(cx - half_major) - 1, math.floor(cy - half_major) - 1
    ex1, ey1 = math.ceil(cx + half_major) + 2, math.ceil(cy + half_major) + 2
    mx0, my0 = max(ex0 - x0, 0), max(ey0 - y0, 0)
    mx1, my1 = min(ex1 - x0, mask.shape[1]), min(ey1 - y0, mask.shape[0])
    fill, excess = 0.0, 1.0
    filled = None  # the filled blob over the ellipse's box, when drawn
    if mx1 > mx0 and my1 > my0:
        ell = np.zeros((my1 - my0, mx1 - mx0), np.uint8)
        centre_fp = (round((cx - x0 - mx0) * 16), round((cy - y0 - my0) * 16))
        axes_fp = (round(0.5 * da * 16), round(0.5 * db * 16))
        cv2.ellipse(ell, centre_fp, axes_fp, angle, 0, 360, 255, -1, cv2.LINE_8, 4)
        n_ell = cv2.countNonZero(ell)
        if n_ell:
            both = cv2.bitwise_and(ell, mask[my0:my1, mx0:mx1])
            inside = cv2.countNonZero(both)
            fill = inside / n_ell
            # the blob's pixels (holes filled) outside the ellipse: lobes of a patch (a
            # slit, a notch or a chord only remove pixels; a tail is cut off and rescored)
            if lone:
                filled, filled_inside = mask[my0:my1, mx0:mx1], inside
            else:
                filled = np.zeros(ell.shape, np.uint8)
                cv2.drawContours(
                    filled, [contour], 0, 255, cv2.FILLED, offset=(-x0 - mx0, -y0 - my0)
                )
                filled_inside = cv2.countNonZero(cv2.bitwise_and(filled, ell))
            excess = max(0.0, est_area - filled_inside) / n_ell
    hull_area = cv2.contourArea(hull)
    hull_perim = cv2.arcLength(hull, True)
    circ = min(1.0, 4.0 * math.pi * hull_area / hull_perim**2) if hull_perim > 0 else 0.0
    solidity = min(1.0, pm["m00"] / hull_area) if hull_area > 0 else 1.0
    size_ratio = ell_area / (math.pi * radius * radius) if radius else 1.0
    f_size = (
        _logistic((math.log(params.size_gate) - abs(math.log(size_ratio))) / _W_SIZE)
        if (radius and params.size_gate > 0)
        else 1.0
    )
    f_circ = _logistic((circ - params.min_circularity) / _W_SHAPE)
    f_fill = _logistic((fill - params.min_fill) / _W_FILL) * _logistic(
        (_MAX_EXCESS - excess) / _W_EXCESS
    )
    f_solid = _logistic((solidity - params.min_solidity) / _W_SHAPE) if params.min_solidity else 1.0
    f_axis = _logistic((axis - params.min_axis_ratio) / _W_SHAPE)
    f_res = (
        _logistic((params.max_ellipse_residual_px - residual) / _W_RESIDUAL_PX)
        if params.max_ellipse_residual_px > 0
        else 1.0
    )
    min_arc = _MIN_ARC_CUT if cut else _MIN_ARC  # the image edge may hide much of a load
    f_fit = _logistic((inliers - _MIN_INLIERS) / _W_INLIERS) * _logistic((arc - min_arc) / _W_ARC)
    f_dist = 1.0
    if hint is not None and hint.predicted_px is not None and radius:
        d = math.hypot(cx - hint.predicted_px[0], cy - hint.predicted_px[1]) / radius
        f_dist = 0.5 + 0.5 * _logistic((4.0 - d) / 0.7)
    score = f_size * f_circ * f_solid * f_fill * f_axis * f_res * f_fit * f_dist
    factors.update(
        size=f_size,
        circularity=f_circ,
        solidity=f_solid,
        fill=f_fill,
        axis=f_axis,
        residual=f_res,
        fit=f_fit,
        distance=f_dist,
        score=score,
        size_ratio_raw=size_ratio,
        circularity_raw=circ,
        solidity_raw=solidity,
        fill_raw=fill,
        excess_raw=excess,
        axis_raw=axis,
        residual_px_raw=residual,
        ellipse_a_px=0.5 * da,
        ellipse_b_px=0.5 * db,
        ellipse_angle_deg=angle,
        inliers_raw=inliers,
        arc_raw=arc,
    )
    centre = (cx, cy)
    clean = not cut and not occluded and fill >= _CLEAN_FILL and solidity >= _CLEAN_FILL
    if clean and tracking:  # the filled region's centroid from the outline (cheaper)
        centre = _filled_centroid(contour, pm)
    elif clean:
        bx, by = x - x0, y - y0  # the blob's box in the window
        if filled is not None and mx0 <= bx and my0 <= by and bx + w <= mx1 and by + h <= my1:
            # the whole blob is already drawn, filled, in the ellipse's box: its moments
            m = _region_moments(filled)
            ox, oy = x0 + mx0, y0 + my0
        else:
            m = _blob_moments(contour, x, y, w, h)
            ox, oy = x, y
        if m["m00"] > 0:
            centre = (ox + m["m10"] / m["m00"], oy + m["m01"] / m["m00"])
    if cut and not params.edge_fit:
        m = _blob_moments(contour, x, y, w, h)
        if m["m00"] > 0:
            centre = (x + m["m10"] / m["m00"], y + m["m01"] / m["m00"])
    area = pm["m00"] + 0.5 * len(contour)
    extent = (min(x, ex0), min(y, ey0), max(x + w, ex1), max(y + h, ey1))
    cand = Candidate(centre, area, circ, solidity, score, axis, residual, cut, factors, extent)
    return cand, factors


# A drawn ellipse's pixels lie within this of the true ellipse (its polygon is inscribed;
# the filled edges add at most a pixel): the margin of ``_unscorable_area``.
_RASTER_MARGIN_PX = 2.0


def _unscorable_area(radius: float, params: DetectConfig) -> float:
    """The blob area (px) above which :func:`_score_blob` cannot reach ``min_score``,
    whatever ellipse it fits: the size factor caps the ellipse at R x the expected area
    and the axis factor its axis ratio at >= A, so it covers at most n pixels (with
    ``_RASTER_MARGIN_PX``); the excess factor caps the blob's pixels outside it at E x n.
    A blob larger than (1 + E) n has its score below min_score (the score is a product of
    factors <= 1). Infinite when the gates give no such bound."""
    if not 0.0 < params.min_score < 1.0 or params.size_gate <= 0:
        return math.inf
    logit = math.log(params.min_score / (1.0 - params.min_score))
    ratio = params.size_gate * math.exp(-_W_SIZE * logit)  # R: ab <= R r^2 (semi-axes)
    axis = params.min_axis_ratio + _W_SHAPE * logit  # A: b >= A a
    excess = _MAX_EXCESS - _W_EXCESS * logit  # E
    if axis <= 0.0 or excess < 0.0:
        return math.inf
    ab = ratio * radius * radius
    a_plus_b = math.sqrt(ab) * (1.0 / math.sqrt(axis) + math.sqrt(axis))  # largest at b = A a
    m = _RASTER_MARGIN_PX
    return (1.0 + excess) * math.pi * (ab + m * a_plus_b + m * m)


# On the tuning seeds 7-9 (1500 scenes) the true detections' mismatch had median 0.008 and
# maximum 0.295 (a white load with a leg); the gate (0.35) and width keep that at 0.94.
_W_OUTLINE = 0.02
_SATURATED = 250  # V at or above this: clipped, no shading to see
_SHADE_R = 0.7  # the share of the fitted ellipse whose shading is measured (not its rim)


def _shape_matrix(a: float, b: float, angle_deg: float) -> np.ndarray:
    """An ellipse's shape alone (semi-axes a, b, direction): R diag(1, (minor/major)^2) R^T
    with the major axis along R's first column."""
    t = math.radians(angle_deg if a >= b else angle_deg + 90.0)
    q = (min(a, b) / max(a, b)) ** 2 if max(a, b) > 0 else 1.0
    c, s = math.cos(t), math.sin(t)
    return np.array([[c * c + q * s * s, (1 - q) * c * s], [(1 - q) * c * s, s * s + q * c * c]])


def outline_mismatch(factors: dict[str, float], outline: np.ndarray) -> float | None:
    """How far a blob's fitted ellipse is in shape from ``outline``, the sphere's projected
    outline at that pixel: the Frobenius distance of their shape matrices / sqrt 2 (0: the
    same axis ratio and direction; a circle against a 0.75 ellipse: 0.31)."""
    if len(outline) < 5 or "ellipse_a_px" not in factors:
        return None
    (_, _), (da, db), angle = cv2.fitEllipseDirect(np.asarray(outline, np.float32))
    if not (da > 0 and db > 0):
        return None
    want = _shape_matrix(0.5 * da, 0.5 * db, angle)
    got = _shape_matrix(
        factors["ellipse_a_px"], factors["ellipse_b_px"], factors["ellipse_angle_deg"]
    )
    return float(np.linalg.norm(got - want)) / math.sqrt(2.0)


def _scaled(cand: Candidate, factors: dict[str, float], f: float) -> Candidate:
    """``cand`` with its score multiplied by a gate's factor ``f``, and ``factors`` (which
    record the gate's measures) with the new score."""
    factors["score"] = cand.score * f
    return dataclasses.replace(cand, score=cand.score * f, factors=factors)


def _ellipse_factors(cand: Candidate) -> dict[str, float]:
    """A copy of ``cand``'s factors with its fitted ellipse; a rim found in a merged blob
    has none and gets the circle of its area."""
    factors = dict(cand.factors) if cand.factors is not None else {}
    if "ellipse_a_px" not in factors:
        r = math.sqrt(cand.area_px / math.pi)
        factors.update(ellipse_a_px=r, ellipse_b_px=r, ellipse_angle_deg=0.0)
    return factors


def _outline_gate(cand: Candidate, params: DetectConfig, hint: Hint | None) -> Candidate:
    """The outline factor on a passing candidate (computed last: it costs a projection):
    the candidate with its score multiplied by it, or unchanged without the geometry. Only
    while acquiring (no prediction): a tracked load is near its predicted pixel, and the
    ROI path stays cheap."""
    if hint is None or hint.outline_at is None or hint.predicted_px is not None:
        return cand
    if cand.factors is None or cand.cut:
        return cand
    outline = hint.outline_at(*cand.pixel)
    d = None if outline is None else outline_mismatch(cand.factors, outline)
    if d is None:
        return cand
    factors = dict(cand.factors)
    factors["outline_raw"] = d
    f = 1.0
    if params.max_outline_mismatch > 0:
        f = _logistic((params.max_outline_mismatch - d) / _W_OUTLINE)
    factors["outline"] = f
    return _scaled(cand, factors, f)


class Shading(NamedTuple):
    """A candidate's light (:func:`sphere_shading`)."""

    spread: float  # std of the fitted b x + c y + d z over the mean V
    sphere: float  # d over the mean V: the light growing towards the disc's centre
    hidden: float  # the share of the inner disc out of the HSV range (a highlight, a cord)


def sphere_shading(
    image_bgr: np.ndarray,
    params: DetectConfig,
    centre: tuple[float, float],
    factors: dict[str, float],
) -> Shading | None:
    """How much a candidate's brightness varies the way a lit sphere's does: the value V
    (max of B, G, R) of its pixels inside the HSV range and below saturation, within
    ``_SHADE_R`` of its fitted ellipse (clear of the rim, where the ground blends in), fitted
    by least squares to a + b x + c y + d sqrt(1 - x^2 - y^2) (x, y across the ellipse: the
    normal of a sphere seen through it); returns the spread (standard deviation) of the
    fitted b x + c y + d z over the mean V (:class:`Shading`, with the sphere term and the
    share of the disc out of the range). A sphere under the sun and the sky shows the
    sun's share of its light across its disc (0.03-0.3 on the tuning seeds); a flat patch of
    the same outline is even but for vignetting, noise and the odd shadow (median 0.01).
    None when the candidate has no fitted ellipse, too few pixels, or clipped ones (a
    saturated sensor shows no shading)."""
    if "ellipse_a_px" not in factors:
        return None
    a, b = _SHADE_R * factors["ellipse_a_px"], _SHADE_R * factors["ellipse_b_px"]
    if min(a, b) < 3.0:
        return None
    cx, cy = centre
    t = math.radians(factors["ellipse_angle_deg"])
    reach = max(a, b)
    h, w = image_bgr.shape[:2]
    x0, y0 = max(math.floor(cx - reach), 0), max(math.floor(cy - reach), 0)
    x1, y1 = min(math.ceil(cx + reach) + 1, w), min(math.ceil(cy + reach) + 1, h)
    if x1 - x0 < 4 or y1 - y0 < 4:
        return None
    patch = image_bgr[y0:y1, x0:x1]
    value = patch.max(axis=2)
    yy, xx = np.mgrid[y0:y1, x0:x1]
    dx, dy = xx - cx, yy - cy
    c, s = math.cos(t), math.sin(t)
    u = (dx * c + dy * s) / a
    v = (dy * c - dx * s) / b
    r2 = u * u + v * v
    disc = r2 < 1.0
    inside = disc & (threshold(patch, params) > 0)
    sel = inside & (value < _SATURATED)
    n = int(np.count_nonzero(sel))
    if n < 30 or n < 0.5 * np.count_nonzero(disc) or n < 0.97 * np.count_nonzero(inside):
        return None
    val = value[sel].astype(np.float64)
    design = np.stack([np.ones(n), u[sel], v[sel], np.sqrt(1.0 - r2[sel])], axis=1)
    coef, *_ = np.linalg.lstsq(design, val, rcond=None)
    mean = float(val.mean())
    if mean <= 1.0:
        return None
    spread = float((design[:, 1:] @ coef[1:]).std()) / mean
    hidden = 1.0 - np.count_nonzero(inside) / max(int(np.count_nonzero(disc)), 1)
    return Shading(spread, float(coef[3]) / mean, hidden)


# The cord's evidence (:func:`cord_seen`): sampled from _CORD_REACH[0] to [1] x the radius
# from the centre (clear of the load's rim, before it widens off the frame), where its
# image is at most _CORD_MAX_WIDTH x the radius wide; every _CORD_STEP_PX, the mean grey
# across its middle half against the grey just beside it, on both sides; a sample sees it
# when both sides differ by more than _CORD_CONTRAST grey levels the same way.
_CORD_REACH = (1.3, 4.0)
_CORD_MAX_WIDTH = 1.5
_CORD_STEP_PX = 2.0
_CORD_CONTRAST = 6.0
# The exposures (x the configured colour) at which the cord may be seen: auto-exposure and
# vignetting (0.6-1.5 and up to 0.4 darker at the corners in the bench), with room to spare.
_CORD_GAIN = (0.5, 2.0)
# A cord is sure to stand out from a ground this many grey levels beyond every grey it can
# have (the tuning seeds 7-8, main e8bc28b: where both sides were >= 10 beyond, the cord
# was seen for 560 of 564 loads found and for none of 33 flat patches).
_VISIBLE_MARGIN = 20.0


def _cord_bands(
    image_bgr: np.ndarray, cord: np.ndarray, centre: tuple[float, float], radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Every ``_CORD_STEP_PX`` along the cord's predicted image (``Hint.cord_at``), from
    ``_CORD_REACH[0]`` to ``[1]`` x the radius: the mean grey across its middle half and the
    grey 2 px beyond its edges on either side. None when too little of it is in the image."""
    h, w = image_bgr.shape[:2]
    d = np.hypot(cord[:, 0] - centre[0], cord[:, 1] - centre[1])
    sel = (d >= _CORD_REACH[0] * radius) & (d <= _CORD_REACH[1] * radius)
    sel &= cord[:, 2] <= _CORD_MAX_WIDTH * radius
    sel &= (cord[:, 0] >= 3) & (cord[:, 1] >= 3) & (cord[:, 0] < w - 4) & (cord[:, 1] < h - 4)
    p = cord[sel]
    if len(p) < 2:
        return None
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1])))])
    if arc[-1] < 0.5 * radius:
        return None
    at = np.arange(0.0, arc[-1], _CORD_STEP_PX)
    x, y = np.interp(at, arc, p[:, 0]), np.interp(at, arc, p[:, 1])
    width = np.interp(at, arc, p[:, 2])
    tx, ty = np.gradient(x), np.gradient(y)
    norm = np.hypot(tx, ty)
    norm[norm == 0] = 1.0
    tx, ty = tx / norm, ty / norm
    side = 0.5 * width + 2.0
    # the grey of a crop around the samples (their reach plus the widest side step)
    pad = math.ceil(float(side.max())) + 3
    x0, y0 = max(int(x.min()) - pad, 0), max(int(y.min()) - pad, 0)
    x1, y1 = min(int(x.max()) + pad + 1, w), min(int(y.max()) + pad + 1, h)
    grey = cv2.cvtColor(image_bgr[y0:y1, x0:x1], cv2.COLOR_BGR2GRAY).astype(np.float32)

    def band(across: np.ndarray) -> np.ndarray:
        """Mean grey at ``across`` px beside the line, over 3 px along it."""
        xs = np.concatenate([x - across * ty + k * tx for k in (-1.0, 0.0, 1.0)]) - x0
        ys = np.concatenate([y + across * tx + k * ty for k in (-1.0, 0.0, 1.0)]) - y0
        got = cv2.remap(
            grey,
            xs.astype(np.float32)[None],
            ys.astype(np.float32)[None],
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )[0]
        return np.asarray(got.reshape(3, -1).mean(axis=0))

    line = (band(-0.25 * width) + band(0.0 * width) + band(0.25 * width)) / 3.0
    return line, band(side), band(-side)


def cord_seen(
    image_bgr: np.ndarray, cord: np.ndarray, centre: tuple[float, float], radius: float
) -> float | None:
    """The share of the points along the cord's predicted image (``Hint.cord_at``) where a
    thin line of the cord's width stands out from the ground on both sides (lighter or
    darker, whichever more points show): a load hangs on its cord, a flat patch on the
    ground has none running into it. None when too little of the cord is in the image."""
    bands = _cord_bands(image_bgr, cord, centre, radius)
    if bands is None:
        return None
    return _line_share(*bands)


def _line_share(line: np.ndarray, side_a: np.ndarray, side_b: np.ndarray) -> float:
    """The share of the samples where the cord's line is lighter than both sides by more
    than ``_CORD_CONTRAST``, or darker than both, whichever more samples show."""
    d1, d2 = line - side_a, line - side_b
    lighter = np.count_nonzero((d1 > _CORD_CONTRAST) & (d2 > _CORD_CONTRAST))
    darker = np.count_nonzero((d1 < -_CORD_CONTRAST) & (d2 < -_CORD_CONTRAST))
    return max(lighter, darker) / len(line)


def cord_visible(
    image_bgr: np.ndarray,
    cord: np.ndarray,
    centre: tuple[float, float],
    radius: float,
    cord_bgr: tuple[int, int, int],
) -> float | None:
    """The share of the points along the cord's predicted image (as :func:`cord_seen`)
    where the ground on both sides is more than ``_VISIBLE_MARGIN`` grey levels from any
    grey the cord can have (its colour at ``_CORD_GAIN[0]`` to ``[1]`` x): there a hanging
    load's cord must stand out. None when too little of the cord is in the image."""
    bands = _cord_bands(image_bgr, cord, centre, radius)
    if bands is None:
        return None
    _, side_a, side_b = bands
    apart = _apart_from_cord(np.stack([side_a, side_b]), cord_bgr)
    return float(np.mean(apart[0] & apart[1]))


def _apart_from_cord(sides: np.ndarray, cord_bgr: tuple[int, int, int]) -> np.ndarray:
    """Where grey levels ``sides`` are more than ``_VISIBLE_MARGIN`` from every grey a cord
    of ``cord_bgr`` can have (its colour at ``_CORD_GAIN[0]`` to ``[1]`` x)."""
    b, g, r = cord_bgr
    grey = 0.114 * b + 0.587 * g + 0.299 * r  # as cv2.COLOR_BGR2GRAY
    lo, hi = _CORD_GAIN[0] * grey, min(255.0, _CORD_GAIN[1] * grey)
    return (sides < lo - _VISIBLE_MARGIN) | (sides > hi + _VISIBLE_MARGIN)


# Where the cord must show, whatever the shading (:func:`cord_ground`): the ground on both
# sides of its path far from its greys (as :func:`cord_visible`) and textured, the grey of a
# side varying by at least _GROUND_TEXTURE levels (standard deviation) over
# 2 x _TEXTURE_HALF + 1 samples (14 px). Something between the camera and the cord (a
# landing-gear leg, the frame; close to the lens, so smooth and out of focus) hides the cord
# and stands out from its greys as the ground does, but is even. On the tuning seeds 7-18
# (our renderer, main 3055d31; every candidate the shading gate saw), the sides of a
# leg were 0.5-0.8 levels, of the ground 1.4-6; of the 6085 loads' candidates, 7 had their
# cord seen on under 0.2 of its path while the ground beside more than 0.3 of it was far from
# the cord's greys, all behind a leg, and none once the ground had to be textured (1.0: none
# from 0.8 to 2.0 either), against 1201 of the 3043 flat patches' candidates.
_GROUND_TEXTURE = 1.0
_TEXTURE_HALF = 3


def cord_ground(
    image_bgr: np.ndarray,
    cord: np.ndarray,
    centre: tuple[float, float],
    radius: float,
    cord_bgr: tuple[int, int, int],
) -> tuple[float, float] | None:
    """(seen, ground) along the cord's predicted image, from one sampling: the share of the
    points where the cord is seen (:func:`cord_seen`) and the share where the ground on both
    sides is far from every grey the cord can have (:func:`cord_visible`) and textured
    (``_GROUND_TEXTURE``): there a hanging load's cord cannot be hidden by an even occluder
    in front of it. None when too little of the cord is in the image."""
    bands = _cord_bands(image_bgr, cord, centre, radius)
    if bands is None:
        return None
    line, side_a, side_b = bands
    sides = np.stack([side_a, side_b]).astype(np.float64)
    ground = _apart_from_cord(sides, cord_bgr)
    ground &= _running_std(sides, _TEXTURE_HALF) >= _GROUND_TEXTURE
    return _line_share(line, side_a, side_b), float(np.mean(ground[0] & ground[1]))


def _running_std(rows: np.ndarray, half: int) -> np.ndarray:
    """The standard deviation of each row over a window of 2 x ``half`` + 1 samples centred
    on every sample (the ends repeated), from running sums."""
    n = 2 * half + 1
    padded = np.pad(rows, ((0, 0), (half + 1, half)), mode="edge")
    padded[:, 0] = 0.0
    s1 = np.cumsum(padded, axis=1)
    s2 = np.cumsum(padded * padded, axis=1)
    mean = (s1[:, n:] - s1[:, :-n]) / n
    var = (s2[:, n:] - s2[:, :-n]) / n - mean * mean
    return np.sqrt(np.maximum(var, 0.0))


# On the tuning seeds (7, 10, 11; 1500 scenes, our renderer with flat ellipses) the loads'
# shading had 1st percentile 0.02-0.03 but went down to 0.007 for matte loads under a high
# sun and a bright sky (seed 7 scene 895: the inner disc is evenly lit); the flat patches'
# median was 0.01. So the gate alone is low (0.01). A candidate whose outline is off the
# sphere's (outline mismatch above OFF_OUTLINE; the loads' 99th percentile was 0.02 for
# black, 0.16 for the others, the flat patches' median 0.2) must show clear shading,
# _OFF_SHADING: together they rejected 135 of the 163 flat patches the other gates took
# and 2 of 926 loads (0.005 rejected 118 and 1, 0.015 143 and 4).
_W_SHADING = 0.003
OFF_OUTLINE, _W_OFF_OUTLINE = 0.08, 0.01
_OFF_SHADING = 0.04


# The cord as a depth cue: a load hangs on its cord, a flat patch on the ground has none
# running into it. A candidate with no cord seen (:func:`cord_seen` below CORD_SEEN, or
# none of the cord's image to check) needs at least _NO_CORD_SHADING, and an outline off
# the sphere's raises its need _NO_CORD_RAISE times as much again; one whose cord is seen
# needs _CORD_RELIEF x the shading it would otherwise. On the tuning seeds 8-12 (5000
# scenes, our renderer) the cord was seen for 80 % of the loads found (not: a light cord on
# a bright ground, a dark one on a dark ground, or where it leaves the frame at once) and
# for none of the 22 look-alikes taken with the load out of view. On seeds 7-12 (6000
# scenes, main 9f557b5) this took the false detections from 25 to 9 of 1754, the misses in
# view 15 to 15 of 3418 (without the raise: 13 and 15; the raise for a merged rim's need
# too: 8 and 20; at 0.5: 10 and 19 with it).
CORD_SEEN, _W_CORD = 0.45, 0.05
_NO_CORD_SHADING = 0.02
_CORD_RELIEF = 0.5
_NO_CORD_RAISE = 1.0
# A cord that is not seen where the ground beside at least _CORD_VISIBLE of its path is sure
# to show it (:func:`cord_visible`) is missing: strong evidence of a flat patch (the tuning
# seeds 7-8: 4 of 564 loads found, all of 33 flat patches). The candidate then needs the
# shading of an off outline.
_CORD_VISIBLE = 0.5
_MISSING_CORD_SHADING = _OFF_SHADING
# The sphere term (:func:`sphere_shading`): a sphere under the sun and the sky, seen from
# above, is lit most where it faces up, towards the camera: its light grows towards the
# disc's centre (d > 0), which a flat patch's need not (a shadow's edge or vignetting across
# it is a slope). Judged only when no cord is seen, for a dark load (its range ends at
# V <= _DARK_V_MAX, far below saturation: a bright load's lit centre clips, which bends the
# fit) whose inner disc is clear (under _MAX_HIDDEN of it out of the range: a glossy load's
# highlight, a light cord or a leg there take out the pixels the fit needs; seeds 13/61 and
# 18/652, glossy black loads with 4.5 and 26 % hidden, had terms of -0.04 and -0.01). On the
# tuning seeds 7-8 (main e8bc28b) the black loads' term was positive for 35 of the 35 whose
# cord was not seen (and 153 of 155 whose cord was), the flat patches' for 24 of 57.
_DARK_V_MAX = 128
_MAX_HIDDEN = 0.02
_MIN_SPHERE, _W_SPHERE = 0.0, 0.01
# An absent cord (factor ``cord_absent``, :func:`cord_ground`): seen on under _CORD_ABSENT of
# its path while textured ground far from its greys lies beside more than _ABSENT_GROUND of
# it: no shading can make that a hanging load (a flat patch in a shadow's edge or the drone's
# shadow shows the shading of a sphere: the tuning seeds' flat look-alikes that passed the
# shading gate with the load out of view had 0.08-0.18). Chosen on the tuning seeds 7-18
# (numbers at _GROUND_TEXTURE): none of the loads' candidates below 0.2 and above 0.3; two
# (9/723, 12/330) seen on under 0.3.
_CORD_ABSENT, _ABSENT_GROUND = 0.2, 0.3


def _cord_beyond(
    cord_at: CordAt, cand: Candidate, factors: dict[str, float]
) -> tuple[np.ndarray | None, float]:
    """The cord's predicted image from the candidate's top out past the stretch beyond its
    rim that the cord rules sample (``_CORD_REACH``), and the candidate's mean radius (px,
    of its fitted ellipse in ``factors``)."""
    radius = 0.5 * (factors["ellipse_a_px"] + factors["ellipse_b_px"])
    return cord_at(cand.pixel[0], cand.pixel[1], (_CORD_REACH[1] + 0.5) * radius), radius


def _cord_unseen(
    cand: Candidate, image_bgr: np.ndarray, hint: Hint, factors: dict[str, float]
) -> tuple[float, float]:
    """(unseen, visible): unseen is 1 when no cord is seen running into the candidate (or
    none can be checked), 0 when it is (soft, :func:`cord_seen` against ``CORD_SEEN``);
    visible is 1 when the ground beside the cord's path is sure to show a cord of
    ``Hint.cord_bgr`` (soft, :func:`cord_visible` against ``_CORD_VISIBLE``), else 0.
    Records them (``cord_unseen``, ``cord_visible``) and the raw shares (``cord_raw``,
    ``cord_visible_raw``) in ``factors``."""
    if hint.cord_at is None:
        return 0.0, 0.0  # no geometry for the cord: no evidence either way
    cord, radius = _cord_beyond(hint.cord_at, cand, factors)
    seen = None if cord is None else cord_seen(image_bgr, cord, cand.pixel, radius)
    unseen = visible = 0.0
    if seen is None:
        unseen = 1.0
    else:
        factors["cord_raw"] = seen
        unseen = 1.0 - _logistic((seen - CORD_SEEN) / _W_CORD)
        if cord is not None and hint.cord_bgr is not None and unseen > 0.5:
            ground = cord_visible(image_bgr, cord, cand.pixel, radius, hint.cord_bgr)
            if ground is not None:
                factors["cord_visible_raw"] = ground
                visible = _logistic((ground - _CORD_VISIBLE) / _W_CORD)
    factors["cord_unseen"] = unseen
    factors["cord_visible"] = visible
    return unseen, visible


def _shading_known(params: DetectConfig, hint: Hint | None) -> bool:
    """Whether the shading gate judges candidates: on (``detect.min_shading`` > 0) and the
    tracker's geometry given (``Hint.outline_at``)."""
    return params.min_shading > 0 and hint is not None and hint.outline_at is not None


def _missing_cord_gate(
    cand: Candidate, image_bgr: np.ndarray, hint: Hint | None, factors: dict[str, float]
) -> Candidate:
    """For a candidate whose shading cannot be judged (clipped: a white or bright load in
    bright light), the cord alone: the factor ``cord_missing`` is 0 when no cord is seen
    where the ground is sure to show one (:func:`_cord_unseen`), else 1."""
    if hint is None or hint.cord_bgr is None:
        return cand
    unseen, visible = _cord_unseen(cand, image_bgr, hint, factors)
    f = 1.0 - unseen * visible
    factors["cord_missing"] = f
    return _scaled(cand, factors, f)


def _cord_absent_gate(
    cand: Candidate,
    image_bgr: np.ndarray,
    params: DetectConfig,
    hint: Hint | None,
    strict: bool = False,
) -> Candidate:
    """The cord-absent factor on a passing candidate while acquiring (with the cord's path
    and colour): 1 - absent x ground, absent 1 when the cord is seen on under
    ``_CORD_ABSENT`` of its path, ground 1 when textured ground that would show it lies
    beside more than ``_ABSENT_GROUND`` of it (soft, :func:`cord_ground`). Only where the
    shading gate judges (:func:`_shading_known`)."""
    if not _shading_known(params, hint) or hint is None:
        return cand  # as the shading gate: a bare detect() call, or a drawn flat disc
    if hint.cord_at is None or hint.cord_bgr is None:
        return cand
    if hint.predicted_px is not None and not strict:
        return cand
    factors = _ellipse_factors(cand)
    cord, radius = _cord_beyond(hint.cord_at, cand, factors)
    got = None if cord is None else cord_ground(image_bgr, cord, cand.pixel, radius, hint.cord_bgr)
    if got is None:
        return cand
    seen, ground = got
    absent = 1.0 - _logistic((seen - _CORD_ABSENT) / _W_CORD)
    f = 1.0 - absent * _logistic((ground - _ABSENT_GROUND) / _W_CORD)
    factors["cord_ground_raw"] = ground
    factors["cord_absent"] = f
    return _scaled(cand, factors, f)


def _shading_gate(
    cand: Candidate,
    image_bgr: np.ndarray,
    params: DetectConfig,
    hint: Hint | None,
    strict: bool = False,
) -> Candidate:
    """The shading factor on a passing candidate (:func:`sphere_shading` against
    ``detect.min_shading``, or the stricter ``_OFF_SHADING`` when the outline is off the
    sphere's or, ``strict``, for a rim found in a merged blob; at least ``_NO_CORD_SHADING``,
    and an off outline's raise twice, when no cord is seen running into it; half as much
    when one is): the candidate with its
    score multiplied by it. Like the outline gate, only with the tracker's geometry
    (``Hint.outline_at``) and only while acquiring (no prediction): a tracked load is where
    it was, and the ROI path stays cheap."""
    if not _shading_known(params, hint):
        return cand  # no tracker geometry: a bare detect() call (a drawn test scene)
    if hint is not None and hint.predicted_px is not None and not strict:
        return cand
    factors = _ellipse_factors(cand)
    got = sphere_shading(image_bgr, params, cand.pixel, factors)
    if got is None:
        return _missing_cord_gate(cand, image_bgr, hint, factors)
    shade, sphere, hidden = got
    judged = params.hsv_hi[2] <= _DARK_V_MAX and hidden < _MAX_HIDDEN
    dim_centre = judged and sphere < _MIN_SPHERE + 4 * _W_SPHERE
    need = params.min_shading
    if strict:  # a rim found in a merged blob: half a circle is a weaker hypothesis
        need = max(need, _OFF_SHADING)
    elif "outline_raw" in factors:
        off = _logistic((factors["outline_raw"] - OFF_OUTLINE) / _W_OFF_OUTLINE)
        need += off * max(0.0, _OFF_SHADING - need)
    # with no cord seen: at least _NO_CORD_SHADING, and an off outline's raise again; at
    # least _MISSING_CORD_SHADING where the ground would show the cord
    raised = 0.0 if strict else need - params.min_shading
    alone = max(need, _NO_CORD_SHADING) + _NO_CORD_RAISE * raised
    missing = max(alone, _MISSING_CORD_SHADING)
    unseen = 0.0  # without the cord's geometry (load.cable_visible false) no evidence
    cord_known = hint is not None and hint.cord_at is not None
    if hint is not None and cord_known and (shade < missing + 4 * _W_SHADING or dim_centre):
        unseen, visible = _cord_unseen(cand, image_bgr, hint, factors)
        if unseen > 0.5:
            # not seen beyond the rim (often none of it in view: the load at the image
            # edge, the cord leaving the frame), but a cord of its contrasting colour seen
            # all the way across the load is its cord too (unless the ground beside its
            # path beyond says that it would show there)
            across = _across(cand, image_bgr, params, hint, factors, _ACROSS_SEEN_SHIFT)
            if across is not None:
                seen = _logistic((across - _ACROSS_SEEN) / _W_ACROSS)
                unseen *= 1.0 - seen * (1.0 - visible)
                factors["cord_on_path_raw"] = across
                factors["cord_unseen"] = unseen
        alone += visible * (missing - alone)
        need = unseen * alone + (1.0 - unseen) * need * _CORD_RELIEF
    f = _logistic((shade - need) / _W_SHADING)
    factors["shading_raw"] = shade
    factors["shading_need"] = need
    factors["shading"] = f
    if judged:  # without a cord seen, a dark load's centre must be lit as a sphere's is
        factors["sphere_raw"] = sphere
        factors["sphere"] = 1.0 - unseen * _logistic((_MIN_SPHERE - sphere) / _W_SPHERE)
        f *= factors["sphere"]
    return _scaled(cand, factors, f)


# The cord across the load (:func:`cord_across`). The cord is tied to the load's top, which
# a camera above sees inside the disc, so its image runs from there across the load to the
# rim. Where its colour is outside the load's HSV range at every exposure from _CORD_GAIN[0]
# to [1] x (a light cord on a black load, a dark one on a coloured load) it shows there as a
# line out of the range or of another grey than the load beside it; a flat patch of the
# load's colour has none. The stretch is sampled every pixel from the top until it leaves
# _ACROSS_REACH of the fitted ellipse (clear of the rim, where the ground blends in). A
# sample sees the cord when a pixel across its middle half is out of the range, or its grey
# differs from the grey _CORD_SIDE_PX beyond its edges on both sides by more than
# _CORD_CONTRAST the same way (a thin cord blends with a coloured load in the pixels). The
# path is searched _ACROSS_SHIFT x the radius to either side (the candidate's centre may be
# off by a few pixels: a shadow joining the blob, the lens). No evidence (None) with fewer
# than _ACROSS_MIN_PX samples in the image.
_ACROSS_REACH = 0.85
_ACROSS_MIN_PX = 5
_ACROSS_SHIFT = 0.15
_CORD_SIDE_PX = 2.0
_W_ACROSS = 0.03
# A cord seen across the load on its predicted path (:func:`cord_across` at least
# _ACROSS_SEEN, soft, the path shifted by at most _ACROSS_SEEN_SHIFT x the radius: the cord
# is tied to the top, so the load's own cord runs there, where another cord over a flat
# look-alike lying under it crosses it anywhere) is its cord seen: the shading gate's need
# is then not raised for want of one beyond the rim. On the tuning seeds 7-12 (main
# b6695b0, every candidate whose cord was not seen beyond its rim, with a contrasting cord,
# at _ACROSS_SHIFT) the loads' share was >= 0.9 for 172 of 172, the flat patches' (1277) at
# most 0.74; 17/644's half of a red lid split by the load's dark cord across it, 1.0 at a
# shift of 0.15, 0.6 at 0.1, 0 at 0.05.
_ACROSS_SEEN, _ACROSS_SEEN_SHIFT = 0.9, 0.05


def cord_contrasts(params: DetectConfig, cord_bgr: tuple[int, int, int] | None) -> bool:
    """Whether a cord of colour ``cord_bgr`` is outside the HSV range at every exposure
    from ``_CORD_GAIN[0]`` to ``[1]`` x (checked at five gains), so it must show across
    the load."""
    if cord_bgr is None:
        return False
    gains = np.linspace(_CORD_GAIN[0], _CORD_GAIN[1], 5)[:, None]
    bgr = np.clip(gains * np.asarray(cord_bgr, float), 0, 255).astype(np.uint8)
    return not np.any(threshold(bgr[None], params))


def cord_across(
    image_bgr: np.ndarray,
    params: DetectConfig,
    cord: np.ndarray,
    centre: tuple[float, float],
    factors: dict[str, float],
    max_shift: float = _ACROSS_SHIFT,
) -> float | None:
    """The share of the points along the cord's predicted image over the load (from its
    first point, the load's top, until it leaves ``_ACROSS_REACH`` of the fitted ellipse)
    that see the cord (out of the HSV range, or another grey than both sides), at the best
    of the paths shifted up to ``max_shift`` x the radius across (``_ACROSS_SHIFT``); None when
    the stretch has too few points in the image."""
    h, w = image_bgr.shape[:2]
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(cord[:, 0]), np.diff(cord[:, 1])))])
    at = np.arange(0.0, arc[-1], 1.0)
    x, y = np.interp(at, arc, cord[:, 0]), np.interp(at, arc, cord[:, 1])
    t = math.radians(factors["ellipse_angle_deg"])
    c, s = math.cos(t), math.sin(t)
    dx, dy = x - centre[0], y - centre[1]
    a, b = factors["ellipse_a_px"], factors["ellipse_b_px"]
    rr = ((dx * c + dy * s) / a) ** 2 + ((dy * c - dx * s) / b) ** 2
    beyond = np.flatnonzero(rr >= _ACROSS_REACH**2)
    end = int(beyond[0]) if len(beyond) else len(at)
    x, y, at = x[:end], y[:end], at[:end]
    inside = (x >= 0) & (y >= 0) & (x <= w - 1) & (y <= h - 1)
    if np.count_nonzero(inside) < _ACROSS_MIN_PX:
        return None
    x, y = x[inside], y[inside]
    width = np.interp(at[inside], arc, cord[:, 2])
    tx, ty = cord[-1, 0] - cord[0, 0], cord[-1, 1] - cord[0, 1]
    norm = math.hypot(tx, ty) or 1.0
    nx, ny = -ty / norm, tx / norm  # across the cord
    reach = max(1, round(max_shift * 0.5 * (a + b)))
    shift = np.arange(-reach, reach + 1, dtype=float)[:, None]  # paths x samples
    side = 0.5 * width + _CORD_SIDE_PX
    # every path's pixels, in a crop around them: the line (3 across its middle half), sides
    span = reach + float(side.max()) + 1.0
    x0, y0 = max(math.floor(float(x.min()) - span), 0), max(math.floor(float(y.min()) - span), 0)
    x1 = min(math.ceil(float(x.max()) + span) + 1, w)
    y1 = min(math.ceil(float(y.max()) + span) + 1, h)
    crop = image_bgr[y0:y1, x0:x1]
    grey = cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY).astype(np.float32)
    out = threshold(crop, params) == 0

    def pixels(values: np.ndarray, across: np.ndarray | float) -> np.ndarray:
        """``values`` (of the crop) at the paths' points ``across`` px beside the cord."""
        xi = np.clip(np.rint(x + (shift + across) * nx) - x0, 0, x1 - x0 - 1).astype(np.intp)
        yi = np.clip(np.rint(y + (shift + across) * ny) - y0, 0, y1 - y0 - 1).astype(np.intp)
        return np.asarray(values[yi, xi])

    middle = [k * width for k in (-0.25, 0.0, 0.25)]
    line_out = np.logical_or.reduce([pixels(out, o) for o in middle])
    line = np.mean([pixels(grey, o) for o in middle], axis=0)
    d1, d2 = line - pixels(grey, side), line - pixels(grey, -side)
    lighter = line_out | ((d1 > _CORD_CONTRAST) & (d2 > _CORD_CONTRAST))
    darker = line_out | ((d1 < -_CORD_CONTRAST) & (d2 < -_CORD_CONTRAST))
    return float(max(lighter.mean(axis=1).max(), darker.mean(axis=1).max()))


def _across(
    cand: Candidate,
    image_bgr: np.ndarray,
    params: DetectConfig,
    hint: Hint,
    factors: dict[str, float],
    max_shift: float = _ACROSS_SHIFT,
) -> float | None:
    """:func:`cord_across` for a candidate (``factors`` with its fitted ellipse), the paths
    shifted up to ``max_shift`` x the radius, or None when the gate is off, the cord's colour may
    be the load's (:func:`cord_contrasts`) or there is no evidence."""
    if params.min_cord_across <= 0 or hint.cord_at is None:
        return None
    if not cord_contrasts(params, hint.cord_bgr):
        return None
    reach = 1.2 * max(factors["ellipse_a_px"], factors["ellipse_b_px"])
    cord = hint.cord_at(cand.pixel[0], cand.pixel[1], reach)
    if cord is None:
        return None
    return cord_across(image_bgr, params, cord, cand.pixel, factors, max_shift)


def _cord_across_gate(
    cand: Candidate,
    image_bgr: np.ndarray,
    params: DetectConfig,
    hint: Hint | None,
    strict: bool = False,
) -> Candidate:
    """The cord-across factor on a passing candidate (:func:`cord_across` against
    ``detect.min_cord_across``): the candidate with its score multiplied by it, or unchanged
    when the cord's colour may be the load's (:func:`cord_contrasts`) or there is no
    evidence. Like the shading gate only while acquiring, with the tracker's geometry."""
    if params.min_cord_across <= 0 or hint is None or hint.cord_at is None:
        return cand
    if hint.predicted_px is not None and not strict:
        return cand
    factors = _ellipse_factors(cand)
    seen = _across(cand, image_bgr, params, hint, factors)
    if seen is None:
        return cand
    f = _logistic((seen - params.min_cord_across) / _W_ACROSS)
    factors["cord_across_raw"] = seen
    factors["cord_across"] = f
    return _scaled(cand, factors, f)


# Acquiring on most of the disc (factor ``in_image``): a candidate cut by the image's edge
# with under _MIN_IN_IMAGE of its fitted disc in the image, and no cord seen running into
# it (``CORD_SEEN``) or across it (``detect.min_cord_across``), is not acquired (soft,
# width _W_IN_IMAGE): an arc and a straight edge are a weak hypothesis, which any flat patch
# at the edge fits, and its shading is judged on part of a disc. The tracker acquires the
# load once more of it is in view, and a tracked load is followed out to the edge (the gate
# does not act while tracking). On the tuning seeds 7-18 (our renderer, main 3055d31 with
# the merged-rim and cord-absent rules) the 409 loads found cut by the edge with >= 70 % in
# view had 0.725 or more of their fitted disc in the image, the three flat patches taken
# there with the load out of view 0.54-0.63.
_MIN_IN_IMAGE, _W_IN_IMAGE = 0.67, 0.01
# Points spread evenly over the unit disc (rings of equal area, 64 per ring), for the share.
_DISC_RINGS, _DISC_SPOKES = 16, 64


def _unit_disc() -> np.ndarray:
    r = np.sqrt((np.arange(_DISC_RINGS) + 0.5) / _DISC_RINGS)
    t = np.linspace(0.0, 2.0 * math.pi, _DISC_SPOKES, endpoint=False)
    return np.stack([np.outer(r, np.cos(t)).ravel(), np.outer(r, np.sin(t)).ravel()], axis=1)


_UNIT_DISC = _unit_disc()


def in_image_share(
    centre: tuple[float, float], factors: dict[str, float], image_wh: tuple[int, int]
) -> float:
    """The share of a candidate's fitted ellipse (``ellipse_a_px``, ``_b_px``,
    ``_angle_deg`` about ``centre``) inside the image."""
    t = math.radians(factors["ellipse_angle_deg"])
    c, s = math.cos(t), math.sin(t)
    a, b = factors["ellipse_a_px"] * _UNIT_DISC[:, 0], factors["ellipse_b_px"] * _UNIT_DISC[:, 1]
    x, y = centre[0] + a * c - b * s, centre[1] + a * s + b * c
    w, h = image_wh
    inside = (x >= -0.5) & (x <= w - 0.5) & (y >= -0.5) & (y <= h - 0.5)
    return float(np.count_nonzero(inside)) / len(inside)


def _in_image_gate(
    cand: Candidate,
    image_bgr: np.ndarray,
    params: DetectConfig,
    hint: Hint | None,
    strict: bool = False,
) -> Candidate:
    """The in-image factor on a passing candidate cut by the image's edge while acquiring
    with the cord's geometry, where the shading gate judges (``_MIN_IN_IMAGE``), unless the
    cord is seen running into it or across it."""
    if not cand.cut or not _shading_known(params, hint) or hint is None:
        return cand  # as the shading gate: a bare detect() call, or a drawn flat disc
    if hint.cord_at is None:
        return cand  # without the cord's geometry, as every cord rule (load.cable_visible)
    if hint.predicted_px is not None and not strict:
        return cand
    factors = _ellipse_factors(cand)
    h, w = image_bgr.shape[:2]
    share = in_image_share(cand.pixel, factors, (w, h))
    if share >= _MIN_IN_IMAGE + 4 * _W_IN_IMAGE:
        return cand
    if factors.get("cord_across_raw", 0.0) >= params.min_cord_across > 0:
        return cand
    seen = factors.get("cord_raw")
    if seen is None:
        cord, radius = _cord_beyond(hint.cord_at, cand, factors)
        seen = None if cord is None else cord_seen(image_bgr, cord, cand.pixel, radius)
    if seen is not None and seen >= CORD_SEEN:
        return cand
    f = _logistic((share - _MIN_IN_IMAGE) / _W_IN_IMAGE)
    factors["in_image_raw"] = share
    factors["in_image"] = f
    return _scaled(cand, factors, f)


def _sphere_gates(
    cand: Candidate,
    image_bgr: np.ndarray,
    params: DetectConfig,
    hint: Hint | None,
    strict: bool = False,
) -> Candidate:
    """The gates that tell a hanging sphere from a flat patch of its outline (acquiring):
    shading (:func:`_shading_gate`), the cord absent where it must show
    (:func:`_cord_absent_gate`), the cord across it (:func:`_cord_across_gate`), then, for
    a candidate cut by the image's edge, the share of its disc in the image
    (:func:`_in_image_gate`)."""
    cand = _shading_gate(cand, image_bgr, params, hint, strict)
    if cand.score < params.min_score and not strict:  # a merged rim's score is below it
        return cand
    cand = _cord_absent_gate(cand, image_bgr, params, hint, strict)
    if cand.score < params.min_score and not strict:
        return cand
    cand = _cord_across_gate(cand, image_bgr, params, hint, strict)
    if cand.score < params.min_score and not strict:
        return cand
    return _in_image_gate(cand, image_bgr, params, hint, strict)


def _has_lobes(cand: Candidate | None) -> bool:
    """False for a blob that is its own fitted ellipse, all round (uncut, the outline on it,
    filling it, nothing outside it): a round thing of the wrong size has no tail to cut."""
    f = cand.factors if cand is not None else None
    if cand is None or f is None or cand.cut:
        return True
    whole = f["inliers_raw"] >= 0.95 and f["arc_raw"] >= 0.95
    return not (whole and f["fill_raw"] >= 0.97 and f["excess_raw"] <= 0.01)


def disc_opening(
    blob: np.ndarray, rho: int, inner: np.ndarray | None = None, by_kernel: bool = True
) -> np.ndarray | None:
    """The opening of the binary ``blob`` (uint8 0/255) by a disc of radius ``rho`` (the
    pixels within rho of its centre, Euclidean), or None when the erosion leaves nothing.
    The erosion keeps the pixels farther than rho from the background, the dilation the
    pixels within rho of those: by erode/dilate with the disc as kernel, or through
    ``inner``, the blob's exact distance transform (a cost that does not grow with rho; the
    same pixels: tests/test_detect_opening.py)."""
    if by_kernel:
        disc = _disc(rho)
        core = cv2.erode(blob, disc)
        if not cv2.countNonZero(core):
            return None
        opened = cv2.dilate(core, disc)
    else:
        if inner is None:
            inner = cv2.distanceTransform(blob, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        if float(inner.max()) <= rho:
            return None
        core = np.where(inner > rho, 0, 255).astype(np.uint8)  # 0 on the eroded blob
        opened = np.where(
            cv2.distanceTransform(core, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) <= rho, 255, 0
        ).astype(np.uint8)
    return cv2.bitwise_and(opened, blob)


def _cut_tails(
    mask: np.ndarray,
    contour: np.ndarray,
    radius: float,
    window: tuple[int, int, int, int],
    image_wh: tuple[int, int],
    params: DetectConfig,
    hint: Hint | None,
) -> Candidate | None:
    """A load with a tail: the cord in the load's own colour (a dark cord on a dark load, a
    light one on a white load) or a thin leg touching it joins the load's blob. An opening
    with a disc narrower than the load (diameter 0.6, 1.2, then 1.7 x the expected radius,
    ``_TAIL_OPENINGS``) leaves a disc of the load's size unchanged and cuts anything
    narrower than that where it meets the load; the pieces are scored again. Returns the
    best piece that passes at the first opening where one does, or None. The wider
    openings only for a blob of at least ``_TAIL_MIN_AREA`` x the load's area that sticks
    out of a circle of ``_TAIL_MIN_EXTENT`` x its radius (a load with a wide tail; cheap
    to check, and most blobs of the load's size are not)."""
    wide = cv2.contourArea(contour) >= _TAIL_MIN_AREA * math.pi * radius * radius
    wide = wide and cv2.minEnclosingCircle(contour)[1] >= _TAIL_MIN_EXTENT * radius
    # the blob with its holes filled (a highlight inside the load is the load)
    blob, (px0, py0) = _filled_blob(mask, contour, window, 2)
    inner = None  # the blob's distance transform, for the wide openings
    for i, share in enumerate(_TAIL_OPENINGS if wide else _TAIL_OPENINGS[:1]):
        rho = max(2, round(share * radius))
        by_kernel = rho <= _KERNEL_MAX_RHO
        if not by_kernel and inner is None:
            inner = cv2.distanceTransform(blob, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        opened = disc_opening(blob, rho, inner, by_kernel)
        if opened is None:
            break  # nothing survives this opening or a wider one
        reach = _TAIL_REACH if i else 0.0
        best = _tail_pieces(
            contour, blob, opened, reach, (px0, py0), radius, window, image_wh, params, hint
        )
        if best is not None:
            return best
    return None


def _tail_pieces(
    contour: np.ndarray,
    blob: np.ndarray,
    opened: np.ndarray,
    min_reach: float,
    corner: tuple[int, int],
    radius: float,
    window: tuple[int, int, int, int],
    image_wh: tuple[int, int],
    params: DetectConfig,
    hint: Hint | None,
) -> Candidate | None:
    """One opening of ``_cut_tails``: the pieces of the ``opened`` filled blob (a patch at
    ``corner`` of the window), scored; the best that passes, whose
    cut-off parts each reach ``min_reach`` x the radius from its centre."""
    x0, y0 = window[0], window[1]
    px0, py0 = corner
    # What the opening took must be a tail or two (a cord, a leg), not lobes all round.
    removed = cv2.bitwise_and(blob, cv2.bitwise_not(opened))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(removed, connectivity=8)
    big = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= max(6.0, 0.02 * math.pi * radius * radius))
    if n <= 1 or len(big) > 2 or (min_reach and not len(big)):
        return None  # (a wide opening that cut nothing off leaves the blob that failed)
    pieces, _ = cv2.findContours(
        opened, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE, offset=(x0 + px0, y0 + py0)
    )
    best = None
    expected = math.pi * radius * radius
    unscorable = _unscorable_area(radius, params)
    # The piece's own window: the patch, whose sides are the window's where the blob met it.
    sub = (x0 + px0, y0 + py0, blob.shape[1], blob.shape[0])
    for piece in pieces:
        pm = cv2.moments(piece)
        est = pm["m00"] + len(piece) / 2 + 1
        if not expected / (2.0 * params.size_gate) <= est <= 2.0 * params.size_gate * expected:
            continue
        if est > unscorable:
            continue  # cannot pass (_unscorable_area)
        # Fit the rim on the blob's own outline where it bounds this piece: the opening's
        # new edge, where the tail was cut off, is not the load's.
        inside = np.zeros_like(opened)
        cv2.drawContours(inside, [piece], 0, 255, cv2.FILLED, offset=(-x0 - px0, -y0 - py0))
        inside = cv2.dilate(inside, _kernel(3))
        own = contour.reshape(-1, 2)
        on = inside[own[:, 1] - y0 - py0, own[:, 0] - x0 - px0] > 0
        rim = own[on] if int(on.sum()) >= 12 else None
        cand, _ = _score_blob(opened, piece, pm, est, radius, sub, image_wh, params, hint, rim)
        ok = cand is not None and cand.score >= params.min_score
        if ok and cand is not None and (best is None or cand.score > best.score):
            # A tail runs away from the load (a cord, a leg): after a wide opening, what was
            # cut off must reach beyond _TAIL_REACH x the radius from the centre. The lobes
            # of a lumpy patch, which a wide opening also trims into a round core, do not.
            cu, cv = cand.pixel[0] - x0 - px0, cand.pixel[1] - y0 - py0
            for j in big:
                ys, xs = np.nonzero(labels == j + 1)
                reach = float(np.sqrt(((xs - cu) ** 2 + (ys - cv) ** 2).max()))
                if reach < min_reach * radius:
                    ok = False
                    break
            if ok:
                best = cand
    return best


# A blob that passes weakly may be the load merged with a look-alike of its colour, the
# union fitted as one ellipse (found > 1 deg off). While acquiring, such a pass is searched
# for the load's rim as a merged blob is (``_recover_merged``), and a rim that the sphere's
# gates take replaces the union: its score below _SPLIT_SCORE, its fitted ellipse at least
# _SPLIT_SIZE x the expected area, and under _SPLIT_INLIERS of its outline on that ellipse
# (part of the outline follows something else). On the tuning seeds 7-18 (our renderer) the
# 16 unions whose merged search finds the load had score 0.33-0.53, size 1.40-1.78 and
# inliers 0.50-0.78. Loads found alone but larger than expected (near the image's edge,
# through the lens) fit their ellipse with inliers 0.99-1.0: with the score bound at 0.9
# and no inlier bound, two of them (score 0.77-0.79) lost their answer to a rim in their
# outline, and three at 0.68-0.69 had theirs replaced by a rim (right, but a guess where
# no merge is seen).
_SPLIT_SCORE = 0.7
_SPLIT_SIZE = 1.3
_SPLIT_INLIERS = 0.9


def _may_be_merged(cand: Candidate) -> bool:
    """Whether a passing candidate looks like a load merged with a look-alike of its
    colour (the constants above)."""
    f = cand.factors or {}
    return (
        cand.score < _SPLIT_SCORE
        and f.get("size_ratio_raw", 1.0) >= _SPLIT_SIZE
        and f.get("inliers_raw", 1.0) < _SPLIT_INLIERS
    )


def _search(
    image_bgr: np.ndarray,
    mask: np.ndarray,
    params: DetectConfig,
    hint: Hint | None,
    window: tuple[int, int, int, int],
    image_wh: tuple[int, int],
    merged_out: list[Merged] | None = None,
    rejects: list[dict[str, float]] | None = None,
    contours: Sequence[np.ndarray] | None = None,
    lone: bool = False,
) -> tuple[list[Candidate], str]:
    """Steps 5-6 on one (opened) mask covering ``window`` (x, y, w, h) of the image: the
    candidates that pass every gate, and the reason of the best rejected blob when none does.
    While acquiring, a weak pass that looks like the load merged with a look-alike
    (:func:`_may_be_merged`) is replaced by the load's rim in it when one is found.
    Blobs that may hide a merged load are searched when nothing passed, or handed to
    ``merged_out`` (for the caller to search once every window was seen). ``contours``: the
    mask's external contours in image coordinates, when the caller has found them; ``lone``:
    the mask's only blob, without holes (:func:`_score_blob`)."""
    if contours is None:
        contours, _ = cv2.findContours(
            mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE, offset=(window[0], window[1])
        )
    if not contours:
        return [], "nothing"
    max_area = params.max_area_px or math.inf
    max_area = min(max_area, params.max_frame_fraction * image_wh[0] * image_wh[1])
    sized = params.size_gate > 0 and hint is not None
    best_stage = _STAGE["too_small"]
    out: list[Candidate] = []
    merged: list[tuple[np.ndarray, float]] = []
    tracking = hint is not None and hint.predicted_px is not None
    acquiring = _acquiring(params, hint)
    if tracking and hint is not None and hint.predicted_px is not None and len(contours) > 1:
        # Nearest the prediction first; the first blob that passes is the answer.
        pu, pv = hint.predicted_px

        def distance(c: np.ndarray) -> float:
            bx, by, bw, bh = cv2.boundingRect(c)
            return (bx + 0.5 * bw - pu) ** 2 + (by + 0.5 * bh - pv) ** 2

        contours = sorted(contours, key=distance)
    elif acquiring and hint is not None and hint.expected_radius_px and len(contours) > 1:
        expected = hint.expected_radius_px
        contours = sorted(contours, key=lambda c: _box_key(c, expected))
    for c in contours:
        if tracking and out:
            break
        if acquiring and out and _certain(out[-1], image_wh):
            break  # the rest cannot be needed (``_CERTAIN_SCORE``)
        # Cheap gates first, on the outline polygon (most contours are specks or clutter);
        # the pixel moments of the filled blob only for the blobs that pass them.
        pm = cv2.moments(c)
        area = pm["m00"]
        est_area = area + len(c) / 2 + 1  # polygon area + half the boundary ~ pixel count
        if est_area < params.min_area_px:
            continue
        if area > max_area:  # the polygon area is below the pixel count: safe to cut here
            best_stage = max(best_stage, _STAGE["too_big"])
            # The load may hang on the end of something big in its colour (a dark cord
            # widening towards the lens, a shadow): cut it off as a tail.
            if sized and hint is not None and hint.expected_radius_px:
                piece = _cut_tails(mask, c, hint.expected_radius_px, window, image_wh, params, hint)
                if piece is not None:
                    piece = _outline_gate(piece, params, hint)
                if piece is not None and piece.score >= params.min_score:
                    piece = _sphere_gates(piece, image_bgr, params, hint)
                ok = piece is not None and piece.score >= params.min_score
                if ok and piece is not None and piece.area_px <= max_area:
                    out.append(piece)
            continue
        if area > 0:
            u, v = pm["m10"] / area, pm["m01"] / area
        else:
            u, v = float(c[0, 0, 0]), float(c[0, 0, 1])
        radius = None
        if sized and hint is not None:
            radius = hint.radius_at(u, v) if hint.radius_at is not None else hint.expected_radius_px
        if radius and est_area < math.pi * radius * radius / (2.0 * params.size_gate):
            best_stage = max(best_stage, _STAGE["wrong_size"])  # far too small to score
            continue
        off = _off_cord(c, hint)
        cand, factors = _score_blob(
            mask,
            c,
            pm,
            est_area,
            radius,
            window,
            image_wh,
            params,
            hint,
            off,
            lone,
            off is not None,
        )
        weak = cand is None or cand.score < params.min_score
        if weak and radius and est_area > 0.7 * math.pi * radius * radius and _has_lobes(cand):
            cut_cand = _cut_tails(mask, c, radius, window, image_wh, params, hint)
            if cut_cand is not None:
                cand, factors = cut_cand, cut_cand.factors or factors
        if cand is not None and cand.score >= params.min_score:
            cand = _outline_gate(cand, params, hint)
            factors = cand.factors or factors
        if cand is not None and cand.score >= params.min_score:
            cand = _sphere_gates(cand, image_bgr, params, hint)
            factors = cand.factors or factors
        if cand is None or cand.score < params.min_score:
            weakest = weakest_gate(factors)
            stage = "wrong_size" if weakest == "size" else "bad_shape"
            best_stage = max(best_stage, _STAGE[stage])
            if rejects is not None:
                rejects.append(factors)
            if radius and est_area > 0.7 * math.pi * radius * radius and params.merged_fit:
                merged.append((c, radius))
            continue
        if cand.area_px > max_area:
            best_stage = max(best_stage, _STAGE["too_big"])
            continue
        if acquiring and radius and params.merged_fit and _may_be_merged(cand):
            # a weak pass of a union: the load's rim in it, if the sphere's gates take one
            split = _recover_merged(image_bgr, [(c, radius, window, mask)], image_wh, params, hint)
            split = [s for s in split if _inside(s, image_wh)]
            if split:
                cand = split[0]
        out.append(cand)
    if merged_out is not None:
        merged_out += [(c, radius, window, mask) for c, radius in merged]
    elif not any(_inside(c, image_wh) for c in out):
        out = out + _recover_merged(
            image_bgr, [(c, r, window, mask) for c, r in merged], image_wh, params, hint
        )
    return out, MISS_REASONS[best_stage]


# A blob that may hide a merged load: its contour, the expected radius, its window, mask.
Merged = tuple[np.ndarray, float, tuple[int, int, int, int], np.ndarray]


# The sphere gates' factors a rim found in a merged blob must pass (its score is below
# detect.min_score by design, so the factors judge it alone). ``cord_missing`` judges a
# clipped rim, whose shading cannot be: before session 6 it was left out, so a white lid's
# rim with no cord where the ground would show one came through at score 0 (confidence
# 0.79, the cut table's floor): both renderers' two false detections on the held-out seed
# 618223 of session 5 (scenes 369 and 803).
_MERGED_RIM_FACTORS = (
    "shading",
    "sphere",
    "cord_missing",
    "cord_absent",
    "cord_across",
    "in_image",
)


def _recover_merged(
    image_bgr: np.ndarray,
    merged: list[Merged],
    image_wh: tuple[int, int],
    params: DetectConfig,
    hint: Hint | None,
) -> list[Candidate]:
    """Too big or not round: perhaps the load merged with a dark patch or shadow. Only
    looked for when no blob in the frame passed (it costs more than the gates): the rim in
    the blob's outline (:func:`_circle_by_outline`), else in the image's edges
    (:func:`_circle_by_edges`, for a load whose blob has swallowed its rim)."""
    out: list[Candidate] = []
    limit = params.max_ellipse_residual_px or math.inf
    tracking = hint is not None and hint.predicted_px is not None
    # The rim in the outline (half a circle) and a slit-tolerant edge rim only where the
    # shading can tell a sphere from a flat patch's lobe.
    judged = _shading_known(params, hint)
    min_fill = _EDGE_MIN_FILL if judged else _EDGE_MIN_FILL_UNJUDGED
    for contour, radius, window, mask in merged:
        rim = _circle_by_outline(mask, contour, radius, window, image_wh) if judged else None
        cand = None
        if rim is not None and hint is not None and hint.outline_at is not None:
            # the rim fitted with the sphere's own shape there when that follows it closer
            # than the circle (the blob's outline may also follow the patch's)
            shaped = _sphere_rim(rim[4], hint.outline_at(*rim[0]))
            if shaped is not None and shaped[1] < rim[2]:
                rim = (shaped[0], rim[1], shaped[1], rim[3], rim[4])
        if rim is not None and rim[2] <= limit:
            (mu, mv), _rad, residual, _arc, _pts = rim
            cand = _merged_rim((mu, mv), residual, radius, image_bgr, params, hint)
        if cand is None:
            # no rim in the outline, or one the sphere's gates reject (a circle that follows
            # the patch's outline where the load lies inside it, swallowed, and its own rim
            # shows only in the image's edges)
            bx, by, bw, bh = cv2.boundingRect(contour)
            found = _circle_by_edges(image_bgr, (bx, by, bw, bh), radius, window)
            if found is None or found[1] > limit:
                continue
            (mu, mv), residual = found
            if _filled_share(mask, (mu - window[0], mv - window[1]), 0.8 * radius) < min_fill:
                continue  # the load is dark all over: its disc lies inside the blob
            cand = _merged_rim((mu, mv), residual, radius, image_bgr, params, hint)
        if cand is None:
            continue
        out.append(cand)
        if tracking:
            break
    return out


def _merged_rim(
    centre: tuple[float, float],
    residual: float,
    radius: float,
    image_bgr: np.ndarray,
    params: DetectConfig,
    hint: Hint | None,
) -> Candidate | None:
    """A rim found in a merged blob (:func:`_recover_merged`) as a candidate, after the
    sphere's gates (strict), or None when they take it for a flat patch's lobe."""
    score = 0.25 / (1.0 + min(residual, 10.0))  # below any isolated round blob
    cand = Candidate(centre, math.pi * radius * radius, 0.0, 0.0, score, 1.0, residual, True)
    cand = _sphere_gates(cand, image_bgr, params, hint, strict=True)
    f = cand.factors or {}
    if min(f.get(k, 1.0) for k in _MERGED_RIM_FACTORS) < 0.5:
        return None  # a flat patch's lobe, not a sphere
    return cand


# While acquiring (a size expected, no prediction) the windows and blobs are searched most
# textbook first (``_textbook_key``) and the search stops at the first candidate that is
# certain: uncut, centred in the image, its score after every gate at least _CERTAIN_SCORE.
# The rest of the frame's blobs (a dark patch of the load's size costs 0.5-4 ms: the robust
# fit, the tail cut, the merged rim) could change the answer only by scoring higher still.
# On the tuning seeds 7-18 (our renderer, 300 variation scenes each, Tracker acquiring) no
# answer changed at 0.88; at 0.85 one did (a white look-alike at 0.870 met before the load,
# merged with its legs, at 0.895). Textbook loads score 0.89-0.92.
_CERTAIN_SCORE = 0.88


def _acquiring(params: DetectConfig, hint: Hint | None) -> bool:
    """Whether a search looks for the load by its expected size without a prediction."""
    return (
        hint is not None
        and hint.predicted_px is None
        and bool(hint.expected_radius_px)
        and params.size_gate > 0
    )


def _textbook_key(width: float, height: float, radius: float) -> float:
    """How far a blob's bounding box (``width`` x ``height`` px) is from the box of a disc of
    the expected ``radius`` (0): |ln| of the box's inscribed ellipse's area over the disc's
    plus |ln| of its aspect. Orders the acquiring search (cheap: the box alone)."""
    if width <= 0 or height <= 0:
        return math.inf
    return abs(math.log(width * height / (4.0 * radius * radius))) + abs(math.log(width / height))


def _box_key(contour: np.ndarray, radius: float) -> float:
    """:func:`_textbook_key` of a contour's bounding box."""
    _x, _y, w, h = cv2.boundingRect(contour)
    return _textbook_key(w, h, radius)


def _certain(cand: Candidate, image_wh: tuple[int, int]) -> bool:
    """Whether an acquiring search can stop at ``cand`` (``_CERTAIN_SCORE``)."""
    return not cand.cut and cand.score >= _CERTAIN_SCORE and _inside(cand, image_wh)


def _inside(cand: Candidate, image_wh: tuple[int, int]) -> bool:
    """Whether a candidate's centre is in the image (a blob cut by the image edge may fit a
    centre outside it: the geometry cannot use that, and it says so)."""
    u, v = cand.pixel
    return 0.0 <= u <= image_wh[0] - 1 and 0.0 <= v <= image_wh[1] - 1


def _choose(cands: list[Candidate], image_wh: tuple[int, int]) -> Candidate:
    """The highest score (its distance factor already favours the prediction), among the
    candidates centred in the image when there are any: a patch cut by the image edge whose
    fitted centre is outside must not hide a load in view (the merged rim search runs
    when no candidate is in the image)."""
    pool = [c for c in cands if _inside(c, image_wh)] or cands
    return max(pool, key=lambda c: c.score)


def roi_window(
    hint: Hint, params: DetectConfig, width: int, height: int
) -> tuple[int, int, int, int] | None:
    """The tracking window (x, y, w, h) around the prediction, clipped to the image; None
    when the hint cannot give one or the window would cover most of the frame."""
    if not params.roi or hint.predicted_px is None or not hint.expected_radius_px:
        return None
    pu, pv = hint.predicted_px
    if not (math.isfinite(pu) and math.isfinite(pv)):
        return None
    half = 0.5 * params.roi_scale * 2.0 * hint.expected_radius_px
    x0 = max(0, math.floor(pu - half))
    y0 = max(0, math.floor(pv - half))
    x1 = min(width, math.ceil(pu + half) + 1)
    y1 = min(height, math.ceil(pv + half) + 1)
    if x1 - x0 < 8 or y1 - y0 < 8:
        return None
    if (x1 - x0) * (y1 - y0) > 0.6 * width * height:
        return None
    return x0, y0, x1 - x0, y1 - y0


# The tight tracking window (:func:`tight_window`): half its side is _TIGHT_RADII x the
# expected radius plus _TIGHT_PAD_PX (the blob's box, the ellipse box its measures read,
# 2 px beyond, and the ring of background around it). On the recordings the tracker's
# prediction was within 0.14 R of the load found at the 95th percentile (hard_light, with
# its exposure jumps: 1.04 R) and the blob's radius 0.54-1.01 R; a tight window that misses
# costs its search on top of the ROI window's. Tracking the recordings, the tight window
# answered 513 of 738 calls at 1.3 R + 5 px (session 5's), 514 at 1.1 R + 4 px and 1.1 R + 3,
# 508 at 1.05 R + 4 and 426 at 1.0 R + 4; its threshold and opening cost by the pixel. Only
# when it has under _TIGHT_MAX_SHARE of the ROI window's pixels is it worth trying.
_TIGHT_RADII, _TIGHT_PAD_PX = 1.1, 4
_TIGHT_MAX_SHARE = 0.6


def tight_window(hint: Hint, window: tuple[int, int, int, int]) -> tuple[int, int, int, int] | None:
    """The tight tracking window (x, y, w, h) around the prediction, inside the ROI
    ``window``; None when it would not be much smaller."""
    if hint.predicted_px is None or not hint.expected_radius_px:
        return None
    pu, pv = hint.predicted_px
    half = _TIGHT_RADII * hint.expected_radius_px + _TIGHT_PAD_PX
    wx, wy, ww, wh = window
    x0, y0 = max(wx, math.floor(pu - half)), max(wy, math.floor(pv - half))
    x1, y1 = min(wx + ww, math.ceil(pu + half) + 1), min(wy + wh, math.ceil(pv + half) + 1)
    if x1 - x0 < 8 or y1 - y0 < 8 or (x1 - x0) * (y1 - y0) > _TIGHT_MAX_SHARE * ww * wh:
        return None
    return x0, y0, x1 - x0, y1 - y0


# erase_cord clears the cord down to this far (px) inside the rim of Hint.cord_disc (the
# prediction while tracking), so that it leaves no bump beyond the load's rim for the
# tracker's prediction error (under 0.5 px on a pendulum at 30 fps) and the rim's blur; the
# notch it leaves there is not fitted (:func:`_off_cord`).
_CORD_NOTCH_PX = 2.0
# An outline point within this much (px) of the cord's image is the cord's, not the rim's.
_CORD_EDGE_PX = 1.5


def _cord_box_apart(cord: np.ndarray, box: tuple[int, int, int, int]) -> bool:
    """Whether the cord's image (``Hint.cord_image``) lies clear of ``box`` (x, y, w, h)."""
    x0, y0, w, h = box
    pad = 0.5 * float(cord[:, 2].max()) + _CORD_EDGE_PX + 1.0
    u, v = cord[:, 0], cord[:, 1]
    return bool(
        u.max() + pad < x0 or u.min() - pad > x0 + w or v.max() + pad < y0 or v.min() - pad > y0 + h
    )


def erase_cord(mask: np.ndarray, origin: tuple[int, int], hint: Hint) -> bool:
    """Clear, in ``mask`` (a window whose top-left pixel is ``origin``), the cord's image
    (``Hint.cord_image``, 1 px wider each side, with a round end where it stops) beyond a
    disc just inside the rim of ``Hint.cord_disc``. The cord hangs in front of everything,
    so whatever its pixels are there, they are not the load's rim: a cord of the load's
    colour would join its blob and pull the centre (a camera just above the attachment sees
    the cord's near end, a few centimetres from the lens, as wide as the load beside it).
    Inside the disc the mask is left alone (the cord hides the load like any occluder); the
    notch it leaves in the rim is not fitted (:func:`_off_cord`), and a rim kept whole at
    the prediction would keep the bias of the frame before. Returns whether the cord's image
    reaches the window (then it was cleared)."""
    cord, disc = hint.cord_image, hint.cord_disc
    h, w = mask.shape[:2]
    if cord is None or len(cord) < 2 or disc is None or not disc[2] > 0:
        return False
    centre, radius = (disc[0], disc[1]), disc[2]
    if _cord_box_apart(cord, (origin[0], origin[1], w, h)):
        return False
    xy = cord[:, :2] - np.asarray(origin, float)
    step = np.diff(xy, axis=0)
    step = np.vstack([step, step[-1:]])  # the direction at each point (the last: its segment's)
    length = np.hypot(step[:, 0], step[:, 1])
    if not np.all(length > 1e-6):
        return False
    normal = np.column_stack([-step[:, 1], step[:, 0]]) / length[:, None]
    half = (0.5 * cord[:, 2] + 1.0)[:, None]
    strip = np.vstack([xy + half * normal, (xy - half * normal)[::-1]])
    drawn = np.zeros((h, w), np.uint8)
    cv2.fillPoly(drawn, [np.round(strip * 16).astype(np.int32)], 255, cv2.LINE_8, 4)
    end = (round(xy[-1, 0] * 16), round(xy[-1, 1] * 16))
    cv2.circle(drawn, end, round(float(half[-1, 0]) * 16), 255, -1, cv2.LINE_8, 4)
    if radius > _CORD_NOTCH_PX:
        keep = (round((centre[0] - origin[0]) * 16), round((centre[1] - origin[1]) * 16))
        cv2.circle(drawn, keep, round((radius - _CORD_NOTCH_PX) * 16), 0, -1, cv2.LINE_8, 4)
    cv2.subtract(mask, drawn, dst=mask)
    return True


def _off_cord(contour: np.ndarray, hint: Hint | None) -> np.ndarray | None:
    """The outline points of ``contour`` off the cord's image (``Hint.cord_image``, with
    ``_CORD_EDGE_PX`` to spare), for the rim fit; None when the cord is not known or touches
    none of them (then the whole outline is fitted)."""
    if hint is None or hint.cord_image is None or len(hint.cord_image) < 2:
        return None
    cord = hint.cord_image
    pts = contour.reshape(-1, 2)
    x, y = int(pts[:, 0].min()), int(pts[:, 1].min())
    box = (x, y, int(pts[:, 0].max()) - x + 1, int(pts[:, 1].max()) - y + 1)
    if _cord_box_apart(cord, box):
        return None
    q = pts.astype(np.float64)
    on = np.zeros(len(q), bool)
    for (u0, v0, w0), (u1, v1, w1) in itertools.pairwise(cord):
        du, dv = u1 - u0, v1 - v0
        length2 = du * du + dv * dv
        if length2 < 1e-12:
            continue
        t = np.clip(((q[:, 0] - u0) * du + (q[:, 1] - v0) * dv) / length2, 0.0, 1.0)
        # the distance to the cord's axis against its half-width there, the round end alike
        dist = np.hypot(q[:, 0] - (u0 + t * du), q[:, 1] - (v0 + t * dv))
        on |= dist < 0.5 * (w0 + t * (w1 - w0)) + 1.0 + _CORD_EDGE_PX
    if not on.any():
        return None
    return pts[~on]


def _opening_reach(params: DetectConfig) -> int:
    """How far (px) a pixel of the opened mask looks into the thresholded one."""
    return (params.kernel_px // 2) * (params.erode_iterations + params.dilate_iterations)


_TIGHT_CLEAR_PX = 3


def _tight_clear(params: DetectConfig, erased: bool = False) -> int:
    """How far (px) a blob of the tight window's own opening must stay from its sides (not
    the image's) to be the ROI window's blob (:func:`_tight_search`). OpenCV's erosion takes
    the pixels beyond a side as set and its dilation as clear, so the two openings differ
    only within the opening's reach of a side (:func:`_opening_reach`): a blob beyond it is
    the same in both, pixel for pixel, whatever else is cleared (``erased``: the cord,
    :func:`erase_cord`). Without that, a little less will do: an eroded pixel within the
    erosion's reach of a side may be set here and not in the ROI window, and its dilation
    then sets that pixel itself, joined to the rest; an opened pixel of the ROI window
    missing here lies within the dilation's reach, and the ROI window's blob through it
    also has a pixel at exactly that reach. So a blob farther than both reaches from every
    side is the ROI window's."""
    if erased:
        return max(_TIGHT_CLEAR_PX, _opening_reach(params))
    k = params.kernel_px // 2
    return max(_TIGHT_CLEAR_PX, k * max(params.erode_iterations, params.dilate_iterations) + 1)


def _tight_search(
    image_bgr: np.ndarray,
    params: DetectConfig,
    hint: Hint,
    window: tuple[int, int, int, int],
    image_wh: tuple[int, int],
) -> Candidate | None:
    """The textbook tracking view for a fraction of the ROI window's pixels: the load alone
    in a window hugging its predicted blob (:func:`tight_window`), thresholded and opened on
    its own pixels (and the cord erased, :func:`erase_cord`). A lone blob clear of its sides
    (:func:`_tight_clear`: beyond where the window's border can change its opening), whose
    measures read only pixels inside it, is the blob the ROI window's search meets, pixel
    for pixel, scored alike. Another blob of the ROI window would lie wholly outside the
    tight one, and could only be ranked before it (nearer the prediction by its box's
    centre) by surrounding it, far too big to pass. Returns that candidate, or None when any
    of this does not hold (then the ROI window is searched as before)."""
    tight = tight_window(hint, window)
    if tight is None:
        return None
    tx, ty, tw, th = tight
    mask = open_mask(threshold(image_bgr[ty : ty + th, tx : tx + tw], params), params)
    erased = erase_cord(mask, (tx, ty), hint)
    # two levels: the blobs' outlines and their holes' (a hole-free lone blob is its own
    # filled region: :func:`_score_blob` reads it from the mask instead of drawing it)
    found, levels = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE, offset=(tx, ty))
    lone = len(found) == 1
    if lone:
        contours = found
    else:  # the outlines without a parent (holes have one)
        outer = levels[0][:, 3] < 0 if len(found) else ()
        contours = [c for c, top in zip(found, outer) if top]
    if len(contours) != 1:
        return None
    # clear of the tight window's sides that are not the image's: the ring of background
    # around the blob, the tail cut's patch (2 px beyond its box) and the opening's reach
    bx, by, bw, bh = cv2.boundingRect(contours[0])
    clear = _tight_clear(params, erased)
    lo_x, lo_y = tx + (clear if tx > 0 else 0), ty + (clear if ty > 0 else 0)
    hi_x = tx + tw - (clear if tx + tw < image_wh[0] else 0)
    hi_y = ty + th - (clear if ty + th < image_wh[1] else 0)
    if bx < lo_x or by < lo_y or bx + bw > hi_x or by + bh > hi_y:
        return None
    merged: list[Merged] = []  # a merged load's rim search reads beyond the blob: not here
    cands, _ = _search(image_bgr, mask, params, hint, tight, image_wh, merged, None, contours, lone)
    if len(cands) != 1 or cands[0].extent is None or not _inside(cands[0], image_wh):
        return None
    ex0, ey0, ex1, ey1 = cands[0].extent
    ex0, ey0 = max(ex0, 0), max(ey0, 0)
    ex1, ey1 = min(ex1, image_wh[0]), min(ey1, image_wh[1])
    if ex0 < tx or ey0 < ty or ex1 > tx + tw or ey1 > ty + th:
        return None
    return cands[0]


_FIRST_OF_3 = np.ones((1, 3), np.uint8)  # with anchor (0, 0): a byte and the next two


def half_mask(image_bgr: np.ndarray, params: DetectConfig) -> np.ndarray:
    """The HSV mask of the half-size copy that ``cv2.resize`` with ``INTER_NEAREST`` makes
    (pixel (2x, 2y) of an even-sized image at (x, y)). With a V bound alone
    (:func:`_value_bound`) and even sides it is made without the copy, which costs more
    than the mask (a 3-channel resize and a 3-channel ``inRange``): ``inRange`` on the
    bytes of every second row as one channel (fast), an erosion by three bytes that ANDs
    each pixel's B, G and R, then every sixth byte (each even pixel's B) by a 1-channel
    nearest resize. The same mask (tests/test_detect_cases.py); 640x480, between baseline
    calls as in ``bench vision``: ~135 against ~195 µs."""
    height, width = image_bgr.shape[:2]
    v = _value_bound(params)
    if v is None or width % 2 or height % 2:
        small = cv2.resize(image_bgr, (width // 2, height // 2), interpolation=cv2.INTER_NEAREST)
        return threshold(small, params)
    rows = image_bgr[::2].reshape(height // 2, 3 * width)
    per_byte = cv2.inRange(rows, 0, v)
    # in place: a second buffer of this size costs its page faults (more than the erosion)
    cv2.erode(per_byte, _FIRST_OF_3, dst=per_byte, anchor=(0, 0))
    return cv2.resize(per_byte, (width // 2, height // 2), interpolation=cv2.INTER_NEAREST)


def coarse_boxes(
    image_bgr: np.ndarray, params: DetectConfig
) -> list[tuple[int, int, int, int]] | None:
    """Where the full-resolution search needs to look: boxes (x, y, w, h) around every blob
    of the HSV mask of a half-size copy, widened by a margin that covers the sampling and
    the opening. None when they would cover most of the frame (then search it all)."""
    windows = coarse_windows(image_bgr, params)
    return None if windows is None else [box for box, _sizes in windows]


# A coarse window: its box (x, y, w, h) and the full-size (w, h) of the half-size blobs in it.
CoarseWindow = tuple[tuple[int, int, int, int], list[tuple[int, int]]]


def coarse_windows(image_bgr: np.ndarray, params: DetectConfig) -> list[CoarseWindow] | None:
    """:func:`coarse_boxes` with the full-size width and height of the blobs each box holds
    (for the acquiring search's order, :func:`_textbook_key`)."""
    height, width = image_bgr.shape[:2]
    if width < 64 or height < 64:
        return None
    contours, _ = cv2.findContours(
        half_mask(image_bgr, params), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
    )
    # A blob that survives the full-size opening is at least kernel_px wide; half-size
    # sampling keeps a quarter of its pixels and shifts its edges by at most 2 px.
    reach = 2 * params.kernel_px * max(params.erode_iterations, params.dilate_iterations, 1)
    margin = 4 + reach
    min_cells = max(1.0, 0.15 * params.min_area_px)
    boxes: list[list[int]] = []
    sizes: list[list[tuple[int, int]]] = []
    total = 0
    for c in contours:
        x, y, w, h = cv2.boundingRect(c)
        if w * h < min_cells:
            continue
        box = [max(2 * x - margin, 0), max(2 * y - margin, 0)]
        box += [min(2 * (x + w) + margin, width), min(2 * (y + h) + margin, height)]
        boxes.append(box)
        sizes.append([(2 * w, 2 * h)])
        total += (box[2] - box[0]) * (box[3] - box[1])
        if total > 0.5 * width * height:
            return None
    merged = True
    while merged and len(boxes) > 1:  # overlapping windows would see one blob twice
        merged = False
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                a, b = boxes[i], boxes[j]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    boxes[i] = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])]
                    sizes[i] += sizes[j]
                    del boxes[j], sizes[j]
                    merged = True
                    break
            if merged:
                break
    return [((b[0], b[1], b[2] - b[0], b[3] - b[1]), n) for b, n in zip(boxes, sizes)]


def _search_boxes(
    image_bgr: np.ndarray,
    params: DetectConfig,
    hint: Hint | None,
    windows: list[CoarseWindow],
    rejects: list[dict[str, float]] | None = None,
) -> tuple[list[Candidate], str]:
    height, width = image_bgr.shape[:2]
    cands: list[Candidate] = []
    merged: list[Merged] = []
    stage = _STAGE["nothing"]
    acquiring = _acquiring(params, hint)
    if acquiring and hint is not None and hint.expected_radius_px:
        # the window of the most textbook blob first, so that it can stop early
        # (``_CERTAIN_SCORE``); thresholded only when searched
        r = hint.expected_radius_px
        windows = sorted(windows, key=lambda wnd: min(_textbook_key(w, h, r) for w, h in wnd[1]))
    for (x, y, w, h), _sizes in windows:
        if acquiring and any(_certain(c, (width, height)) for c in cands):
            break
        sub = open_mask(threshold(image_bgr[y : y + h, x : x + w], params), params)
        if hint is not None:
            erase_cord(sub, (x, y), hint)
        found, reason = _search(
            image_bgr, sub, params, hint, (x, y, w, h), (width, height), merged, rejects
        )
        cands += found
        stage = max(stage, _STAGE[reason])
    if not any(_inside(c, (width, height)) for c in cands):
        cands = cands + _recover_merged(image_bgr, merged, (width, height), params, hint)
    return cands, MISS_REASONS[stage]


def detect(
    image_bgr: np.ndarray,
    params: DetectConfig,
    hint: Hint | None = None,
    *,
    return_mask: bool = False,
) -> DetectResult:
    """Find the load in one BGR frame; never raises on bad input (reason ``bad_image``)."""
    bad = _bad_image_reason(image_bgr)
    if bad is not None:
        return DetectResult(False, None, 0.0, "bad_image", detail=bad)
    params = exposure_floor(image_bgr, params)
    height, width = image_bgr.shape[:2]
    roi_reason = None
    rejects: list[dict[str, float]] = []
    if hint is not None and not return_mask:
        window = roi_window(hint, params, width, height)
        if window is not None:
            first = _tight_search(image_bgr, params, hint, window, (width, height))
            if first is not None:  # the lone candidate, centred in the image
                return DetectResult(
                    True,
                    first.pixel,
                    first.area_px,
                    "ok",
                    window,
                    1,
                    confidence=calibrated(first.score, first.cut),
                    score=first.score,
                    cut=first.cut,
                )
            x, y, w, h = window
            sub = open_mask(threshold(image_bgr[y : y + h, x : x + w], params), params)
            erase_cord(sub, (x, y), hint)
            cands, roi_reason = _search(
                image_bgr, sub, params, hint, window, (width, height), rejects=rejects
            )
            if cands:
                best = _choose(cands, (width, height))
                return DetectResult(
                    True,
                    best.pixel,
                    best.area_px,
                    "ok",
                    window,
                    len(cands),
                    confidence=calibrated(best.score, best.cut),
                    score=best.score,
                    cut=best.cut,
                )
            if not hint.fallback:
                return DetectResult(
                    False, None, 0.0, "lost_in_roi", window, 0, best_reject=_best(rejects)
                )
    windows = None if return_mask or not params.coarse else coarse_windows(image_bgr, params)
    keep = None
    if windows is not None:
        cands, reason = _search_boxes(image_bgr, params, hint, windows, rejects)
    else:
        mask = open_mask(threshold(image_bgr, params), params)
        if hint is not None:
            erase_cord(mask, (0, 0), hint)
        cands, reason = _search(
            image_bgr, mask, params, hint, (0, 0, width, height), (width, height), rejects=rejects
        )
        keep = mask if return_mask else None
    fell_back = roi_reason is not None
    if not cands:
        return DetectResult(
            False, None, 0.0, reason, None, 0, fell_back, keep, best_reject=_best(rejects)
        )
    best = _choose(cands, (width, height))
    return DetectResult(
        True,
        best.pixel,
        best.area_px,
        "ok",
        None,
        len(cands),
        fell_back,
        keep,
        confidence=calibrated(best.score, best.cut),
        score=best.score,
        cut=best.cut,
    )


def _best(rejects: list[dict[str, float]]) -> dict[str, float] | None:
    """The rejected blob that came closest (highest score)."""
    return max(rejects, key=lambda f: f.get("score", 0.0)) if rejects else None


def detect_baseline(image_bgr: np.ndarray, params: DetectConfig) -> tuple[float, float] | None:
    """The plain one-pass six steps (full frame, no gates but the minimum area, no ROI):
    the benchmark's baseline. Returns the centroid of the largest blob, or None."""
    hsv = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV)
    lo, hi = params.hsv_lo, params.hsv_hi
    if lo[0] <= hi[0]:
        mask = cv2.inRange(hsv, np.array(lo, np.uint8), np.array(hi, np.uint8))
    else:
        a = cv2.inRange(
            hsv, np.array([lo[0], lo[1], lo[2]], np.uint8), np.array([179, hi[1], hi[2]], np.uint8)
        )
        b = cv2.inRange(hsv, np.array([0, lo[1], lo[2]], np.uint8), np.array(hi, np.uint8))
        mask = cv2.bitwise_or(a, b)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (params.kernel_px, params.kernel_px))
    mask = cv2.erode(mask, kernel, iterations=params.erode_iterations)
    mask = cv2.dilate(mask, kernel, iterations=params.dilate_iterations)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    best, best_area = None, 0.0
    for c in contours:
        area = cv2.contourArea(c)
        if area > best_area:
            best, best_area = c, area
    if best is None or best_area < params.min_area_px:
        return None
    m = cv2.moments(best)
    if m["m00"] == 0:
        return None
    return m["m10"] / m["m00"], m["m01"] / m["m00"]
