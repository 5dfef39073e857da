"""``detect.adaptive``: the V window re-centred from the load's own pixels in confirmed
detections (auto-exposure, clouds), as pure functions the tracker calls between frames.

After a confident detection, the pixels within 0.7 x the load's radius that lie inside the
configured bounds widened by ``ADAPT_MARGIN_V`` (so a specular highlight or the cord across
the load do not count) give the load's V range now (2nd-98th percentile); the window is an
exponential average of that range widened by ``ADAPT_MARGIN_V`` on both sides, and it never
leaves the configured bounds by more than ``ADAPT_REACH_V``. Hue and saturation stay as
configured. Off by default (``detect.adaptive``) until the benchmark shows it helps.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np

from loadcam.config import DetectConfig

ADAPT_MARGIN_V = 25  # grey levels around the load's measured V range
ADAPT_REACH_V = 40  # how far the window may move beyond the configured bounds
ADAPT_RATE = 0.3  # weight of the newest frame in the average
ADAPT_MIN_CONFIDENCE = 0.6  # only detections with a raw score this high teach the window


@dataclass(frozen=True)
class VWindow:
    """The load's V range as the tracker has seen it lately (averaged)."""

    v_lo: float
    v_hi: float


def learn(
    window: VWindow | None,
    image_bgr: np.ndarray,
    pixel: tuple[float, float],
    radius_px: float,
    params: DetectConfig,
) -> VWindow | None:
    """The window after a confident detection at ``pixel`` (load radius ``radius_px``)."""
    h, w = image_bgr.shape[:2]
    r = max(2, round(0.7 * radius_px))
    u, v = round(pixel[0]), round(pixel[1])
    x0, y0, x1, y1 = max(u - r, 0), max(v - r, 0), min(u + r + 1, w), min(v + r + 1, h)
    if x1 - x0 < 3 or y1 - y0 < 3:
        return window
    hsv = cv2.cvtColor(image_bgr[y0:y1, x0:x1], cv2.COLOR_BGR2HSV)
    yy, xx = np.mgrid[y0:y1, x0:x1]
    disc = (xx - pixel[0]) ** 2 + (yy - pixel[1]) ** 2 <= r * r
    vals = hsv[..., 2][disc].astype(np.float64)
    lo = params.hsv_lo[2] - ADAPT_MARGIN_V
    hi = params.hsv_hi[2] + ADAPT_MARGIN_V
    vals = vals[(vals >= lo) & (vals <= hi)]
    if len(vals) < 0.3 * math.pi * r * r:
        return window
    p_lo, p_hi = float(np.percentile(vals, 2)), float(np.percentile(vals, 98))
    if window is None:
        return VWindow(p_lo, p_hi)
    a = ADAPT_RATE
    return VWindow((1 - a) * window.v_lo + a * p_lo, (1 - a) * window.v_hi + a * p_hi)


def adapted(params: DetectConfig, window: VWindow | None) -> DetectConfig:
    """``params`` with its V bounds from the window (within ADAPT_REACH_V of the configured)."""
    if window is None:
        return params
    cfg_lo, cfg_hi = params.hsv_lo[2], params.hsv_hi[2]
    v_lo = round(window.v_lo - ADAPT_MARGIN_V)
    v_hi = round(window.v_hi + ADAPT_MARGIN_V)
    v_lo = int(min(max(v_lo, cfg_lo - ADAPT_REACH_V, 0), cfg_lo + ADAPT_REACH_V, 255))
    v_hi = int(max(min(v_hi, cfg_hi + ADAPT_REACH_V, 255), cfg_hi - ADAPT_REACH_V, 0))
    if cfg_lo == 0:
        v_lo = 0  # a black load: no lower bound to move
    if v_hi <= v_lo:
        return params
    lo = [params.hsv_lo[0], params.hsv_lo[1], v_lo]
    hi = [params.hsv_hi[0], params.hsv_hi[1], v_hi]
    return dataclasses.replace(params, hsv_lo=lo, hsv_hi=hi)
