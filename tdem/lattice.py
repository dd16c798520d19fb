"""Nuclei seeding, rebar snapping, Voronoi facets -> Lattice (frozen numpy arrays)."""
from __future__ import annotations

import itertools
import logging
import operator
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path

import numpy as np
from scipy.spatial import Voronoi, cKDTree

from .errors import TdemError
from .geometry import Solid, polyline_closest, polyline_point
from .scene import LatticeSpec, bar_points_key, check_cell_aspect

log = logging.getLogger(__name__)

FACET_TOL = 1e-12          # facet measure below this fraction of the mean is no facet
MERGE_FRACTION = 0.25      # snapped nuclei closer than this fraction of the cell size merge
GAP_ROUNDS = 4             # rounds of nuclei added to link a bar's consecutive particles
FILL_TOL = 0.1             # cells holding a solid's volume off by more than this: a warning
QHULL_OPTIONS = "Qbb Qc Qz"    # Qhull options of the Voronoi diagram (scipy.spatial.Voronoi)


class BeamKind(IntEnum):
    """What a beam is (Lattice.beam_kind, int8)."""

    CONCRETE = 0
    STEEL = 1            # a rebar segment; never breaks
    INTERFACE = 2        # a concrete link touching a bar particle (its own theta_cr)
    BOND = 3             # bond = "slip": a bar particle's zero-length link to its steel node (tdem.bond)


KIND_CONCRETE, KIND_STEEL, KIND_INTERFACE = BeamKind.CONCRETE, BeamKind.STEEL, BeamKind.INTERFACE
KIND_BOND = BeamKind.BOND


@dataclass(frozen=True)
class Lattice:
    """Particles (Voronoi cells) and the facets they share.

    Arrays are flat, one entry per particle, beam or facet vertex. Shapes: N particles,
    B beams, V Voronoi vertices, d = dim. Units: m.
    """

    dim: int
    thickness: float                     # 2D out-of-plane thickness (1 in 3D)
    spacing: np.ndarray                  # (d,) grid cell size
    points: np.ndarray                   # (N, d) nuclei
    cell_index: np.ndarray               # (N, d) grid cell of each nucleus
    particle_volume: np.ndarray          # (N,) cell volume (area x thickness in 2D)
    particle_bar: np.ndarray             # (N,) rebar index or -1
    beam_nodes: np.ndarray               # (B, 2) int64, i < j
    beam_length: np.ndarray              # (B,)
    beam_normal: np.ndarray              # (B, d) unit, from i to j
    beam_facet: np.ndarray               # (B,) facet measure: length (2D) or area (3D)
    beam_centroid: np.ndarray            # (B, d) facet centroid
    beam_kind: np.ndarray                # (B,) int8: 0 concrete, 1 steel, 2 interface
    beam_bar: np.ndarray                 # (B,) rebar of a steel or interface beam, else -1
    vertices: np.ndarray = field(repr=False)          # (V, d) Voronoi vertices
    facet_ptr: np.ndarray = field(repr=False)         # (B + 1,) into facet_vertices
    facet_vertices: np.ndarray = field(repr=False)    # polygon (3D, ordered) or segment (2D)
    boundary_particle: np.ndarray = field(repr=False)  # (F,) owner of each boundary facet
    boundary_facet: np.ndarray = field(repr=False)     # (F,) its measure
    boundary_ptr: np.ndarray = field(repr=False)
    boundary_vertices: np.ndarray = field(repr=False)

    @property
    def particle_count(self) -> int:
        return len(self.points)

    @property
    def beam_count(self) -> int:
        return len(self.beam_nodes)


def seed_nuclei(lo, size, cells, randomness: float, rng: np.random.Generator):
    """One nucleus per grid cell, uniform in a box of relative size ``randomness`` at its centre.

    Returns (points (n, d), cell index (n, d) int).
    """
    cells = np.asarray(cells)
    h = np.asarray(size) / cells
    index = np.indices(cells).reshape(len(cells), -1).T
    offset = 0.5 + randomness * (rng.random(index.shape) - 0.5)
    return np.asarray(lo) + (index + offset) * h, index


