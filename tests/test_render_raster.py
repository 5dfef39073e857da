"""Exact pixel coverage of polygons (loadcam.render.raster), checked against geometry we did
not write: a strip of width w covers w px per row whatever its angle and offset (OpenCV's
anti-aliased fillPoly covers ~1.4 px more), an axis-aligned rectangle covers each pixel by
the product of its 1-D overlaps, the area of any polygon is its shoelace area."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from loadcam.render.raster import polygon_coverage, polygons_coverage, union_coverage

W, H = 240, 200


def dense(cov: tuple[np.ndarray, np.ndarray], w: int = W, h: int = H) -> np.ndarray:
    out = np.zeros(h * w, np.float64)
    out[cov[0]] = cov[1]
    return out.reshape(h, w)


def strip(width: float, angle: float, centre: tuple[float, float], length: float = 150.0):
    c = np.array(centre)
    along = np.array([math.sin(angle), math.cos(angle)])
    across = np.array([along[1], -along[0]])
    a, b = c - 0.5 * length * along, c + 0.5 * length * along
    half = 0.5 * width * across
    return np.array([a - half, b - half, b + half, a + half])


@pytest.mark.parametrize("width", [0.4, 1.0, 1.7, 2.0, 4.0, 8.0])
@pytest.mark.parametrize("angle", [0.0, 0.13, 0.5, 1.0])
def test_a_strip_covers_its_width_in_every_row(width: float, angle: float) -> None:
    cov = dense(polygon_coverage(strip(width, angle, (120.37, 100.71)), W, H))
    per_row = cov[70:130].sum(axis=1) * math.cos(angle)  # a row crosses w / cos(angle)
    assert per_row == pytest.approx(np.full(60, width), abs=1e-6)
    assert cov.max() <= 1.0 and cov.min() >= 0.0


def test_opencvs_anti_aliased_fill_is_what_this_replaces() -> None:
    """The defect measured: LINE_AA covers a 2 px strip 1.7x its area."""
    img = np.zeros((H, W), np.uint8)
    pts = np.round(strip(2.0, 0.0, (120.37, 100.71)) * 16).astype(np.int32)
    cv2.fillPoly(img, [pts], 255, lineType=cv2.LINE_AA, shift=4)
    assert img[70:130].sum(axis=1).mean() / 255.0 > 3.0


def test_a_rectangle_covers_each_pixel_by_its_overlap() -> None:
    x0, x1, y0, y1 = 10.2, 50.9, 20.7, 33.1
    cov = dense(polygon_coverage(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), W, H))
    cols = np.arange(W)
    rows = np.arange(H)
    ox = np.clip(np.minimum(cols + 0.5, x1) - np.maximum(cols - 0.5, x0), 0, 1)
    oy = np.clip(np.minimum(rows + 0.5, y1) - np.maximum(rows - 0.5, y0), 0, 1)
    assert cov == pytest.approx(np.outer(oy, ox), abs=1e-6)


def test_only_the_part_inside_the_image_counts() -> None:
    rect = np.array([[-30.2, -20.7], [300.9, -20.7], [300.9, 33.1], [-30.2, 33.1]])
    cov = dense(polygon_coverage(rect, W, H))
    assert cov.sum() == pytest.approx(W * (33.1 + 0.5), rel=1e-6)  # pixel 0 starts at -0.5
    assert len(polygon_coverage(rect + np.array([0.0, 400.0]), W, H)[0]) == 0


def test_any_polygon_covers_its_shoelace_area() -> None:
    t = np.linspace(0, 2 * math.pi, 48, endpoint=False)
    r = 30.0 * (1.0 + 0.2 * np.cos(3 * t))  # concave
    blob = np.column_stack([120.3 + r * np.cos(t), 99.6 + r * np.sin(t)])
    a, b = 40.3, 12.1
    x = np.array([a, b, b, -b, -b, -a, -a, -b, -b, b, b, a])
    y = np.array([b, b, a, a, b, b, -b, -b, -a, -a, -b, -b])
    cross = np.column_stack([110.5 + x, 95.2 + y])
    for poly in (blob, blob[::-1], cross):
        cov = polygon_coverage(poly, W, H)
        assert cov[1].sum() == pytest.approx(cv2.contourArea(poly.astype(np.float32)), rel=1e-5)
        assert len(np.unique(cov[0])) == len(cov[0])


def test_unions() -> None:
    """Overlapping polygons at once, either orientation: the area of their union but for
    the two pixels where the outlines cross (both shares count there: 0.25 px each here);
    the capsule's strip and its rounded end: the per-pixel maximum (there the larger share
    only: 0.25 px less each)."""
    sq = np.array([[50.0, 50.0], [90.0, 50.0], [90.0, 90.0], [50.0, 90.0]])
    both = polygons_coverage([sq, (sq + 20.0)[::-1]], W, H)
    assert both[1].sum() == pytest.approx(2 * 1600 - 400 + 2 * 0.25, rel=1e-6)
    u = dense(union_coverage([polygon_coverage(sq, W, H), polygon_coverage(sq + 20.0, W, H)]))
    assert u.sum() == pytest.approx(2 * 1600 - 400 - 2 * 0.25, rel=1e-6) and u.max() == 1.0
