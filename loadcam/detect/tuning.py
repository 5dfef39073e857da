"""Threshold tuning maths behind ``loadcam tune``: propose HSV bounds from pixels of the
load, evaluate bounds over a recording, draw a contact sheet of mask overlays.

Pure functions on images and frames (no bus, no files); the command line is
:mod:`loadcam.tune`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from loadcam.config import DetectConfig
from loadcam.detect.core import (
    CORD_SEEN,
    FACTORS,
    GATES,
    OFF_OUTLINE,
    open_mask,
    threshold,
    weakest_gate,
)
from loadcam.schema import Load

HSV = list[int]
HUE_PERIOD = 180  # OpenCV 8-bit hue: 0..179
# How far beyond the sample's percentiles the bounds go (H, S, V).
DEFAULT_MARGIN = (6, 40, 40)
LOW_SATURATION = 50  # median S below this: the hue is noise, leave it open
DARK = 50  # median V below this: the saturation is noise, leave it open


# --------------------------------------------------------------------------- the proposal


def _hue_bounds(hue: np.ndarray, lo_pct: float, hi_pct: float, margin: int) -> tuple[int, int]:
    """Hue bounds on the circle: percentiles of the offsets from the circular mean."""
    ang = hue.astype(np.float64) * (2.0 * math.pi / HUE_PERIOD)
    mean = math.atan2(float(np.sin(ang).mean()), float(np.cos(ang).mean()))
    centre = mean * HUE_PERIOD / (2.0 * math.pi)
    off = (hue.astype(np.float64) - centre + HUE_PERIOD / 2) % HUE_PERIOD - HUE_PERIOD / 2
    a = float(np.percentile(off, lo_pct)) - margin
    b = float(np.percentile(off, hi_pct)) + margin
    if b - a >= HUE_PERIOD - 1:
        return 0, HUE_PERIOD - 1
    lo = math.floor(centre + a) % HUE_PERIOD
    hi = math.ceil(centre + b) % HUE_PERIOD
    return int(lo), int(hi)


def propose_hsv(
    hsv_pixels: np.ndarray,
    *,
    lo_pct: float = 2.0,
    hi_pct: float = 98.0,
    margin: tuple[int, int, int] = DEFAULT_MARGIN,
) -> tuple[HSV, HSV]:
    """HSV bounds covering the sample (N x 3 OpenCV HSV pixels) robustly.

    Percentiles ``lo_pct..hi_pct`` widened by ``margin``; hue handled on the circle (the
    result wraps, ``lo[0] > hi[0]``, for red); hue left at 0..179 when the sample is
    unsaturated (median S < 50) or spread over most of the circle; saturation left at
    0..255 when the sample is dark (median V < 50)."""
    px = np.asarray(hsv_pixels).reshape(-1, 3)
    if px.shape[0] == 0:
        raise ValueError("no pixels to propose HSV bounds from")
    h, s, v = px[:, 0], px[:, 1].astype(np.float64), px[:, 2].astype(np.float64)

    def clip(x: float, top: int) -> int:
        return int(min(max(round(x), 0), top))

    s_lo = clip(np.percentile(s, lo_pct) - margin[1], 255)
    s_hi = clip(np.percentile(s, hi_pct) + margin[1], 255)
    v_lo = clip(np.percentile(v, lo_pct) - margin[2], 255)
    v_hi = clip(np.percentile(v, hi_pct) + margin[2], 255)
    if float(np.median(s)) < LOW_SATURATION:
        h_lo, h_hi = 0, HUE_PERIOD - 1
    else:
        h_lo, h_hi = _hue_bounds(h, lo_pct, hi_pct, margin[0])
    if float(np.median(v)) < DARK:
        s_lo, s_hi = 0, 255
    return [h_lo, s_lo, v_lo], [h_hi, s_hi, v_hi]


def region_pixels(image_bgr: np.ndarray, roi: tuple[int, int, int, int]) -> np.ndarray:
    """The HSV pixels of ``roi`` (x, y, w, h), clipped to the image."""
    x, y, w, h = roi
    H, W = image_bgr.shape[:2]
    x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + w, W), min(y + h, H)
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"region {roi} lies outside the {W}x{H} image")
    hsv = cv2.cvtColor(image_bgr[y0:y1, x0:x1], cv2.COLOR_BGR2HSV)
    return hsv.reshape(-1, 3)


def disc_pixels(image_bgr: np.ndarray, u: float, v: float, radius: float) -> np.ndarray:
    """The HSV pixels within ``radius`` of (u, v)."""
    H, W = image_bgr.shape[:2]
    if not (0 <= u < W and 0 <= v < H):
        raise ValueError(f"pixel ({u:g}, {v:g}) lies outside the {W}x{H} image")
    mask = np.zeros((H, W), np.uint8)
    cv2.circle(mask, (round(u), round(v)), max(1, round(radius)), 255, -1)
    hsv = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV)
    return hsv[mask > 0]


# --------------------------------------------------------------------------- evaluation


@dataclass
class Evaluation:
    frames: int = 0
    detected: int = 0
    valid: int = 0
    visible: int = 0  # frames whose truth says the load is visible
    detected_visible: int = 0
    detected_hidden: int = 0  # detections on frames where the load is not visible

    def rate(self) -> float:
        return self.detected / self.frames if self.frames else 0.0

    def summary(self) -> str:
        text = f"detected in {self.detected}/{self.frames} frames ({100.0 * self.rate():.1f}%)"
        if self.visible:
            hidden = self.frames - self.visible
            text += (
                f"; load visible in {self.visible}: detected {self.detected_visible} "
                f"({100.0 * self.detected_visible / self.visible:.1f}%); "
                f"false detections {self.detected_hidden}/{hidden}"
            )
        return text


def evaluate(
    frames: Sequence[Any], process: Callable[[Any], Load]
) -> tuple[Evaluation, list[Load]]:
    """Run ``process`` (the real tracker's ``Tracker(cfg).process``: frame -> ``load``
    message) over ``frames``; the tally and every message."""
    ev = Evaluation()
    msgs = []
    for frame in frames:
        msg = process(frame)
        msgs.append(msg)
        ev.frames += 1
        found = msg.pixel is not None
        ev.detected += found
        ev.valid += bool(msg.valid)
        truth = frame.truth or {}
        if "visible" in truth:
            if truth["visible"]:
                ev.visible += 1
                ev.detected_visible += found
            else:
                ev.detected_hidden += found
    return ev, msgs


def contact_sheet(
    frames: Sequence[Any],
    msgs: Sequence[Load],
    params: DetectConfig,
    *,
    samples: int = 8,
    columns: int = 4,
    width: int = 320,
) -> np.ndarray:
    """A grid of ``samples`` frames (evenly spaced) with the mask tinted red and the
    detection drawn (green when valid), each labelled with its seq and result."""
    if not frames:
        raise ValueError("no frames for a contact sheet")
    n = min(samples, len(frames))
    idx = sorted({round(i * (len(frames) - 1) / max(n - 1, 1)) for i in range(n)})
    tiles = []
    for i in idx:
        image = frames[i].image
        mask = open_mask(threshold(image, params), params)
        over = image.copy()
        over[mask > 0] = (0.4 * over[mask > 0] + 0.6 * np.array([0, 0, 255])).astype(np.uint8)
        msg = msgs[i]
        if msg.pixel is not None:
            u, v = (round(c) for c in msg.pixel)
            colour = (0, 255, 0) if msg.valid else (0, 255, 255)
            r = max(4, round(math.sqrt(max(float(msg.area_px), 1.0) / math.pi)))
            cv2.circle(over, (u, v), r + 3, colour, 2, cv2.LINE_AA)
        scale = width / over.shape[1]
        tile = cv2.resize(over, (width, round(over.shape[0] * scale)), interpolation=cv2.INTER_AREA)
        label = f"#{frames[i].seq} {msg.reason if not msg.valid else 'ok'}"
        cv2.putText(tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3)
        cv2.putText(tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
        tiles.append(tile)
    h = max(t.shape[0] for t in tiles)
    rows = []
    for r in range(0, len(tiles), columns):
        row = [np.pad(t, ((0, h - t.shape[0]), (0, 0), (0, 0))) for t in tiles[r : r + columns]]
        row += [np.zeros((h, width, 3), np.uint8)] * (columns - len(row))
        rows.append(np.hstack(row))
    return np.vstack(rows)


# --------------------------------------------------------------------------- explain


def explain_miss(best_reject: dict[str, float], params: DetectConfig) -> str:
    """One line: which soft gate rejected the closest blob of a missed frame, by how much,
    and the key to change. ``best_reject`` is :attr:`loadcam.detect.DetectResult.best_reject`."""
    gate = weakest_gate(best_reject)
    score = best_reject.get("score", 0.0)
    head = f"score {score:.2f} < min_score {params.min_score:g}; weakest: {gate} {best_reject.get(gate, 0.0):.2f}"
    if gate == "shape":
        return head + " (no ellipse fits the blob's outline)"
    if gate == "distance":
        return head + " (far from the prediction)"
    raw_key, key, sign = GATES[gate]
    raw = best_reject.get(raw_key, math.nan)
    if gate == "size":
        limit = params.size_gate
        return head + (
            f" (area {raw:.2f} x the expected; detect.size_gate {limit:g} accepts "
            f"{1 / limit:.2f}..{limit:.2f}x)"
        )
    if gate == "cord_missing":
        return head + (
            f" (its shading cannot be judged, and no cord is seen running into it where the "
            f"ground would show a cord of load.cable_rgb: {raw:.2f} of its path)"
        )
    if gate == "cord_absent":
        return head + (
            f" (no cord is seen running into it, and the textured ground beside {raw:.2f} of "
            "its path would show a cord of load.cable_rgb: a flat patch, whatever its shading)"
        )
    if gate == "in_image":
        return head + (
            f" ({raw:.2f} of its disc in the image, cut by the edge, and no cord seen running "
            "into it or across it: acquired once more of it is in view)"
        )
    if gate == "sphere":
        return head + (
            f" (sphere term {raw:+.3f}: its light falls off towards the centre, where a lit "
            "sphere's grows, and no cord is seen running into it)"
        )
    if not key:
        return head + f" ({raw:.2f} of the outline on the fitted ellipse; needs >= 0.45)"
    if gate == "cord_across":
        return head + (
            f" (cord across {raw:.2f} vs detect.{key} {params.min_cord_across:g}: "
            f"{raw - params.min_cord_across:+.3f}; a cord of load.cable_rgb, outside the HSV "
            "range, would cut a slit from the load's top to its rim: none is there)"
        )
    limit = float(getattr(params, key))
    need = best_reject.get("shading_need", limit) if gate == "shading" else limit
    if abs(need - limit) > 1e-6:
        return head + (
            f" (shading {raw:.3f} vs {need:.3f}: detect.min_shading {limit:g}, "
            f"{_shading_need_why(best_reject, need > limit)}: {raw - need:+.3f})"
        )
    margin = (raw - limit) * sign
    return (
        head
        + f" ({raw_key.removesuffix('_raw')} {raw:.3f} vs detect.{key} {limit:g}: {margin:+.3f})"
    )


def _shading_need_why(best_reject: dict[str, float], raised: bool) -> str:
    """Why a candidate needed other shading than ``detect.min_shading``: its outline off the
    sphere's, no cord seen running into it (raised), or its cord seen (lowered)."""
    seen = best_reject.get("cord_raw")
    if not raised:
        if seen is None or seen < CORD_SEEN:
            across = best_reject.get("cord_on_path_raw", math.nan)
            return f"lowered as its cord is seen across it ({across:.2f} of its path)"
        return f"lowered as its cord is seen ({seen:.2f} of its points)"
    why = []
    if best_reject.get("outline_raw", 0.0) > OFF_OUTLINE:
        why.append(f"the outline mismatch is {best_reject['outline_raw']:.2f}")
    if best_reject.get("cord_unseen", 0.0) > 0.5:
        where = "none of it in view" if seen is None else f"{seen:.2f} of its points"
        why.append(f"no cord is seen running into it ({where})")
    if best_reject.get("cord_visible", 0.0) > 0.5:
        ground = best_reject.get("cord_visible_raw", 0.0)
        why.append(
            f"the ground beside its path would show a cord of load.cable_rgb ({ground:.2f} of it)"
        )
    return "raised as " + " and ".join(why or ["a rim found in a merged blob"])


