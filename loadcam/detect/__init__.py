"""The load detector: the six-step colour tracker of thesis §7.3.1 as pure functions."""

from loadcam.detect.core import (
    FACTORS,
    MISS_REASONS,
    Candidate,
    DetectResult,
    Hint,
    coarse_boxes,
    detect,
    detect_baseline,
    open_mask,
    roi_window,
    threshold,
)

__all__ = [
    "FACTORS",
    "MISS_REASONS",
    "Candidate",
    "DetectResult",
    "Hint",
    "coarse_boxes",
    "detect",
    "detect_baseline",
    "open_mask",
    "roi_window",
    "threshold",
]
