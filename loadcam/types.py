"""Small data types shared by several parts of loadcam.

Frames: attitude is ZYX Euler in rad, loadcam's convention (docs/design.md §2): roll positive
right side down, pitch positive nose UP, yaw clockwise from north, NED earth frame,
``ned_from_body = Rz(yaw) Ry(pitch) Rx(roll)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


def _finite(name: str, *values: float) -> None:
    for v in values:
        if not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"{name} must be finite numbers, got {values!r}")


@dataclass(frozen=True)
class Attitude:
    """Vehicle attitude, rad (roll right-down +, pitch nose-up +, yaw clockwise from north)."""

    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        _finite("Attitude roll/pitch/yaw", self.roll, self.pitch, self.yaw)

    def as_list(self) -> list[float]:
        return [self.roll, self.pitch, self.yaw]

    @classmethod
    def from_seq(cls, values: Any) -> Attitude:
        if values is None or len(values) != 3:
            raise ValueError(f"attitude must be [roll, pitch, yaw] in rad, got {values!r}")
        return cls(float(values[0]), float(values[1]), float(values[2]))


@dataclass(frozen=True)
class Frame:
    """One camera frame: BGR uint8 image, sequence number, capture time (CLOCK_MONOTONIC ns)
    and what was known at capture (attitude, gimbal angles, ground truth of rendered scenes)."""

    image: np.ndarray
    seq: int
    t_capture_ns: int
    attitude: Attitude | None = None
    gimbal_rad: tuple[float, float] | None = None
    truth: dict[str, Any] | None = None
    source: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        img = self.image
        if (
            not isinstance(img, np.ndarray)
            or img.dtype != np.uint8
            or img.ndim != 3
            or img.shape[2] != 3
        ):
            shape = getattr(img, "shape", None)
            dtype = getattr(img, "dtype", None)
            raise ValueError(
                f"Frame.image must be a BGR uint8 HxWx3 array, got shape={shape} dtype={dtype}"
            )
