"""Crack openings of broken beams and their clustering into macro-cracks.

Rule: two broken facets belong to the same macro-crack when they share a Voronoi vertex (in 3D
facets sharing an edge share two). A crack's id is the event at which its first facet broke, so
ids stay put as a crack grows; when two cracks merge the older id survives.
"""
from __future__ import annotations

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