def build_lattice(spec: LatticeSpec, solid: Solid, bars: tuple = (), *, seed: int,
                  thickness: float = 1.0, file: str | Path = "scene") -> Lattice:
    """A lattice: seed the nuclei, snap them onto the bars, tessellate, classify beams.

    Parameters
    ----------
    spec : cells and randomness of the grid of nuclei.
    solid : the domain (box, 2D outline or trimesh solid).
    bars : the scene's Rebar objects (polyline, diameter, link ...), in scene order.
    seed : seed of the nuclei's random offsets.
    thickness : plate thickness in 2D (m); ignored in 3D.
    file : the scene file, named by the errors.
    """
    h = solid.size / np.asarray(spec.cells)
    check_cell_aspect(h, spec.cells, file)
    rng = np.random.default_rng(seed)
    points, cell_index = seed_nuclei(solid.lo, solid.size, spec.cells, spec.randomness, rng)
    if not solid.is_box:
        inside = solid.contains(points)
        points, cell_index = points[inside], cell_index[inside]
    if len(points) < 2:
        raise TdemError(file, "lattice.cells", "fewer than 2 nuclei inside the solid",
                        list(spec.cells))
    particle_bar = np.full(len(points), -1)
    chains = []
    if bars:
        points, cell_index, particle_bar, chains = snap_rebars(bars, file, solid, points,
                                                               cell_index, h)
    thickness = thickness if solid.dim == 2 else 1.0
    lat = tessellate(points, solid, h, thickness)
    for _ in range(GAP_ROUNDS):
        added = _fill_gaps(bars, lat, chains, solid, h)
        if added is None:
            break
        new_points, new_cells, new_bar, chains = added
        points = np.vstack([points, new_points])
        cell_index = np.vstack([cell_index, new_cells])
        particle_bar = np.concatenate([particle_bar, new_bar])
        lat = tessellate(points, solid, h, thickness)
    lat = _with_arrays(lat, cell_index=cell_index, particle_bar=particle_bar)
    if not solid.is_box:
        check_fill(lat, solid, file)
    if chains:
        lat = classify_beams(bars, file, lat, chains)
        lat = add_steel_nodes(bars, lat, chains)
        lat = add_embedded_bars(bars, lat, float(np.min(h)))
    return lat


def check_fill(lat: Lattice, solid: Solid, file: str | Path) -> float:
    """The cells' volume over the solid's (a mesh's enclosed volume, an outline's area times the
    thickness), logged as a warning beyond FILL_TOL either way. The cells of a lattice that
    follows its solid hold its volume within a few per cent (the cells at a curved surface are
    cut by its tangent planes); far more where parts of the solid are a few cells thick or
    less (a cell there reaches past the surface), far less where a mesh is not one surface
    around its material (its surface crosses itself or another part: the cells are cut at the
    surfaces inside the material)."""
    cells = float(lat.particle_volume.sum())
    ratio = cells / (solid.volume * lat.thickness)      # thickness 1 in 3D
    if abs(ratio - 1.0) > FILL_TOL:
        key = "geometry.mesh" if solid.mesh is not None else "geometry.polygon"
        log.warning("%s: %s: the lattice's cells hold %.3g x the solid's volume: the lattice does "
                    "not follow the solid (parts of it a few cells thick or less%s); use smaller "
                    "cells (lattice.cells)%s", file, key, ratio,
                    ", or a surface that crosses itself or another part" if solid.mesh is not None
                    else "", " or repair the mesh" if solid.mesh is not None else "")
    return ratio


