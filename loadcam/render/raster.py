"""Exact area coverage of a polygon on the pixel grid (numpy).

``cv2.fillPoly(..., lineType=cv2.LINE_AA)`` fills the polygon and then strokes its outline
with a 1 px anti-aliased line, so it covers about 1.4 px more across than the polygon is
(a 1 px strip covers 2.4x its area, a 2 px one 1.7x, a 4 px one 1.35x); without ``LINE_AA``
it still includes the pixels on the boundary (+1 px across). A cord 1-4 px wide at the load
is what that error is the size of, so thin shapes are rasterised here instead.

The method is the signed-area accumulation of font rasterisers: every edge is cut at the
integer grid lines into pieces that each lie in one pixel; a piece spanning ``dy`` rows of
that pixel, at mean ``x`` ``m`` across it, puts ``dy * (1 - m)`` into the pixel and
``dy * m`` into the next one, so a running sum along each row gives the (signed) area of
the polygon over every pixel: exact for any simple polygon, straight edges being straight.
Pixel ``(col, row)`` is the square of side 1 centred on ``(col, row)`` (OpenCV's pixel
centres, as :meth:`CameraModel.pixel_from_ray` returns them).
"""

from __future__ import annotations

import math

import numpy as np

Coverage = tuple[np.ndarray, np.ndarray]  # flat pixel indices (int64), shares (float32)
_EMPTY: Coverage = (np.zeros(0, np.int64), np.zeros(0, np.float32))
_NONE = 1e-6  # shares below this are rounding noise of the running sum (exact: 0)


def _grid_crossings(a: np.ndarray, b: np.ndarray, top: int) -> tuple[np.ndarray, np.ndarray]:
    """Edge indices and parameters t in (0, 1) where edges a -> b (one coordinate) cross
    the integer lines 0..top."""
    lo = np.maximum(np.floor(np.minimum(a, b)) + 1.0, 0.0)
    hi = np.minimum(np.ceil(np.maximum(a, b)) - 1.0, float(top))
    n = np.where(a != b, np.maximum(hi - lo + 1.0, 0.0), 0.0).astype(np.int64)
    edge = np.repeat(np.arange(len(a)), n)
    first = np.repeat(np.cumsum(n) - n, n)
    k = lo[edge] + (np.arange(len(edge)) - first)
    return edge, (k - a[edge]) / (b[edge] - a[edge])


def polygon_coverage(uv: np.ndarray, w: int, h: int) -> Coverage:
    """The pixels of a ``w`` x ``h`` image that the polygon ``uv`` ((n, 2) pixel coordinates,
    either orientation) covers, as flat indices (``row * w + col``) and the share (float32,
    0..1] of each; empty when it misses the image. Sparse, so a long thin cord costs its
    outline's length, not its bounding box's area."""
    return polygons_coverage([uv], w, h)


