"""Crack openings of broken beams and their clustering into macro-cracks.

Rule: two broken facets belong to the same macro-crack when they share a Voronoi vertex (in 3D
facets sharing an edge share two). A crack's id is the event at which its first facet broke, so
ids stay put as a crack grows; when two cracks merge the older id survives.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .lattice import axial_jump

CRACK_COLUMNS = ("event", "crack", "facets", "area", "opening_mean", "opening_max",
                 "cx", "cy", "cz", "nx", "ny", "nz")


def openings(lat, u: np.ndarray, beams: np.ndarray) -> np.ndarray:
    """e = <(u_j - u_i) . n>+ for the given beams (m), u (N, nd) the displacement."""
    return np.maximum(axial_jump(u, lat.beam_nodes[beams], lat.beam_normal[beams]), 0.0)


def cluster(lat, beams: np.ndarray) -> np.ndarray:
    """Component label (0..C-1) of each broken beam: facets linked through shared vertices."""
    if len(beams) == 0:
        return np.zeros(0, dtype=np.int64)
    ptr, flat = lat.facet_ptr, lat.facet_vertices
    counts = ptr[beams + 1] - ptr[beams]
    rows = np.repeat(np.arange(len(beams)), counts)
    cols = flat[np.concatenate([np.arange(ptr[b], ptr[b + 1]) for b in beams])] if len(beams) else []
    inc = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(beams), len(lat.vertices)))
    _, labels = connected_components(inc @ inc.T, directed=False)
    return labels


def crack_table(lat, u: np.ndarray, beams: np.ndarray, broken_event: np.ndarray, event: int):
    """Per-crack rows at one recorded point.

    Parameters
    ----------
    u : (N, nd) displacement at the point (lambda u1).
    beams : broken beams at that point.
    broken_event : (B,) event at which each beam broke.

    Returns (rows (C, 12) ordered as CRACK_COLUMNS, per-beam crack id (len(beams),), openings).
    """
    open_ = openings(lat, u, beams)
    labels = cluster(lat, beams)
    area = lat.beam_facet[beams] * (lat.thickness if lat.dim == 2 else 1.0)
    rows, ids = [], np.zeros(len(beams), dtype=np.int64)
    for c in range(labels.max() + 1 if len(labels) else 0):
        m = labels == c
        ids[m] = crack_id = int(broken_event[beams[m]].min())
        a = area[m]
        cen = np.zeros(3)
        cen[: lat.dim] = (a[:, None] * lat.beam_centroid[beams[m]]).sum(0) / a.sum()
        nrm = np.zeros(3)
        nvec = lat.beam_normal[beams[m]]
        w, v = np.linalg.eigh((a[:, None, None] * nvec[:, :, None] * nvec[:, None, :]).sum(0))
        axis = v[:, -1] * (1 if v[np.argmax(np.abs(v[:, -1])), -1] > 0 else -1)
        nrm[: lat.dim] = axis
        top = open_[m].max()
        rows.append([event, crack_id, int(m.sum()), a.sum(), min((a * open_[m]).sum() / a.sum(), top),
                     top, *cen, *nrm])           # the mean's round-off never above the max
    rows.sort(key=lambda r: r[1])
    return np.array(rows, dtype=np.float64).reshape(-1, len(CRACK_COLUMNS)), ids, open_


def cracks_csv(rows: np.ndarray) -> str:
    lines = [",".join(CRACK_COLUMNS)]
    for r in rows.tolist():
        lines.append(",".join([str(int(r[0])), str(int(r[1])), str(int(r[2]))] +
                              [repr(x) for x in r[3:]]))
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- engineering measures
ENGINEERING_SHARE = 0.25     # a crack counts once it reaches this share of the section depth
TRANSVERSE = float(np.cos(np.radians(45.0)))   # |n . axis| of a facet that crosses the axis
WIDTH_COLUMNS = ("event", "force_N", "crack", "facets", "x_m", "reach_m", "reach_share",
                 "engineering", "w_bar_m", "w_face_m", "opening_max_m")
STAGE_COLUMNS = ("event", "load_factor", "displacement_m", "force_N", "service", "cracks",
                 "one_facet_cracks", "engineering_cracks", "s_rm_m", "s_max_m", "w_bar_max_m",
                 "w_bar_mean_m", "w_face_max_m", "w_face_mean_m")


@dataclass(frozen=True)
class MemberFrame:
    """Where a member's cracks are measured (docs/engineering.md).

    axis: the member's axis (its longest side, or a strength test's axis); depth: the axis its
    depth is measured along; h: that depth (m); width: the section's other size (m; the
    thickness in 2D); band: half-width of the bands the widths are read in (one grid cell, m);
    faces: depth coordinates of the tension face (both faces when it is not known); levels:
    depth coordinates of the longitudinal bars nearest those faces (none without bars);
    bending: a load acts across the axis."""

    axis: int
    depth: int
    h: float
    width: float
    band: float
    faces: tuple[float, ...]
    levels: tuple[float, ...]
    bending: bool


def longitudinal_bars(scene, axis: int, depth: int, band: float) -> list[tuple[int, float]]:
    """(bar index, depth coordinate) of the steel bars that run along the axis: straight along
    it over at least half the member's length, their depth varying by less than a band."""
    out = []
    for k, bar in enumerate(scene.rebars):
        p = np.asarray(bar.points, float)
        run, spread = np.ptp(p[:, axis]), np.ptp(p[:, depth])
        others = np.ptp(p, axis=0).sum() - run
        if bar.steel and spread < band and others < band and run > 0:
            out.append((k, float(p[:, depth].mean())))
    return out


