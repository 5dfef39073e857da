"""The V floor of a light load that follows the frame's exposure (``detect.v_floor_contrast``).

Auto-exposure or a cloud scales the ground and the load alike: a white load whose shaded
side is above a V floor of 120 at exposure 1 falls to ~80 at exposure 0.6, while the ground
it hangs over falls from ~65 to ~40. The contrast between them stays, so the floor is lowered
to ``v_floor_contrast`` x the frame's median V (the ground: the load covers a few % of the
frame) when that is below the configured floor; it is never raised, so a bright frame keeps
the configured bounds. A pure function of the frame and the config.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from loadcam.config import DetectConfig

# One pixel in 16 x 16 (1200 of a 640x480 frame): the median is the full frame's within a
# grey level or two on the tuning seeds' grounds, at ~15 us (the full frame's: ~4 ms).
_MEDIAN_STEP = 16
# The last lowered config, by the configured one's identity and the lowered floor: a tracker
# passes the same config every frame, and the floor moves only with the exposure.
_LAST: list[tuple[DetectConfig, int, DetectConfig]] = []


def frame_median_v(image_bgr: np.ndarray) -> float:
    """The median V (max of B, G, R) of a sample of the frame's pixels."""
    h, w = image_bgr.shape[:2]
    size = (max(w // _MEDIAN_STEP, 1), max(h // _MEDIAN_STEP, 1))
    b, g, r = cv2.split(cv2.resize(image_bgr, size, interpolation=cv2.INTER_NEAREST))
    v = cv2.max(cv2.max(b, g), r).ravel()
    half = v.size // 2
    return float(np.partition(v, half)[half])


def exposure_floor(image_bgr: np.ndarray, params: DetectConfig) -> DetectConfig:
    """``params`` with the V floor lowered to ``v_floor_contrast`` x the frame's median V when
    that is below ``hsv_lo`` V; unchanged for a dark load (floor 0) or with the rule off."""
    floor = params.hsv_lo[2]
    if floor <= 0 or params.v_floor_contrast <= 0:
        return params
    lowered = max(int(params.v_floor_contrast * frame_median_v(image_bgr)), 1)
    if lowered >= floor:
        return params
    if _LAST and _LAST[0][0] is params and _LAST[0][1] == lowered:
        return _LAST[0][2]
    out = dataclasses.replace(params, hsv_lo=[params.hsv_lo[0], params.hsv_lo[1], lowered])
    _LAST[:] = [(params, lowered, out)]
    return out
