"""The V bound that follows the frame's exposure: a light load's floor
(``detect.v_floor_contrast``), a dark load's ceiling (``detect.v_ceiling_contrast``).

Auto-exposure or a cloud scales the ground and the load alike: a white load whose shaded
side is above a V floor of 120 at exposure 1 falls to ~80 at exposure 0.6, while the ground
it hangs over falls from ~65 to ~40. The contrast between them stays, so the floor is lowered
to ``v_floor_contrast`` x the frame's median V (the ground: the load covers a few % of the
frame) when that is below the configured floor; it is never raised, so a bright frame keeps
the configured bounds. Mirrored for a dark load: a fixed ceiling (V <= 70) takes in the
dark squares of a checkered ground at exposure 0.6, which join the load; its ceiling is
lowered to ``v_ceiling_contrast`` x the median. A pure function of the frame and the config.
"""

from __future__ import annotations

import dataclasses
import functools

import cv2
import numpy as np

from loadcam.config import DetectConfig

# One pixel in 16 x 16 (1200 of a 640x480 frame): the median is the full frame's within a
# grey level or two on the tuning seeds' grounds, at ~15 us (the full frame's: ~4 ms).
_MEDIAN_STEP = 16
# The last lowered config, by the configured one's identity and the lowered floor: a tracker
# passes the same config every frame, and the floor moves only with the exposure.
_LAST: list[tuple[DetectConfig, int, DetectConfig]] = []


def _sample(image_bgr: np.ndarray) -> np.ndarray:
    """The pixels whose V the median is taken of (one in ``_MEDIAN_STEP`` x ``_MEDIAN_STEP``)."""
    h, w = image_bgr.shape[:2]
    size = (max(w // _MEDIAN_STEP, 1), max(h // _MEDIAN_STEP, 1))
    return cv2.resize(image_bgr, size, interpolation=cv2.INTER_NEAREST)


def _median_v(sample: np.ndarray) -> float:
    b, g, r = cv2.split(sample)
    v = cv2.max(cv2.max(b, g), r).ravel()
    half = v.size // 2
    return float(np.partition(v, half)[half])


def frame_median_v(image_bgr: np.ndarray) -> float:
    """The median V (max of B, G, R) of a sample of the frame's pixels."""
    return _median_v(_sample(image_bgr))


@functools.lru_cache(maxsize=64)
def _least_keeping(contrast: float, bound: int) -> int:
    """The smallest median V (0-256) for which the lowered bound is not below ``bound``:
    at or above it the configured bound stands (256: it never does)."""
    return next((m for m in range(256) if max(int(contrast * m), 1) >= bound), 256)


def _median_at_least(sample: np.ndarray, m: int) -> bool:
    """Whether the median V of ``sample`` (as :func:`_median_v` takes it) is >= m, told
    without the median: it is unless more than half the pixels have V < m (every
    channel <= m - 1)."""
    if m <= 0:
        return True
    if m > 255:
        return False
    below = cv2.countNonZero(cv2.inRange(sample, (0, 0, 0), (m - 1, m - 1, m - 1)))
    return below <= (sample.shape[0] * sample.shape[1]) // 2


def _green_at_least(image_bgr: np.ndarray, m: int) -> bool:
    """True when the sample's median V is surely >= m (:func:`_median_at_least`), told
    from one channel of its pixels read in place (no sample made): a pixel with V < m has
    every channel < m, so when at most half the sampled pixels have G < m, at most half
    have V < m. False when that does not settle it (then the sample decides) or when the
    sample is not every ``_MEDIAN_STEP``-th pixel (sides not multiples of it: the nearest
    resize then picks others). A frame of bench vision, 640x480: ~15k instructions against
    the sample's and count's ~80k."""
    h, w = image_bgr.shape[:2]
    if h % _MEDIAN_STEP or w % _MEDIAN_STEP:
        return False
    green = image_bgr[::_MEDIAN_STEP, ::_MEDIAN_STEP, 1]
    return int(np.count_nonzero(green < m)) <= (green.shape[0] * green.shape[1]) // 2


def exposure_floor(image_bgr: np.ndarray, params: DetectConfig) -> DetectConfig:
    """``params`` with the V bound that the exposure moves lowered with the frame's median V:
    a light load's floor (``hsv_lo`` V > 0) to ``v_floor_contrast`` x the median, a dark
    load's ceiling (floor 0) to ``v_ceiling_contrast`` x the median, each only when that is
    below the configured bound; unchanged with the rule off."""
    floor, ceiling = params.hsv_lo[2], params.hsv_hi[2]
    contrast = params.v_floor_contrast if floor > 0 else params.v_ceiling_contrast
    if contrast <= 0:
        return params
    bound = floor if floor > 0 else ceiling
    least = _least_keeping(contrast, bound)
    # most frames keep the configured bound: told by one channel read in place, else by
    # one count over the sample (a 640x480 frame of bench vision, one core: ~10 us with the
    # count, ~17 us with the median)
    if 0 < least <= 255 and _green_at_least(image_bgr, least):
        return params
    sample = _sample(image_bgr)
    if _median_at_least(sample, least):
        return params
    lowered = max(int(contrast * _median_v(sample)), 1)
    if lowered >= bound:
        return params
    if _LAST and _LAST[0][0] is params and _LAST[0][1] == lowered:
        return _LAST[0][2]
    if floor > 0:
        out = dataclasses.replace(params, hsv_lo=[params.hsv_lo[0], params.hsv_lo[1], lowered])
    else:
        out = dataclasses.replace(params, hsv_hi=[params.hsv_hi[0], params.hsv_hi[1], lowered])
    _LAST[:] = [(params, lowered, out)]
    return out