def explain_rows(
    frames: Sequence[Any], results: Sequence[Any], params: DetectConfig
) -> tuple[list[str], dict[str, int]]:
    """For each missed frame with a rejected blob: ``#seq reason: explanation``; and how
    many misses each gate caused."""
    lines: list[str] = []
    tally: dict[str, int] = {g: 0 for g in FACTORS}
    for frame, result in zip(frames, results):
        if result is None or result.found or result.best_reject is None:
            continue
        tally[weakest_gate(result.best_reject)] += 1
        lines.append(f"#{frame.seq} {result.reason}: {explain_miss(result.best_reject, params)}")
    return lines, {k: v for k, v in tally.items() if v}


# The gates that judge a candidate by its cord (load.cable_visible, load.cable_rgb).
CORD_GATES = ("cord_missing", "cord_absent", "cord_across", "in_image")


def for_want_of_a_cord(best_reject: dict[str, float]) -> bool:
    """Whether a missed frame's closest blob fell for want of a cord seen: to a cord gate
    (:data:`CORD_GATES`), or to the shading gate with its need raised as no cord is seen."""
    gate = weakest_gate(best_reject)
    if gate in CORD_GATES:
        return True
    return gate == "shading" and best_reject.get("cord_unseen", 0.0) > 0.5


def cord_misses(results: Sequence[Any]) -> tuple[int, int]:
    """(misses for want of a cord, misses with a rejected blob) over detector results."""
    rejects = [r.best_reject for r in results if r is not None and not r.found and r.best_reject]
    return sum(for_want_of_a_cord(b) for b in rejects), len(rejects)