def member_frame(scene, lo: np.ndarray, hi: np.ndarray) -> MemberFrame:
    """The frame of a scene whose solid spans [lo, hi] (rules: docs/engineering.md)."""
    size = np.asarray(hi, float) - np.asarray(lo, float)
    dim = len(size)
    a = scene.analysis
    axis = a.axis if a.kind == "uniaxial" else int(np.argmax(size))
    lateral = [k for k in range(dim) if k != axis]
    push = np.zeros(dim)
    for load in scene.loads:
        for name, v in load.displacement:
            if name[0] == "u" and "xyz".index(name[1]) < dim:
                push["xyz".index(name[1])] = max(push["xyz".index(name[1])], abs(v))
    bending = bool(push[lateral].max() > 0)
    depth = lateral[int(np.argmax(push[lateral]))] if bending else \
        lateral[int(np.argmin(size[lateral]))]
    band = float(size[depth] / scene.lattice.cells[depth])
    width = float(scene.geometry.thickness) if dim == 2 else \
        float(size[[k for k in lateral if k != depth][0]])
    faces, levels = _faces_and_levels(scene, axis, depth, band, float(lo[depth]), float(hi[depth]))
    return MemberFrame(axis, depth, float(size[depth]), width, band, faces, levels, bending)


def _faces_and_levels(scene, axis, depth, band, lo, hi) -> tuple[tuple, tuple]:
    """The tension face: the face on the side of the longitudinal bars' area centroid (both
    faces when it lies within a band of mid-depth, or without bars); the bar levels: the
    depth of the bars nearest each of those faces."""
    bars = longitudinal_bars(scene, axis, depth, band)
    if not bars:
        return (lo, hi), ()
    area = np.array([scene.rebars[k].diameter ** 2 for k, _ in bars])
    ys = np.array([y for _, y in bars])
    centroid = float(np.sum(area * ys) / area.sum())
    mid = 0.5 * (lo + hi)
    faces = (lo, hi) if abs(centroid - mid) <= band else ((lo,) if centroid < mid else (hi,))
    levels = tuple(sorted({float(ys[np.argmin(np.abs(ys - f))]) for f in faces}))
    return faces, levels


def _depth_reach(lat, beams: np.ndarray, depth: int) -> tuple[np.ndarray, np.ndarray]:
    """(lowest, highest) depth coordinate of the facet vertices of each beam (m)."""
    if len(beams) == 0:
        return np.zeros(0), np.zeros(0)
    ptr = lat.facet_ptr
    idx = np.concatenate([np.arange(ptr[b], ptr[b + 1]) for b in beams])
    y = lat.vertices[lat.facet_vertices[idx], depth]
    starts = np.concatenate([[0], np.cumsum(ptr[beams + 1] - ptr[beams])[:-1]])
    return np.minimum.reduceat(y, starts), np.maximum.reduceat(y, starts)


