"""Crack widths in the bars' cover zone, EC2's w, measured without a width threshold.

A crack is a cluster of broken facets (tdem.cracks.cluster). Its width in the cover zone Z of a
tension face (the layer of EC2's effective tension area, h_c,ef deep from that face, over the
whole width; EC2 7.3.2 (3) with the cracked section's neutral axis in bending,
tdem.metrics.tension_reinforcement) is the mean, over Z's cross-section, of the displacement
jump along the member's axis a that the crack's facets carry:

    w = (1 / A_Z) sum over the crack's facets f with their centroid in Z of
        A_f (n_f . a) ((u_j - u_i) . a)

A_f the facet's area (2D: length x thickness), n_f its unit normal from particle i to j, u the
particles' translations, A_Z = width x h_c,ef. Every broken facet counts with its own jump:
no width threshold, and the elastic stretch of the intact concrete between cracks is left out.
A crack that separates Z along a plane across the axis with an opening w reads w exactly (the
facets between two sets of cells project onto the plane once: their signed projected areas sum
to A_Z). The crack's ``share`` is the unsigned projected area of its facets in Z over A_Z (1 for
a crack through the whole zone, more where the surface folds); a crack *crosses the bar* when
its share is at least 0.5, i.e. it separates at least half of the cover zone. docs/engineering.md
gives the definition, docs/outputs.md the file crack_cover.csv.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from .cracks import cluster

COVER_COLUMNS = ("event", "force_N", "crack", "face_m", "h_c_ef_m", "x_m", "facets", "share",
                 "w_m")
COVER_STAGE_COLUMNS = ("event", "force_N", "face_m", "crossing", "w_max_m", "w_mean_m",
                       "w_sum_m", "s_mean_m", "s_max_m")
CROSSING = 0.5               # share of the cover zone a crack separates to cross the bar


@dataclasses.dataclass(frozen=True)
class CoverZone:
    """The layer within ``h_c_ef`` of a tension face at depth coordinate ``face`` (m)."""

    face: float
    h_c_ef: float

    def contains(self, y: np.ndarray) -> np.ndarray:
        return np.abs(np.asarray(y) - self.face) <= self.h_c_ef


def cover_zones(scene, frame, e_c: float) -> list[CoverZone]:
    """One zone per tension face of ``frame`` (tdem.cracks.MemberFrame) with longitudinal bars
    in its half: h_c,ef of tdem.metrics.tension_reinforcement (E_c ``e_c`` for the cracked
    section's neutral axis in bending). None for a face without bars."""
    from .metrics import tension_reinforcement
    zones = []
    for face in frame.faces:
        steel = tension_reinforcement(scene, dataclasses.replace(frame, faces=(face,)), e_c)
        if steel is not None:
            zones.append(CoverZone(float(face), float(steel["h_c_ef"])))
    return zones


def facet_terms(lat, u: np.ndarray, beams: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Per beam: A_f (n_f . a) ((u_j - u_i) . a) (m^3, 2D m^3 with the thickness) and the
    unsigned projected area A_f |n_f . a| (m^2)."""
    area = lat.beam_facet[beams] * (lat.thickness if lat.dim == 2 else 1.0)
    na = lat.beam_normal[beams, axis]
    jump = u[lat.beam_nodes[beams, 1], axis] - u[lat.beam_nodes[beams, 0], axis]
    return area * na * jump, area * np.abs(na)


def cover_widths(lat, frame, zones, u: np.ndarray, beams: np.ndarray, broken_event: np.ndarray,
                 event: int, force: float) -> np.ndarray:
    """Rows (COVER_COLUMNS) of every crack with a facet in a cover zone, per zone, at one state:
    u (N, nd) the displacement, ``beams`` the broken beams, ``broken_event`` (B,) the event each
    beam broke at (a crack's id is its first facet's event, as in cracks.csv)."""
    beams = np.asarray(beams, dtype=np.int64)
    if len(beams) == 0 or not zones:
        return np.zeros((0, len(COVER_COLUMNS)))
    labels = cluster(lat, beams)
    term, proj = facet_terms(lat, u, beams, frame.axis)
    y = lat.beam_centroid[beams, frame.depth]
    x = lat.beam_centroid[beams, frame.axis]
    rows = []
    for z in zones:
        a_z = frame.width * z.h_c_ef
        inside = z.contains(y)
        for c in np.unique(labels[inside]):
            m = inside & (labels == c)
            crack = int(broken_event[beams[labels == c]].min())
            p = proj[m]
            xc = float((p * x[m]).sum() / p.sum()) if p.sum() > 0 else float(x[m].mean())
            rows.append([event, force, crack, z.face, z.h_c_ef, xc, int(m.sum()),
                         float(p.sum() / a_z), float(term[m].sum() / a_z)])
    rows.sort(key=lambda r: (r[3], r[5]))
    return np.array(rows, dtype=np.float64).reshape(-1, len(COVER_COLUMNS))


def cover_stage(rows: np.ndarray, event: int, force: float, faces) -> list[list[float]]:
    """Per face, one row (COVER_STAGE_COLUMNS) from a state's ``cover_widths`` rows: the cracks
    crossing the bar (share >= CROSSING), their largest and mean width, the sum of every crack's
    width (the elongation the cracks give the cover zone, m), and the mean and largest spacing
    of the crossing cracks along the axis (nan with fewer than two)."""
    out = []
    for face in faces:
        r = rows[rows[:, 3] == face] if len(rows) else rows
        cross = r[r[:, 7] >= CROSSING] if len(r) else r
        gaps = np.diff(np.sort(cross[:, 5])) if len(cross) > 1 else np.zeros(0)
        w = cross[:, 8] if len(cross) else np.zeros(0)
        out.append([event, force, face, len(cross),
                    float(w.max()) if len(w) else np.nan, float(w.mean()) if len(w) else np.nan,
                    float(r[:, 8].sum()) if len(r) else 0.0,
                    float(gaps.mean()) if len(gaps) else np.nan, float(gaps.max()) if len(gaps) else np.nan])
    return out


def run_cover(out: str | Path, scene, e_c: float, events=None) -> tuple[np.ndarray, np.ndarray]:
    """``cover_widths`` and ``cover_stage`` rows of a finished run folder at its snapshots (or
    at the snapshot events ``events``): (rows, stage rows)."""
    from . import io
    from .cracks import member_frame
    from .model import BeamState
    from .results import read_curve, read_lattice, snapshot_files
    out = Path(out)
    lat, curve, files = read_lattice(out), read_curve(out), snapshot_files(out)
    lo, hi, _ = io.load_domain(out)
    frame = member_frame(scene, lo, hi)
    zones = cover_zones(scene, frame, e_c)
    force = dict(zip(curve[:, 0].astype(int).tolist(), curve[:, 3].tolist()))
    last = io.read_npz(files[max(files)])
    rows, stages = [], []
    for ev in sorted(files) if events is None else events:
        s = io.read_npz(files[ev])
        u = float(s["load_factor"]) * s["u1"]
        broken = np.flatnonzero(s["beam_state"] == BeamState.BROKEN)
        r = cover_widths(lat, frame, zones, u, broken, last["broken_event"], ev, force.get(ev, np.nan))
        rows.append(r)
        stages += cover_stage(r, ev, force.get(ev, np.nan), [z.face for z in zones])
    return (np.concatenate(rows) if rows else np.zeros((0, len(COVER_COLUMNS))),
            np.array(stages, dtype=np.float64).reshape(-1, len(COVER_STAGE_COLUMNS)))


def write_cover(out: str | Path, scene, e_c: float) -> Path:
    """Write OUT/crack_cover.csv (COVER_COLUMNS) and OUT/crack_cover_stages.csv
    (COVER_STAGE_COLUMNS) of a finished run folder, every snapshot; returns the first path."""
    from . import io
    from .cracks import measures_csv
    out = Path(out)
    rows, stages = run_cover(out, scene, e_c)
    io.atomic_write(out / "crack_cover.csv", measures_csv(rows, COVER_COLUMNS, ("event", "crack", "facets")))
    io.atomic_write(out / "crack_cover_stages.csv",
                    measures_csv(stages, COVER_STAGE_COLUMNS, ("event", "crossing")))
    return out / "crack_cover.csv"