# --------------------------------------------------------------------------- exposure range


@dataclass
class RangeProposal:
    """Bounds proposed from the load's pixels pooled over a recording, and their margin."""

    hsv_lo: HSV
    hsv_hi: HSV
    frames: int  # frames whose detected load gave pixels
    worst_share: float  # lowest share, over those frames, of the load's pixels in bounds
    worst_seq: int
    v_margin: tuple[float, float]  # V headroom: p2 of the load's V - lo, hi - p98

    def summary(self) -> str:
        wrap = " (hue wraps)" if self.hsv_lo[0] > self.hsv_hi[0] else ""
        return (
            f"over {self.frames} frames: hsv_lo {self.hsv_lo} hsv_hi {self.hsv_hi}{wrap}; "
            f"worst frame #{self.worst_seq} keeps {100.0 * self.worst_share:.1f}% of the "
            f"load's pixels in range; V margin {self.v_margin[0]:+.0f} below, "
            f"{self.v_margin[1]:+.0f} above"
        )


def propose_over_frames(
    frames: Sequence[Any],
    msgs: Sequence[Any],
    current: tuple[HSV, HSV],
    *,
    inner: float = 0.7,
) -> RangeProposal | None:
    """Bounds that hold over a recording's whole exposure range: the load's pixels (a disc
    of ``inner`` x its radius around every detection) pooled over all frames, so the
    darkest and the brightest frames both count, then :func:`propose_hsv`. Only pixels
    within the ``current`` bounds widened by the proposal's margin are the load's colour
    (a specular highlight or the cord across the disc are not). The margin is read back
    per frame. None when no frame had a detection."""
    wide_lo = [
        (current[0][0] - DEFAULT_MARGIN[0]) % HUE_PERIOD,
        max(current[0][1] - DEFAULT_MARGIN[1], 0),
        max(current[0][2] - DEFAULT_MARGIN[2], 0),
    ]
    wide_hi = [
        (current[1][0] + DEFAULT_MARGIN[0]) % HUE_PERIOD,
        min(current[1][1] + DEFAULT_MARGIN[1], 255),
        min(current[1][2] + DEFAULT_MARGIN[2], 255),
    ]
    if current[0][0] == 0 and current[1][0] >= HUE_PERIOD - 1:
        wide_lo[0], wide_hi[0] = 0, HUE_PERIOD - 1  # an open hue stays open
    per_frame: list[tuple[int, np.ndarray]] = []
    for frame, msg in zip(frames, msgs):
        if not msg.valid or msg.pixel is None:
            continue
        r = inner * math.sqrt(max(float(msg.area_px), 1.0) / math.pi)
        try:
            px = disc_pixels(frame.image, msg.pixel[0], msg.pixel[1], max(r, 2.0))
        except ValueError:
            continue
        px = px[_in_range(px, wide_lo, wide_hi)]
        if len(px):
            per_frame.append((frame.seq, px))
    if not per_frame:
        return None
    pooled = np.concatenate([p for _, p in per_frame])
    lo, hi = propose_hsv(pooled)
    worst, worst_seq = 1.0, per_frame[0][0]
    for seq, px in per_frame:
        share = _in_range_share(px, lo, hi)
        if share < worst:
            worst, worst_seq = share, seq
    v = pooled[:, 2].astype(np.float64)
    margin = (float(np.percentile(v, 2)) - lo[2], hi[2] - float(np.percentile(v, 98)))
    return RangeProposal(lo, hi, len(per_frame), worst, worst_seq, margin)


def _in_range(px: np.ndarray, lo: HSV, hi: HSV) -> np.ndarray:
    h, sat, val = px[:, 0].astype(int), px[:, 1].astype(int), px[:, 2].astype(int)
    ok = (sat >= lo[1]) & (sat <= hi[1]) & (val >= lo[2]) & (val <= hi[2])
    ok &= ((h >= lo[0]) & (h <= hi[0])) if lo[0] <= hi[0] else ((h >= lo[0]) | (h <= hi[0]))
    return np.asarray(ok)


def _in_range_share(px: np.ndarray, lo: HSV, hi: HSV) -> float:
    return float(_in_range(px, lo, hi).mean())