def _band_width(open_: np.ndarray, y: np.ndarray, transverse: np.ndarray, levels, band) -> float:
    """The largest opening of the transverse facets whose centroid lies within ``band`` of one
    of ``levels`` (nan when none does)."""
    near = np.zeros(len(y), dtype=bool)
    for level in levels:
        near |= np.abs(y - level) <= band
    near &= transverse
    return float(open_[near].max()) if near.any() else float("nan")


def crack_widths(lat, frame: MemberFrame, u: np.ndarray, beams: np.ndarray,
                 broken_event: np.ndarray, event: int, force: float) -> np.ndarray:
    """Per macro-crack at one recorded point, rows (C, 11) ordered as WIDTH_COLUMNS: its
    position along the axis (the facets' area-weighted centroid), its reach across the depth
    (extent of its facets' vertices) and that over h, whether it is an engineering crack
    (reach >= ENGINEERING_SHARE h), its width at the bar level and at the tension face (m; nan
    where it does not reach the band) and its largest facet opening."""
    rows, ids, open_ = crack_table(lat, u, beams, broken_event, event)
    low, high = _depth_reach(lat, beams, frame.depth)
    y = lat.beam_centroid[beams, frame.depth] if len(beams) else np.zeros(0)
    transverse = np.abs(lat.beam_normal[beams, frame.axis]) >= TRANSVERSE if len(beams) else \
        np.zeros(0, dtype=bool)
    out = []
    for r in rows:
        m = ids == int(r[1])
        reach = float(high[m].max() - low[m].min())
        w_bar = _band_width(open_[m], y[m], transverse[m], frame.levels, frame.band)
        w_face = _band_width(open_[m], y[m], transverse[m], frame.faces, frame.band)
        out.append([event, force, r[1], r[2], r[6 + frame.axis], reach, reach / frame.h,
                    float(reach >= ENGINEERING_SHARE * frame.h), w_bar, w_face, r[5]])
    return np.array(out, dtype=np.float64).reshape(-1, len(WIDTH_COLUMNS))


def _finite_stats(values: np.ndarray) -> tuple[float, float]:
    """(largest, mean) of the finite values (nan, nan without any)."""
    v = values[np.isfinite(values)]
    return (float(v.max()), float(v.mean())) if len(v) else (float("nan"), float("nan"))


def crack_stage(widths: np.ndarray, event: int, load_factor: float, displacement: float,
                force: float, service: bool = False) -> list[float]:
    """One row of crack_stages.csv (STAGE_COLUMNS) from a point's crack_widths rows: every
    macro-crack, the one-facet ones, the engineering ones; their mean and largest spacing
    along the axis (neighbours sorted by position; nan with fewer than two), and the largest
    and mean widths at the bar level and at the tension face over the engineering cracks that
    reach the band."""
    eng = widths[widths[:, 7] > 0]
    gaps = np.diff(np.sort(eng[:, 4]))
    s_rm, s_max = (float(gaps.mean()), float(gaps.max())) if len(gaps) else (np.nan, np.nan)
    return [event, load_factor, displacement, force, float(service), len(widths),
            int(np.sum(widths[:, 3] == 1)), len(eng), s_rm, s_max,
            *_finite_stats(eng[:, 8]), *_finite_stats(eng[:, 9])]


INTEGER_WIDTH_COLUMNS = ("event", "crack", "facets", "engineering")
INTEGER_STAGE_COLUMNS = ("event", "service", "cracks", "one_facet_cracks", "engineering_cracks")


def measures_csv(rows: np.ndarray, columns: tuple[str, ...], integers: tuple[str, ...]) -> str:
    """CSV text of crack_widths.csv or crack_stages.csv: the header (units in the names), one
    line a row, counts as integers, floats as repr, and an empty field where a measure does not
    exist (no NaN is written; tdem.results.read_table reads it back as NaN)."""
    ints = [c in integers for c in columns]
    lines = [",".join(columns)]
    for r in np.asarray(rows, float).reshape(-1, len(columns)).tolist():
        lines.append(",".join(str(int(x)) if i else repr(x) if x == x else ""
                              for x, i in zip(r, ints)))
    return "\n".join(lines) + "\n"
