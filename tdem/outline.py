"""2D polygon outlines (closed, counter-clockwise, (V, 2) arrays of vertices, m): area,
perimeter, convexity, self-intersection, closest points, point-in-polygon; numpy only, read by
the scene parser (validation) and tdem.geometry (the solid)."""
from __future__ import annotations

import numpy as np


def polygon_area(outline: np.ndarray) -> float:
    """Signed area of a closed polygon (V, 2) (the shoelace formula): > 0 counter-clockwise."""
    x, y = outline[:, 0], outline[:, 1]
    return float(0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def polygon_perimeter(outline: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.roll(outline, -1, axis=0) - outline, axis=1)))


def polygon_convex(outline: np.ndarray) -> bool:
    """Whether a counter-clockwise polygon turns left (or goes straight) at every vertex."""
    e = np.roll(outline, -1, axis=0) - outline
    turn = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    return bool(np.all(turn >= -1e-12 * np.max(np.abs(e)) ** 2))


def polygon_self_intersection(outline: np.ndarray) -> tuple[int, int] | None:
    """(i, j) of the first two non-adjacent edges that meet (edge k runs from vertex k to k + 1,
    closing), or None for a simple polygon. Collinear overlaps count as meeting; O(V^2) in
    blocks of edges."""
    a, b = outline, np.roll(outline, -1, axis=0)
    n = len(outline)
    scale = float(np.max(np.ptp(outline, axis=0)))
    tol = 1e-12 * scale * scale

    def cross(o, p, q):          # (p - o) x (q - o), broadcast
        return (p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (p[..., 1] - o[..., 1]) * (q[..., 0] - o[..., 0])

    def on_segment(o, p, q):     # q on the segment o-p, given collinear
        return (np.minimum(o[..., 0], p[..., 0]) - 1e-12 * scale <= q[..., 0]) & \
               (q[..., 0] <= np.maximum(o[..., 0], p[..., 0]) + 1e-12 * scale) & \
               (np.minimum(o[..., 1], p[..., 1]) - 1e-12 * scale <= q[..., 1]) & \
               (q[..., 1] <= np.maximum(o[..., 1], p[..., 1]) + 1e-12 * scale)

    block = max(1, 2_000_000 // max(n, 1))
    j = np.arange(n)
    for i0 in range(0, n, block):
        i = np.arange(i0, min(n, i0 + block))[:, None]
        ai, bi, aj, bj = a[i], b[i], a[j][None], b[j][None]
        d1, d2 = cross(aj, bj, ai), cross(aj, bj, bi)
        d3, d4 = cross(ai, bi, aj), cross(ai, bi, bj)
        proper = (((d1 > tol) & (d2 < -tol)) | ((d1 < -tol) & (d2 > tol))) & \
                 (((d3 > tol) & (d4 < -tol)) | ((d3 < -tol) & (d4 > tol)))
        touch = ((np.abs(d1) <= tol) & on_segment(aj, bj, ai)) | ((np.abs(d2) <= tol) & on_segment(aj, bj, bi)) | \
                ((np.abs(d3) <= tol) & on_segment(ai, bi, aj)) | ((np.abs(d4) <= tol) & on_segment(ai, bi, bj))
        adjacent = (i == j) | ((i + 1) % n == j) | ((j + 1) % n == i)
        hit = (proper | touch) & ~adjacent & (j > i)
        if hit.any():
            k, m = np.argwhere(hit)[0]
            return int(i[k, 0]), int(m)
    return None


def polygon_closest(outline: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(closest point on the outline (M, 2), distance (M,)) of each point, in blocks."""
    a = outline
    seg = np.roll(outline, -1, axis=0) - outline
    len2 = np.sum(seg * seg, axis=1)
    closest = np.zeros((len(points), 2))
    dist = np.zeros(len(points))
    block = max(1, 2_000_000 // len(outline))
    for s0 in range(0, len(points), block):
        p = points[s0:s0 + block]
        rel = p[:, None, :] - a[None]
        t = np.clip(np.einsum("mvd,vd->mv", rel, seg) / len2, 0.0, 1.0)
        foot = a[None] + t[..., None] * seg[None]
        d = np.linalg.norm(p[:, None, :] - foot, axis=2)
        best = np.argmin(d, axis=1)
        rows = np.arange(len(p))
        closest[s0:s0 + block] = foot[rows, best]
        dist[s0:s0 + block] = d[rows, best]
    return closest, dist


def polygon_contains(outline: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(M,) bool: inside the closed polygon by the crossing rule, or within 1e-12 of its size
    from the outline (the outline counts as inside, as a box's faces do)."""
    a, b = outline, np.roll(outline, -1, axis=0)
    inside = np.zeros(len(points), dtype=bool)
    block = max(1, 2_000_000 // len(outline))
    for s0 in range(0, len(points), block):
        x, y = points[s0:s0 + block, 0:1], points[s0:s0 + block, 1:2]
        straddle = (a[None, :, 1] > y) != (b[None, :, 1] > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = a[None, :, 0] + (y - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / \
                (b[None, :, 1] - a[None, :, 1])
        inside[s0:s0 + block] = np.count_nonzero(straddle & (x < xc), axis=1) % 2 == 1
    if len(points):
        _, dist = polygon_closest(outline, points)
        inside |= dist <= 1e-12 * float(np.max(np.ptp(outline, axis=0)))
    return inside
