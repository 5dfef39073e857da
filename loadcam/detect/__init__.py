"""The load detector: the six-step colour tracker of thesis §7.3.1 as pure functions."""

from loadcam.detect.core import (
    FACTORS,
    GATES,
    MISS_REASONS,
    Candidate,
    DetectResult,
    Hint,
    coarse_boxes,
    detect,
    detect_baseline,
    half_mask,
    open_mask,
    roi_window,
    threshold,
    weakest_gate,
)

__all__ = [
    "FACTORS",
    "GATES",
    "MISS_REASONS",
    "Candidate",
    "DetectResult",
    "Hint",
    "coarse_boxes",
    "detect",
    "detect_baseline",
    "half_mask",
    "open_mask",
    "roi_window",
    "threshold",
    "weakest_gate",
]