def _chain_pairs(bar, chain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Consecutive particle pairs of a bar (a loop for a closed bar)."""
    a, c = chain[:-1], chain[1:]
    if is_closed(bar.points) and len(chain) > 2:
        a, c = np.append(a, chain[-1]), np.append(c, chain[0])
    return a, c


def _find_beams(lat: Lattice, a: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Beam index linking each pair (a_k, c_k), -1 where they share no facet."""
    n = lat.particle_count
    key = lat.beam_nodes[:, 0] * n + lat.beam_nodes[:, 1]
    order = np.argsort(key)
    q = np.minimum(a, c) * n + np.maximum(a, c)
    pos = np.minimum(np.searchsorted(key[order], q), len(key) - 1)
    return np.where(key[order][pos] == q, order[pos], -1)


def _fill_gaps(bars, lat: Lattice, chains, solid: Solid, h):
    """Where two consecutive particles of a steel bar share no facet (a cell between them went
    to a nearer bar), add a nucleus on the bar half-way between them.

    Returns None when every bar is linked, else (new points, their cells, their bar, chains).
    """
    new_pts, new_bar, new_chains, total = [], [], [], lat.particle_count
    for b, (bar, chain) in enumerate(zip(bars, chains)):
        a, c = _chain_pairs(bar, chain)
        gaps = np.flatnonzero(_find_beams(lat, a, c) < 0) if bar.steel else np.zeros(0, int)
        if len(gaps) == 0:
            new_chains.append(chain)
            continue
        _, s = polyline_closest(lat.points[chain], bar.points)
        length = float(np.sum(np.linalg.norm(np.diff(bar.points, axis=0), axis=1)))
        s_a = s[gaps]
        s_c = np.where(gaps + 1 < len(chain), s[(gaps + 1) % len(chain)], s[0] + length)
        mid = np.mod((s_a + s_c) / 2, length) if is_closed(bar.points) else (s_a + s_c) / 2
        pts = polyline_point(bar.points, mid)
        ids = total + np.arange(len(pts))
        total += len(pts)
        new_pts.append(pts)
        new_bar.append(np.full(len(pts), b))
        s_all = np.concatenate([s, mid])
        new_chains.append(np.concatenate([chain, ids])[np.argsort(s_all, kind="stable")])
    if not new_pts:
        return None
    pts = np.vstack(new_pts)
    cells = np.clip(np.floor((pts - solid.lo) / h).astype(np.int64), 0, None)
    log.info("%d nuclei added on bars to link their chains", len(pts))
    return pts, cells, np.concatenate(new_bar), new_chains


def _with_arrays(lat: Lattice, **arrays) -> Lattice:
    from dataclasses import replace
    return replace(lat, **arrays)


def axial_jump(u: np.ndarray, nodes: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(u_j - u_i) . n of every beam i -> j (numpy), its elongation eps l (m).

    u (N, nd) the displacements (translations first), nodes (B, 2), normal (B, d). The one
    numpy form of the axial strain, for the post-processing (crack openings, steel stresses);
    the event kernels compute the same sum in their loop. Here, not in tdem.beams, so that the
    post-processing (tdem render) does not import Taichi.
    """
    d = normal.shape[1]
    return np.einsum("ij,ij->i", u[nodes[:, 1], :d] - u[nodes[:, 0], :d], normal)


def axial_strain(u: np.ndarray, nodes: np.ndarray, normal: np.ndarray, length: np.ndarray) -> np.ndarray:
    """eps = (u_j - u_i) . n / l of every beam (numpy; see axial_jump)."""
    return axial_jump(u, nodes, normal) / length


def qhull_points(points: np.ndarray, solid: Solid, h: np.ndarray) -> np.ndarray:
    """The points whose Voronoi diagram tessellate takes: the nuclei, then their mirror images
    across the solid's faces within two cell sizes."""
    images, _ = solid.mirror(points, reach=2.0 * float(np.max(h)) * (1 + 1e-9))
    return np.vstack([points, images])


def voronoi(qhull_input: np.ndarray) -> Voronoi:
    """Qhull's Voronoi diagram of the nuclei and their images."""
    return Voronoi(qhull_input, qhull_options=QHULL_OPTIONS)


def used_ridges(vor: Voronoi, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(inner, border, ridges): masks of the ridges between two nuclei and between a nucleus and
    an image, and the indices of both kinds (the ridges whose facets tessellate measures)."""
    pairs = vor.ridge_points
    inner = (pairs[:, 0] < n) & (pairs[:, 1] < n)
    border = (pairs[:, 0] < n) ^ (pairs[:, 1] < n)
    return inner, border, np.flatnonzero(inner | border)


def tessellate(points: np.ndarray, solid: Solid, h: np.ndarray, thickness: float = 1.0) -> Lattice:
    """Voronoi cells of ``points`` clipped to the solid by mirroring; facets vectorized.

    The stages (qhull_points, voronoi, used_ridges, _facet_geometry, lattice_of) are public so
    that a benchmark can time each of them (tools/bench/bench_lattice.py)."""
    vor = voronoi(qhull_points(points, solid, h))
    inner, border, ridges = used_ridges(vor, len(points))
    geo = _facet_geometry(vor, ridges, points.shape[1])
    return lattice_of(points, vor, geo, inner, border, h, thickness,
                      across_gaps(solid, points, vor, geo, inner))


def across_gaps(solid: Solid, points: np.ndarray, vor: Voronoi, geo: dict, inner: np.ndarray
                ) -> np.ndarray:
    """(len(geo["ridge"]),) bool: the facets between two nuclei of a non-convex mesh solid or 2D
    outline whose
    beam's midpoint lies outside the solid (beyond 1e-6 of its size): beams across a notch or
    between two separate parts, which the mirror images do not cut. A box, and any convex
    solid, has none (the midpoint of two points inside lies inside)."""
    ridge = geo["ridge"]
    out = np.zeros(len(ridge), dtype=bool)
    if solid.is_box or solid.is_convex:
        return out
    cand = np.flatnonzero(inner[ridge])
    mid = points[vor.ridge_points[ridge[cand]]].mean(axis=1)
    outside = np.flatnonzero(~solid.contains(mid))
    if len(outside):
        tol = 1e-6 * float(np.max(solid.size))
        out[cand[outside[solid.signed_distance(mid[outside]) < -tol]]] = True
    return out


def lattice_of(points: np.ndarray, vor: Voronoi, geo: dict, inner: np.ndarray, border: np.ndarray,
               h: np.ndarray, thickness: float = 1.0, dropped: np.ndarray | None = None) -> Lattice:
    """The Lattice of the nuclei ``points`` from their Voronoi diagram and its facet geometry:
    beams between nuclei whose facet is not negligible (numbered in lexicographic order) and
    not ``dropped`` (``across_gaps``), boundary facets, particle volumes."""
    n, dim = points.shape
    pairs = vor.ridge_points
    ridge = geo["ridge"]
    measure = geo["measure"]
    keep = measure > FACET_TOL * measure.mean()
    if dropped is not None:
        keep &= ~dropped
    is_inner = inner[ridge] & keep
    is_border = border[ridge] & keep
    nodes = np.sort(pairs[ridge[is_inner]], axis=1)
    order = np.lexsort((nodes[:, 1], nodes[:, 0]))      # deterministic beam numbering
    sel = np.flatnonzero(is_inner)[order]
    nodes = nodes[order]
    delta = points[nodes[:, 1]] - points[nodes[:, 0]]
    length = np.linalg.norm(delta, axis=1)
    b_sel = np.flatnonzero(is_border)
    b_pairs = pairs[ridge[b_sel]]
    b_owner = np.where(b_pairs[:, 0] < n, b_pairs[:, 0], b_pairs[:, 1])
    b_other = np.where(b_pairs[:, 0] < n, b_pairs[:, 1], b_pairs[:, 0])
    b_dist = np.linalg.norm(vor.points[b_other] - points[b_owner], axis=1)
    t = thickness if dim == 2 else 1.0
    volume = np.bincount(nodes.ravel(), np.repeat(measure[sel] * length / 2, 2), minlength=n)
    volume += np.bincount(b_owner, measure[b_sel] * b_dist / 2, minlength=n)
    volume *= t / dim
    ptr, flat = _ragged(geo["ptr"], geo["flat"], sel)
    b_ptr, b_flat = _ragged(geo["ptr"], geo["flat"], b_sel)
    return Lattice(
        dim=dim, thickness=thickness, spacing=np.asarray(h, dtype=np.float64),
        points=points, cell_index=np.zeros((n, dim), dtype=np.int64),
        particle_volume=volume, particle_bar=np.full(n, -1),
        beam_nodes=nodes.astype(np.int64), beam_length=length,
        beam_normal=delta / length[:, None], beam_facet=measure[sel],
        beam_centroid=geo["centroid"][sel], beam_kind=np.zeros(len(nodes), dtype=np.int8),
        beam_bar=np.full(len(nodes), -1),
        vertices=np.asarray(vor.vertices, dtype=np.float64), facet_ptr=ptr, facet_vertices=flat,
        boundary_particle=b_owner, boundary_facet=measure[b_sel], boundary_ptr=b_ptr,
        boundary_vertices=b_flat)


def _ragged(ptr: np.ndarray, flat: np.ndarray, rows: np.ndarray):
    """Select rows of a ragged array (ptr, flat)."""
    counts = ptr[rows + 1] - ptr[rows]
    new_ptr = np.concatenate([[0], np.cumsum(counts)])
    idx = np.repeat(ptr[rows] - new_ptr[:-1], counts) + np.arange(new_ptr[-1])
    return new_ptr, flat[idx]


def _ridge_vertices(vor: Voronoi, ridges: np.ndarray):
    """(ridges, counts, flat): the vertex lists of the given ridges, flattened; ridges with an
    open (-1) vertex dropped (only ridges between two unbounded mirror cells can be open).

    The lists are picked with operator.itemgetter and flattened with map(len) and chain: no
    per-ridge generator frames (1.6-2x faster than a generator, the same arrays).
    """
    rv = vor.ridge_vertices
    idx = ridges.tolist()
    sel = operator.itemgetter(*idx)(rv) if len(idx) > 1 else tuple(rv[r] for r in idx)
    counts = np.fromiter(map(len, sel), dtype=np.int64, count=len(sel))
    flat = np.fromiter(itertools.chain.from_iterable(sel), dtype=np.int64, count=int(counts.sum()))
    if np.any(flat < 0):
        owner = np.repeat(np.arange(len(ridges)), counts)
        good = np.setdiff1d(np.arange(len(ridges)), np.unique(owner[flat < 0]))
        ridges, counts, flat = ridges[good], counts[good], flat[np.isin(owner, good)]
    return ridges, counts, flat


def _angle_order(angle: np.ndarray, counts: np.ndarray, ptr: np.ndarray) -> np.ndarray:
    """Permutation sorting each polygon's vertices by angle (stable): one row-wise argsort per
    polygon size (the same permutation as np.lexsort((angle, owner)))."""
    order = np.empty(len(angle), dtype=np.int64)
    for c in np.unique(counts):
        rows = np.flatnonzero(counts == c)
        pos = ptr[rows][:, None] + np.arange(c)
        order[pos] = np.take_along_axis(pos, np.argsort(angle[pos], axis=1, kind="stable"), 1)
    return order


def _polygons_3d(vor: Voronoi, ridges, counts, flat, ptr, owner, centre):
    """3D facets: vertices ordered by angle around the centre, area and centroid by a fan."""
    m = len(ridges)
    v = vor.vertices[flat]
    p = vor.points[vor.ridge_points[ridges]]
    normal = p[:, 1] - p[:, 0]
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    e1 = np.cross(normal, np.where(np.abs(normal[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(normal, e1)
    rel = v - centre[owner]
    angle = np.arctan2(np.einsum("ij,ij->i", rel, e2[owner]), np.einsum("ij,ij->i", rel, e1[owner]))
    order = _angle_order(angle, counts, ptr)
    flat, v, rel = flat[order], v[order], rel[order]
    nxt = np.arange(len(flat)) + 1
    nxt[ptr[1:] - 1] = ptr[:-1]
    tri = 0.5 * np.einsum("ij,ij->i", np.cross(rel, rel[nxt]), normal[owner])
    measure = np.bincount(owner, tri, minlength=m)
    tri_c = (v + v[nxt] + centre[owner]) / 3
    weight = np.where(measure > 0, measure, 1.0)
    centroid = np.stack([np.bincount(owner, tri * tri_c[:, k], minlength=m) for k in range(3)], 1)
    return flat, measure, centroid / weight[:, None]


def _facet_geometry(vor: Voronoi, ridges: np.ndarray, dim: int) -> dict:
    """Measure, centroid and ordered vertex lists of the given Voronoi ridges (vectorized)."""
    ridges, counts, flat = _ridge_vertices(vor, ridges)
    owner = np.repeat(np.arange(len(ridges)), counts)
    v = vor.vertices[flat]
    m = len(ridges)
    centre = np.stack([np.bincount(owner, v[:, k], minlength=m) for k in range(dim)], 1) / counts[:, None]
    ptr = np.concatenate([[0], np.cumsum(counts)])
    if dim == 2:
        a, b = v[0::2], v[1::2]
        measure, centroid = np.linalg.norm(b - a, axis=1), (a + b) / 2
    else:
        flat, measure, centroid = _polygons_3d(vor, ridges, counts, flat, ptr, owner, centre)
    return {"ridge": ridges, "measure": measure, "centroid": centroid, "ptr": ptr, "flat": flat}


# --------------------------------------------------------------------------- rebar snapping
def crossed_cells(points: np.ndarray, tree: cKDTree, polyline: np.ndarray, h: float) -> np.ndarray:
    """Every nucleus whose Voronoi cell the polyline crosses, in order along the bar.

    A point belongs to the cell of its nearest nucleus. The polyline is sampled at h/4; between
    two samples with different nearest nuclei a and b the crossing of the bisector of a and b is
    checked, recursively, so that a cell crossed over any length is found (cells are convex, so
    two samples in the same cell have only that cell between them).
    """
    found = [c for seg in cell_pieces(points, tree, polyline, h / 4) for c, _ in seg]
    out = [found[0]]
    for c in found[1:]:
        if c != out[-1]:
            out.append(c)
    return np.asarray(out)


def cell_pieces(points: np.ndarray, tree: cKDTree, polyline: np.ndarray, step: float) -> list:
    """Per segment a -> b of the polyline, the cells it crosses in order with the parameter t in
    [0, 1] at which it enters each: [(cell, t), ...], the first at t = 0. Sampled at ``step``,
    then between two samples in different cells the bisector's crossing, recursively
    (crossed_cells)."""
    out = []
    for a, b in zip(polyline[:-1], polyline[1:]):
        n_s = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
        t = np.linspace(0.0, 1.0, n_s)
        _, near = tree.query(a + t[:, None] * (b - a))
        seq = [(int(near[0]), 0.0)]
        for k in range(1, n_s):
            if near[k] != seq[-1][0]:
                seq.extend(_between(points, tree, a, b, t[k - 1], t[k], seq[-1][0], int(near[k]), 0))
        out.append(seq)
    return out


def _between(points, tree, a, b, t0, t1, c0, c1, depth):
    """Cells met going from cell c0 at t0 to cell c1 at t1 on the segment a-b (c1 included),
    each with the parameter at which the segment enters it."""
    pa, pb = points[c0], points[c1]
    d = b - a
    denom = 2.0 * np.dot(pb - pa, d)
    if depth > 40 or abs(denom) < 1e-300:
        return [(c1, 0.5 * (t0 + t1))]
    ts = (np.dot(pb, pb) - np.dot(pa, pa) - 2.0 * np.dot(pb - pa, a)) / denom
    ts = min(max(ts, t0), t1)
    x = a + ts * d
    dist, near = tree.query(x, k=3)
    ref = np.linalg.norm(x - pa)
    if near[0] in (c0, c1) or dist[0] >= ref * (1 - 1e-12):
        return [(c1, float(ts))]
    mid = int(near[0])
    return (_between(points, tree, a, b, t0, ts, c0, mid, depth + 1) +
            _between(points, tree, a, b, ts, t1, mid, c1, depth + 1))


def snap_rebars(bars, file, solid: Solid, points, cell_index, h):
    """Move the nuclei of crossed cells onto the bars, merge close ones.

    Returns (points, cell_index, particle_bar (N,), chains: per bar the particle indices in
    order along it).
    """
    points = points.copy()
    tree = cKDTree(points)
    hmin = float(np.min(h))
    owner = np.full(len(points), -1)
    best = np.full(len(points), np.inf)
    for b, bar in enumerate(bars):
        _check_bar_inside(file, solid, bar)
        if bar.link == "embedded":          # crosses the cells as they are (add_embedded_bars)
            continue
        cells = np.unique(crossed_cells(points, tree, bar.points, hmin))
        foot, _ = polyline_closest(points[cells], bar.points)
        dist = np.linalg.norm(points[cells] - foot, axis=1)
        closer = dist < best[cells]          # a cell crossed by several bars goes to the nearest
        owner[cells[closer]] = b
        best[cells[closer]] = dist[closer]
    bar_cells = [np.flatnonzero(owner == b) for b in range(len(bars))]
    for b, cells in enumerate(bar_cells):
        if len(cells) < 2 and bars[b].link != "embedded":
            raise TdemError(file, bars[b].key, "crosses fewer than 2 cells of its "
                            "own (bars closer than a cell?)", int(len(cells)))
    drop = np.zeros(len(points), dtype=bool)
    chains_s = []
    for b, (bar, cells) in enumerate(zip(bars, bar_cells)):
        if bar.link == "embedded":
            chains_s.append(np.zeros(0, dtype=np.int64))
            continue
        foot, s = polyline_closest(points[cells], bar.points)
        order = np.argsort(s, kind="stable")
        cells, s = cells[order], s[order]
        keep = [0]
        for k in range(1, len(cells)):      # merge runs of nuclei closer than the fraction
            if s[k] - s[keep[-1]] < MERGE_FRACTION * hmin:
                drop[cells[k]] = True
            else:
                keep.append(k)
        groups = np.split(np.arange(len(cells)), keep[1:])
        s_new = np.array([s[g].mean() for g in groups])
        kept = cells[keep]
        points[kept] = polyline_point(bar.points, s_new)
        chains_s.append(kept)
    remap = np.cumsum(~drop) - 1
    particle_bar = owner.copy()
    particle_bar[drop] = -1
    chains = [remap[c] for c in chains_s]
    return points[~drop], cell_index[~drop], particle_bar[~drop], chains


def _check_bar_inside(file, solid: Solid, bar):
    if solid.is_box:
        return
    if bar.diameter >= float(np.min(solid.size)):
        raise TdemError(file, bar.key + ".diameter", f"must be smaller than the solid's smallest "
                        f"extent ({float(np.min(solid.size)):g} m)", bar.diameter)
    s = np.linspace(0, 1, 11)[:, None]
    samples = np.concatenate([a + s * (b - a) for a, b in zip(bar.points[:-1], bar.points[1:])])
    out = samples[~solid.contains(samples)]
    if len(out):    # on the surface (a bar to an end face) counts as inside, as for a box
        tol = 1e-9 * float(np.max(solid.size))
        if np.any(solid.signed_distance(out) < -tol):
            key, value = bar_points_key(bar, file)
            raise TdemError(file, key, "rebar leaves the solid", value)


def is_closed(polyline: np.ndarray) -> bool:
    span = np.ptp(polyline, axis=0).max()
    return bool(np.linalg.norm(polyline[0] - polyline[-1]) <= 1e-9 * span)


def classify_beams(bars, file, lat: Lattice, chains) -> Lattice:
    """Steel beams between consecutive particles of a bar, interface beams around them.

    ``link = "replace"`` (docs/model.md, section 6): the facet's beam between two consecutive bar
    particles becomes the steel beam. ``link = "parallel"``: that beam stays a concrete link (an
    interface beam) and a steel beam without a facet is appended between the same particles, so
    the bar adds its stiffness to the concrete's instead of taking the place of a concrete link.
    Raises TdemError naming the bar and the place when two consecutive particles share no facet.
    """
    kind = np.zeros(lat.beam_count, dtype=np.int8)
    beam_bar = np.full(lat.beam_count, -1)
    extra_nodes, extra_bar = [], []
    for b, (bar, chain) in enumerate(zip(bars, chains)):
        if not bar.steel or bar.link == "embedded":
            continue
        a, c = _chain_pairs(bar, chain)
        beams = _find_beams(lat, a, c)
        if np.any(beams < 0):
            k = int(np.flatnonzero(beams < 0)[0])
            where = np.round((lat.points[a[k]] + lat.points[c[k]]) / 2, 6).tolist()
            raise TdemError(file, bar.key, "two consecutive particles of the bar share no facet "
                            "at the point given (a bar on the solid's surface, or crossing another bar in one "
                            "cell? move it inside, or apart)", where)
        if bar.link != "replace":          # "parallel" and "composite": the concrete link stays
            extra_nodes.append(lat.beam_nodes[beams])
            extra_bar.append(np.full(len(beams), b))
        else:
            kind[beams] = KIND_STEEL
            beam_bar[beams] = b
        members = np.zeros(lat.particle_count, dtype=bool)
        members[chain] = True
        touch = (members[lat.beam_nodes[:, 0]] | members[lat.beam_nodes[:, 1]]) & (kind != KIND_STEEL)
        kind[touch] = KIND_INTERFACE
        beam_bar[touch] = b
    lat = _with_arrays(lat, beam_kind=kind, beam_bar=beam_bar)
    return _append_steel(lat, np.concatenate(extra_nodes), np.concatenate(extra_bar)) \
        if extra_nodes else lat


def _append_steel(lat: Lattice, nodes: np.ndarray, bar: np.ndarray) -> Lattice:
    """Steel beams (no facet: measure 0, empty polygon) after the facet beams, whose indices
    stay those of their facets."""
    delta = lat.points[nodes[:, 1]] - lat.points[nodes[:, 0]]
    length = np.linalg.norm(delta, axis=1)
    n = len(nodes)
    return _with_arrays(
        lat, beam_nodes=np.vstack([lat.beam_nodes, nodes]),
        beam_length=np.concatenate([lat.beam_length, length]),
        beam_normal=np.vstack([lat.beam_normal, delta / length[:, None]]),
        beam_facet=np.concatenate([lat.beam_facet, np.zeros(n)]),
        beam_centroid=np.vstack([lat.beam_centroid, lat.points[nodes].mean(axis=1)]),
        beam_kind=np.concatenate([lat.beam_kind, np.full(n, KIND_STEEL, dtype=np.int8)]),
        beam_bar=np.concatenate([lat.beam_bar, bar]),
        facet_ptr=np.concatenate([lat.facet_ptr, np.full(n, lat.facet_ptr[-1])]))


# --------------------------------------------------------------------------- bond slip (tdem.bond)
def slip_bars(bars) -> list[int]:
    """The indices of the snapped steel bars with bond = "slip" (their steel nodes beside the bar
    particles: add_steel_nodes)."""
    return [b for b, bar in enumerate(bars) if bar.steel and bar.bond == "slip" and bar.link != "embedded"]


def linked_bars(bars) -> list[int]:
    """The indices of the bars whose steel joins the concrete through bond links: slipping
    bars and embedded ones, in scene order."""
    return [b for b, bar in enumerate(bars) if bar.steel and (bar.bond == "slip" or bar.link == "embedded")]


def _bar_tangents(bar, s: np.ndarray, total: float) -> np.ndarray:
    """(M, d) the unit tangent of a bar at arc lengths s."""
    eps = 1e-6 * total
    t = polyline_point(bar.points, np.minimum(s + eps, total)) - polyline_point(bar.points, np.maximum(s - eps, 0.0))
    return t / np.linalg.norm(t, axis=1)[:, None]


def add_steel_nodes(bars, lat: Lattice, chains) -> Lattice:
    """The lattice with a steel node beside every particle of each slipping bar's chain: the
    node at the particle's place (same grid cell, no volume, ``particle_bar`` the bar), the
    bar's steel beams moved onto the nodes, and a bond link (kind BOND, no facet, normal the
    bar's tangent, length the bar length it carries) from each particle to its node, appended
    after every other beam."""
    n0 = lat.particle_count
    nodes = lat.beam_nodes.copy()
    new_pts, new_cells, new_bar, links, tangents, lengths, bars_of = [], [], [], [], [], [], []
    count = n0
    for b in slip_bars(bars):
        bar, chain = bars[b], np.asarray(chains[b])
        ids = count + np.arange(len(chain))
        count += len(chain)
        node_of = np.full(n0, -1)
        node_of[chain] = ids
        steel = np.flatnonzero((lat.beam_kind == KIND_STEEL) & (lat.beam_bar == b))
        nodes[steel] = np.sort(node_of[lat.beam_nodes[steel]], axis=1)
        _, s = polyline_closest(lat.points[chain], bar.points)
        total = float(np.sum(np.linalg.norm(np.diff(bar.points, axis=0), axis=1)))
        tangents.append(_bar_tangents(bar, s, total))
        if is_closed(bar.points):
            prev, nxt = np.roll(s, 1), np.roll(s, -1)
            prev[0] -= total
            nxt[-1] += total
            lengths.append((nxt - prev) / 2)
        else:
            mid = (s[1:] + s[:-1]) / 2
            lengths.append(np.concatenate([mid, [total]]) - np.concatenate([[0.0], mid]))
        new_pts.append(lat.points[chain])
        new_cells.append(lat.cell_index[chain])
        new_bar.append(np.full(len(chain), b))
        links.append(np.stack([chain, ids], axis=1))
        bars_of.append(np.full(len(chain), b))
    if not links:
        return lat
    links, tangent, length = np.vstack(links), np.vstack(tangents), np.concatenate(lengths)
    m = len(links)
    lat = _with_arrays(
        lat, points=np.vstack([lat.points, *new_pts]), cell_index=np.vstack([lat.cell_index, *new_cells]),
        particle_volume=np.concatenate([lat.particle_volume, np.zeros(count - n0)]),
        particle_bar=np.concatenate([lat.particle_bar, *new_bar]))
    moved = np.flatnonzero(np.any(nodes != lat.beam_nodes, axis=1))
    delta = lat.points[nodes[moved, 1]] - lat.points[nodes[moved, 0]]
    normal = lat.beam_normal.copy()
    normal[moved] = delta / np.linalg.norm(delta, axis=1)[:, None]
    return _with_arrays(
        lat, beam_nodes=np.vstack([nodes, links]).astype(np.int64),
        beam_length=np.concatenate([lat.beam_length, length]),
        beam_normal=np.vstack([normal, tangent]),
        beam_facet=np.concatenate([lat.beam_facet, np.zeros(m)]),
        beam_centroid=np.vstack([lat.beam_centroid, lat.points[links[:, 0]]]),
        beam_kind=np.concatenate([lat.beam_kind, np.full(m, KIND_BOND, dtype=np.int8)]),
        beam_bar=np.concatenate([lat.beam_bar, np.concatenate(bars_of)]),
        facet_ptr=np.concatenate([lat.facet_ptr, np.full(m, lat.facet_ptr[-1])]))


def add_embedded_bars(bars, lat: Lattice, h: float) -> Lattice:
    """The lattice with the bars of ``link = "embedded"``: a bar crosses the cells as they are
    (no nucleus moves). Each stretch of it inside one cell gets a steel node at the stretch's
    middle (no volume, ``particle_bar`` the bar, the cell's grid index), bond links (kind BOND,
    no facet, normal the bar's tangent, length the stretch's) join each node to its cell's
    particle, on the rigid arm from the particle to the node (tdem.bond), and steel beams join
    consecutive nodes. A stretch shorter than MERGE_FRACTION h goes to the neighbouring stretch
    whose nucleus is nearer to it (a node per cell crossed over a real length)."""
    embedded = [b for b, bar in enumerate(bars) if bar.steel and bar.link == "embedded"]
    if not embedded:
        return lat
    hosts = np.setdiff1d(np.arange(lat.particle_count), lat.beam_nodes[lat.beam_kind == KIND_BOND, 1])
    tree = cKDTree(lat.points[hosts])
    count = lat.particle_count
    new_pts, new_cells, new_bar, steel, steel_bar = [], [], [], [], []
    links, tangents, lengths, link_bar = [], [], [], []
    for b in embedded:
        bar = bars[b]
        pieces = _stretches(bar, lat.points[hosts], tree, h)
        cell, s0, s1 = hosts[pieces[:, 0].astype(np.int64)], pieces[:, 1], pieces[:, 2]
        total = float(np.sum(np.linalg.norm(np.diff(bar.points, axis=0), axis=1)))
        mid = np.mod(0.5 * (s0 + s1), total)
        ids = count + np.arange(len(cell))
        count += len(cell)
        new_pts.append(polyline_point(bar.points, mid))
        new_cells.append(lat.cell_index[cell])
        new_bar.append(np.full(len(cell), b))
        pairs = np.stack([ids[:-1], ids[1:]], axis=1)
        if is_closed(bar.points) and len(ids) > 2:
            pairs = np.vstack([pairs, [ids[-1], ids[0]]])
        steel.append(pairs)
        steel_bar.append(np.full(len(pairs), b))
        links.append(np.stack([cell, ids], axis=1))
        tangents.append(_bar_tangents(bar, mid, total))
        lengths.append(s1 - s0)
        link_bar.append(np.full(len(cell), b))
    lat = _with_arrays(
        lat, points=np.vstack([lat.points, *new_pts]), cell_index=np.vstack([lat.cell_index, *new_cells]),
        particle_volume=np.concatenate([lat.particle_volume, np.zeros(count - lat.particle_count)]),
        particle_bar=np.concatenate([lat.particle_bar, *new_bar]))
    lat = _append_steel(lat, np.vstack(steel), np.concatenate(steel_bar))
    links = np.vstack(links)
    m = len(links)
    return _with_arrays(
        lat, beam_nodes=np.vstack([lat.beam_nodes, links]).astype(np.int64),
        beam_length=np.concatenate([lat.beam_length, *lengths]),
        beam_normal=np.vstack([lat.beam_normal, *tangents]),
        beam_facet=np.concatenate([lat.beam_facet, np.zeros(m)]),
        beam_centroid=np.vstack([lat.beam_centroid, lat.points[links[:, 1]]]),
        beam_kind=np.concatenate([lat.beam_kind, np.full(m, KIND_BOND, dtype=np.int8)]),
        beam_bar=np.concatenate([lat.beam_bar, *link_bar]),
        facet_ptr=np.concatenate([lat.facet_ptr, np.full(m, lat.facet_ptr[-1])]))


def _stretches(bar, points: np.ndarray, tree: cKDTree, h: float) -> np.ndarray:
    """(K, 3): per stretch of the bar inside one cell, in order along it, (cell among
    ``points``, arc length where it enters, where it leaves). Stretches shorter than
    MERGE_FRACTION h merge into the neighbour whose nucleus is nearer to their middle; a closed
    bar's first and last stretch, in the same cell, are one (its start then below 0)."""
    seg_len = np.linalg.norm(np.diff(bar.points, axis=0), axis=1)
    start = np.concatenate([[0.0], np.cumsum(seg_len)])
    cells, enter = [], []
    for k, seq in enumerate(cell_pieces(points, tree, bar.points, h / 8)):
        for c, t in seq:
            if cells and cells[-1] == c:
                continue
            cells.append(c)
            enter.append(start[k] + t * seg_len[k])
    total = float(start[-1])
    pieces = [[c, a, e] for c, a, e in zip(cells, enter, enter[1:] + [total])]
    closed = is_closed(bar.points)
    if closed and len(pieces) > 1 and pieces[0][0] == pieces[-1][0]:
        last = pieces.pop()
        pieces[0][1] = last[1] - total
    while len(pieces) > 1:
        size = [p[2] - p[1] for p in pieces]
        k = int(np.argmin(size))
        if size[k] >= MERGE_FRACTION * h:
            break
        x = polyline_point(bar.points, np.array([np.mod(0.5 * (pieces[k][1] + pieces[k][2]), total)]))[0]
        n = len(pieces)
        prev, nxt = ((k - 1) % n, (k + 1) % n) if closed else (k - 1, k + 1)
        near = [j for j in (prev, nxt) if 0 <= j < n]
        j = min(near, key=lambda q: float(np.linalg.norm(points[pieces[q][0]] - x)))
        if j == prev:                   # the stretches are contiguous (cyclically when closed)
            pieces[j][2] += size[k]
        else:
            pieces[j][1] -= size[k]
        del pieces[k]
        merged = [pieces[0]]
        for p in pieces[1:]:            # neighbours now in one cell: one stretch
            if p[0] == merged[-1][0]:
                merged[-1][2] = p[2]
            else:
                merged.append(p)
        if closed and len(merged) > 1 and merged[0][0] == merged[-1][0]:
            last = merged.pop()
            merged[0][1] = last[1] - total
        pieces = merged
    return np.asarray(pieces, dtype=np.float64)
