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
    closing), or None for a simple polygon. Collinear overlaps count as meeting; only pairs
    of edges whose x-ranges overlap are tried (O(V^2) at worst)."""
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

    # only edges whose x-ranges overlap can meet: sorted by their lowest x, each edge is paired
    # with the edges after it that start before it ends, in chunks of about 2e6 pairs
    lo_x, hi_x = np.minimum(a[:, 0], b[:, 0]), np.maximum(a[:, 0], b[:, 0])
    order = np.argsort(lo_x, kind="stable")
    start = np.searchsorted(lo_x[order], hi_x[order] + 1e-12 * scale, side="right")
    count = start - np.arange(n) - 1
    ends = np.cumsum(count)
    best = None
    p0 = 0
    while p0 < n:
        p1 = int(np.searchsorted(ends, (ends[p0 - 1] if p0 else 0) + 2_000_000, side="right"))
        p1 = min(n, max(p1, p0 + 1))
        rows = np.repeat(np.arange(p0, p1), count[p0:p1])
        if len(rows):
            first = np.cumsum(count[p0:p1]) - count[p0:p1]
            cols = rows + 1 + np.arange(len(rows)) - np.repeat(first, count[p0:p1])
            ei, ej = order[rows], order[cols]
            i, j = np.minimum(ei, ej), np.maximum(ei, ej)
            ai, bi, aj, bj = a[i], b[i], a[j], b[j]
            d1, d2 = cross(aj, bj, ai), cross(aj, bj, bi)
            d3, d4 = cross(ai, bi, aj), cross(ai, bi, bj)
            proper = (((d1 > tol) & (d2 < -tol)) | ((d1 < -tol) & (d2 > tol))) & \
                     (((d3 > tol) & (d4 < -tol)) | ((d3 < -tol) & (d4 > tol)))
            touch = ((np.abs(d1) <= tol) & on_segment(aj, bj, ai)) | \
                ((np.abs(d2) <= tol) & on_segment(aj, bj, bi)) | \
                ((np.abs(d3) <= tol) & on_segment(ai, bi, aj)) | \
                ((np.abs(d4) <= tol) & on_segment(ai, bi, bj))
            adjacent = (i == j) | ((i + 1) % n == j) | ((j + 1) % n == i)
            hit = np.flatnonzero((proper | touch) & ~adjacent)
            if len(hit):
                k = hit[np.lexsort((j[hit], i[hit]))[0]]
                pair = (int(i[k]), int(j[k]))
                best = pair if best is None or pair < best else best
        p0 = p1
    if best is not None:
        return best
    return None


BRUTE_PAIRS = 20_000_000     # points x edges up to which every edge is tried for every point


def polygon_closest(outline: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(closest point on the outline (M, 2), distance (M,)) of each point: every edge tried, in
    blocks, up to BRUTE_PAIRS points x edges; beyond, only the edges near each point
    (_indexed_closest), the same closest points."""
    if len(outline) * len(points) > BRUTE_PAIRS:
        return _indexed_closest(outline, points)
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


def _indexed_closest(outline: np.ndarray, points: np.ndarray, per_edge: int = 8,
                     most: int = 200_000):
    """polygon_closest through a k-d tree of points sampled along the edges, at most s apart
    (s: the perimeter over ``per_edge`` samples an edge, at most ``most`` in all; an edge
    shorter than s has one) so that each sample
    stands for its edge within s / 2: the nearest sample, at d0, bounds the distance, and the
    edges that can come closer than d0 have a sample within d0 + s / 2. Those are tried as in
    polygon_closest; ties go to the first edge, as there."""
    from scipy.spatial import cKDTree
    a = outline
    seg = np.roll(outline, -1, axis=0) - outline
    len2 = np.sum(seg * seg, axis=1)
    length = np.sqrt(len2)
    step = float(length.sum()) / min(per_edge * len(a), most)
    count = np.maximum(1, np.ceil(length / step).astype(np.int64))
    owner = np.repeat(np.arange(len(a)), count)
    first = np.cumsum(count) - count
    frac = (np.arange(len(owner)) - first[owner] + 0.5) / count[owner]
    tree = cKDTree(a[owner] + frac[:, None] * seg[owner])
    d0, _ = tree.query(points)
    scale = float(np.max(np.ptp(outline, axis=0)))
    reach = d0 * (1 + 1e-9) + 0.5 * step + 1e-12 * scale        # round-off on both sides
    near = tree.query_ball_point(points, reach)
    sizes = np.fromiter((len(x) for x in near), np.int64, len(near))
    flat = np.fromiter((i for x in near for i in x), np.int64, int(sizes.sum()))
    pair = np.unique(np.repeat(np.arange(len(points)), sizes) * len(a) + owner[flat])
    m, e = pair // len(a), pair % len(a)            # (point, edge), edges ascending per point
    rel = points[m] - a[e]
    t = np.clip((rel[:, 0] * seg[e, 0] + rel[:, 1] * seg[e, 1]) / len2[e], 0.0, 1.0)
    foot = a[e] + t[:, None] * seg[e]
    d = np.sqrt(np.sum((points[m] - foot) ** 2, axis=1))
    order = np.lexsort((e, d, m))                   # per point: nearest, then the first edge
    best = order[np.flatnonzero(np.r_[True, m[order][1:] != m[order][:-1]])]
    return foot[best], d[best]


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