def polygons_coverage(polys: list[np.ndarray], w: int, h: int) -> Coverage:
    """:func:`polygon_coverage` of several polygons at once, their winding numbers added and
    capped at 1: exact where they do not overlap, their union where they do, but for pixels
    their edges share (there the shares add; use :func:`union_coverage` for shapes that meet
    along an edge)."""
    rings = [_counter_clockwise(np.asarray(p, np.float64)) for p in polys if len(p) >= 3]
    if not rings:
        return _EMPTY
    x = np.concatenate([r[:, 0] for r in rings]) + 0.5  # pixel col spans [col, col + 1)
    y = np.concatenate([r[:, 1] for r in rings]) + 0.5
    x0, x1 = max(0, math.floor(x.min())), min(w, math.ceil(x.max()))
    y0, y1 = max(0, math.floor(y.min())), min(h, math.ceil(y.max()))
    if x0 >= x1 or y0 >= y1:
        return _EMPTY
    bw, bh = x1 - x0, y1 - y0
    xa, ya = x - x0, y - y0
    nxt = np.arange(1, len(xa) + 1)  # each vertex's successor, within its own ring
    ends = np.cumsum([len(r) for r in rings])
    nxt[ends - 1] = ends - np.array([len(r) for r in rings])
    xb, yb = xa[nxt], ya[nxt]
    ex, tx = _grid_crossings(xa, xb, bw)
    ey, ty = _grid_crossings(ya, yb, bh)
    n = len(xa)
    edge = np.concatenate([np.arange(n), np.arange(n), ex, ey])
    t = np.concatenate([np.zeros(n), np.ones(n), tx, ty])
    order = np.argsort(2.0 * edge + t)  # by edge, then along it (t in [0, 1])
    edge, t = edge[order], t[order]
    same = edge[1:] == edge[:-1]  # consecutive cuts of one edge bound a piece
    e, ta, tb = edge[:-1][same], t[:-1][same], t[1:][same]
    dx, dy = xb[e] - xa[e], yb[e] - ya[e]
    pxa, pxb = xa[e] + ta * dx, xa[e] + tb * dx
    pya, pyb = ya[e] + ta * dy, ya[e] + tb * dy
    ym = 0.5 * (pya + pyb)
    # Pieces left of the box still cover every pixel to their right: they count at x = 0.
    xm = 0.5 * (np.maximum(pxa, 0.0) + np.maximum(pxb, 0.0))
    keep = (ym > 0.0) & (ym < bh) & (xm < bw)
    xm, ym, rows = xm[keep], ym[keep], (pyb - pya)[keep]
    col = np.minimum(np.floor(xm), bw - 1).astype(np.int64)
    row = np.floor(ym).astype(np.int64)
    frac = xm - col
    stride = bw + 1  # one column more: a piece in the last column puts its share there
    cell, inv = np.unique(
        np.concatenate([row * stride + col, row * stride + col + 1]), return_inverse=True
    )
    acc = np.bincount(inv, np.concatenate([rows * (1.0 - frac), rows * frac]), len(cell))
    r, c = cell // stride, cell % stride
    # The running sum along each row: the signed area over the cell, and over every pixel
    # up to the row's next cell (nothing changes between them).
    first = np.ones(len(cell), bool)
    first[1:] = r[1:] != r[:-1]
    run = np.cumsum(acc)
    start = (run - acc)[first]
    run = np.abs(run - start[np.cumsum(first) - 1])
    upto = np.empty(len(cell), np.int64)
    upto[:-1] = np.where(first[1:], bw, c[1:])
    upto[-1:] = bw
    at = (c < bw) & (run > _NONE)
    span = np.where(run > _NONE, np.maximum(upto - c - 1, 0), 0)
    owner = np.repeat(np.arange(len(cell)), span)
    offset = np.arange(len(owner)) - np.repeat(np.cumsum(span) - span, span)
    idx = np.concatenate(
        [(y0 + r[at]) * w + x0 + c[at], (y0 + r[owner]) * w + x0 + c[owner] + 1 + offset]
    )
    share = np.minimum(np.concatenate([run[at], run[owner]]), 1.0).astype(np.float32)
    return idx, share


def _counter_clockwise(ring: np.ndarray) -> np.ndarray:
    """The ring with positive signed area (shoelace), so overlapping rings add up."""
    x, y = ring[:, 0], ring[:, 1]
    area2 = float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    return ring if area2 >= 0.0 else ring[::-1]


def union_coverage(parts: list[Coverage]) -> Coverage:
    """The coverage of a union of shapes that meet along shared edges (a capsule's strip
    and its rounded end): the per-pixel maximum."""
    parts = [p for p in parts if len(p[0])]
    if len(parts) <= 1:
        return parts[0] if parts else _EMPTY
    idx = np.concatenate([p[0] for p in parts])
    share = np.concatenate([p[1] for p in parts])
    order = np.argsort(idx, kind="stable")
    idx, share = idx[order], share[order]
    first = np.ones(len(idx), bool)
    first[1:] = idx[1:] != idx[:-1]
    starts = np.flatnonzero(first)
    return idx[starts], np.maximum.reduceat(share, starts)


__all__ = ["Coverage", "polygon_coverage", "polygons_coverage", "union_coverage"]
