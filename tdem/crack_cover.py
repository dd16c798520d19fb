"""Crack widths in the bars' cover zone, EC2's w, measured without a width threshold.

The cover zone Z of a tension face is the layer of EC2's effective tension area, h_c,ef deep
from that face, over the whole width (EC2 7.3.2 (3) with the cracked section's neutral axis in
bending, tdem.metrics.tension_reinforcement). Each broken facet f with its centroid in Z
carries an opening across the member's axis a, its share of the displacement jump of Z's
cross-section:

    o_f = (1 / A_Z) A_f (n_f . a) ((u_j - u_i) . a)

A_f the facet's area (2D: length x thickness), n_f its unit normal from particle i to j, u the
particles' translations, A_Z = width x h_c,ef. A surface that separates Z along a plane across
the axis with an opening w has o_f summing to w exactly (the facets between two sets of cells
project onto the plane once: their signed projected areas sum to A_Z); intact facets, the
concrete's elastic stretch between cracks, do not count.

The cracks are read off the opening profile along the axis: each facet goes to the gap between
the two layers of cells (cell_index along a, mean position of each layer) its centroid lies
in, the gap's opening o_k being the sum of its facets' o_f. Every local maximum of o_k is one
crack, its basin running down from the maximum on both sides while the profile falls and the
gaps hold broken facets (a valley gap between two basins is shared evenly; a gap without a
broken facet ends a basin). A crack's width is the sum of o_k over its basin: no width
threshold, and broken facets joined along the bar (one connected cluster of facets from end to
end) still read as the separate cracks the profile shows. Its ``share`` is the unsigned
projected area of its facets over A_Z (1 for a crack through the whole zone, more where the
surface folds); a crack *crosses the bar* when its share is at least 0.5, i.e. it separates at
least half of the cover zone, a geometric rule. docs/engineering.md gives the definition,
docs/outputs.md the file crack_cover.csv.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np


COVER_COLUMNS = ("event", "force_N", "crack", "face_m", "h_c_ef_m", "x_m", "facets", "share",
                 "w_m")
COVER_STAGE_COLUMNS = ("event", "force_N", "face_m", "crossing", "w_max_m", "w_mean_m",
                       "w_sum_m", "s_mean_m", "s_max_m")
CROSSING = 0.5               # share of the cover zone a crack separates to cross the bar
SHUFFLES = 200               # random gap orders of shuffled_spacing
RESOLVED_P = 0.05            # a spacing at p below it differs from its shuffled profile's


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


def layer_gaps(lat, axis: int) -> np.ndarray:
    """Mean position along ``axis`` of each layer of cells (cell_index along it, steel nodes
    left out), ascending: the gap k of the opening profile lies between entries k and k + 1."""
    from .bond import steel_nodes
    cells = ~steel_nodes(lat)
    layer = lat.cell_index[cells, axis]
    ks, inv = np.unique(layer, return_inverse=True)
    return np.bincount(inv, weights=lat.points[cells, axis]) / np.bincount(inv)


def basins(profile: np.ndarray, held: np.ndarray) -> np.ndarray:
    """(C, K) weights of each gap in each crack of an opening profile (K,): one crack per local
    maximum (the right end of a plateau), over the gaps its slopes fall or stay level through
    (``held``: the gap has a broken facet; an empty gap ends a slope): every held gap is in a
    crack, and a gap reached from both sides weighs 1/2 in each."""
    o, k_n = np.where(held, profile, -np.inf), len(profile)
    peaks = [k for k in range(k_n) if held[k] and (k == 0 or o[k] >= o[k - 1])
             and (k == k_n - 1 or o[k] > o[k + 1])]
    w = np.zeros((len(peaks), k_n))
    for c, p in enumerate(peaks):
        a = p
        while a > 0 and held[a - 1] and o[a - 1] <= o[a]:
            a -= 1
        b = p
        while b < k_n - 1 and held[b + 1] and o[b + 1] <= o[b]:
            b += 1
        w[c, a:b + 1] = 1.0
    return w / np.maximum(w.sum(axis=0), 1.0)


def opening_profile(lat, frame, zone: CoverZone, u: np.ndarray, beams: np.ndarray,
                    layers: np.ndarray | None = None) -> dict:
    """The opening profile of one cover zone along the axis at one state (u (N, nd), ``beams``
    the broken beams): per gap between layers of cells (``layers``: layer_gaps), its opening
    o_k (m), the unsigned projected area of its facets over A_Z ("share"), their count
    ("count"), the gap's midpoint ("mid", m), and ("gap", "beams") each facet in the zone with
    its gap."""
    beams = np.asarray(beams, dtype=np.int64)
    layers = layer_gaps(lat, frame.axis) if layers is None else layers
    k_n = max(len(layers) - 1, 1)
    m = zone.contains(lat.beam_centroid[beams, frame.depth])
    beams = beams[m]
    term, proj = facet_terms(lat, u, beams, frame.axis)
    x = lat.beam_centroid[beams, frame.axis]
    g = np.clip(np.searchsorted(layers, x) - 1, 0, k_n - 1)
    a_z = frame.width * zone.h_c_ef
    return {"o": np.bincount(g, weights=term, minlength=k_n) / a_z,
            "share": np.bincount(g, weights=proj, minlength=k_n) / a_z,
            "count": np.bincount(g, minlength=k_n), "gap": g, "beams": beams,
            "mid": 0.5 * (layers[1:] + layers[:-1]) if len(layers) > 1 else layers}


def profile_cv(o: np.ndarray) -> float:
    """Coefficient of variation (sd / mean) of an opening profile: about 0 where every gap opens
    alike (no separate cracks), about sqrt(s / g - 1) for cracks s apart, each in one gap of g
    (nan for a profile with no opening)."""
    mean = float(np.mean(o)) if len(o) else 0.0
    return float(np.std(o) / mean) if mean > 0 else float("nan")


def profile_spacing(pr: dict, order: np.ndarray | None = None) -> float:
    """Mean spacing (m) of the crossing cracks of an opening profile (opening_profile), its gaps
    taken in ``order`` (None: as they lie; a crack's position is then its peak gap's midpoint);
    nan with fewer than two crossing cracks."""
    idx = np.arange(len(pr["o"])) if order is None else order
    w = basins(pr["o"][idx], pr["count"][idx] > 0)
    cross = w @ pr["share"][idx] >= CROSSING
    peaks = np.sort(pr["mid"][np.argmax(w[cross], axis=1)]) if cross.any() else np.zeros(0)
    return float(np.diff(peaks).mean()) if len(peaks) > 1 else float("nan")


def shuffled_spacing(pr: dict, draws: int = SHUFFLES, seed: int = 0) -> tuple[float, float]:
    """The crossing cracks' mean spacing (m) of an opening profile whose gaps are put in random
    order (mean over ``draws`` orders, a fixed seed): what a profile with the same openings and
    no spatial structure reads; and the two-sided permutation p-value of the profile's own
    spacing against those orders ((1 + the orders at least as far from their mean) /
    (1 + draws)). A spacing with p >= RESOLVED_P is the basins' own, not cracks the lattice
    resolves. (nan, nan) where fewer than two cracks cross."""
    rng = np.random.default_rng(seed)
    got = np.array([profile_spacing(pr, rng.permutation(len(pr["o"]))) for _ in range(draws)])
    got, own = got[np.isfinite(got)], profile_spacing(pr)
    if not len(got) or own != own:
        return float("nan"), float("nan")
    m = float(got.mean())
    return m, float((1 + np.sum(np.abs(got - m) >= abs(own - m))) / (1 + len(got)))


def profile_checks(lat, frame, zones, u: np.ndarray, beams: np.ndarray) -> dict:
    """Whether the zones' opening profiles at one state resolve cracks (means over the zones):
    their sd / mean ("cv"), the crossing cracks' spacing with the gaps shuffled ("s_null", m;
    shuffled_spacing) and the share of the zones whose own spacing differs from it at
    p < RESOLVED_P ("resolved")."""
    profiles = [opening_profile(lat, frame, z, u, beams) for z in zones]
    null = np.array([shuffled_spacing(p) for p in profiles]).reshape(-1, 2)
    return {"cv": float(np.mean([profile_cv(p["o"]) for p in profiles])) if profiles else float("nan"),
            "s_null": float(np.nanmean(null[:, 0])) if np.isfinite(null[:, 0]).any() else float("nan"),
            "resolved": float(np.mean(null[:, 1] < RESOLVED_P)) if len(null) else float("nan")}


def cover_widths(lat, frame, zones, u: np.ndarray, beams: np.ndarray, broken_event: np.ndarray,
                 event: int, force: float) -> np.ndarray:
    """Rows (COVER_COLUMNS) of every crack of the opening profile of each cover zone at one
    state: u (N, nd) the displacement, ``beams`` the broken beams, ``broken_event`` (B,) the
    event each beam broke at (a crack's id is the first event among its facets)."""
    beams = np.asarray(beams, dtype=np.int64)
    if len(beams) == 0 or not zones:
        return np.zeros((0, len(COVER_COLUMNS)))
    layers = layer_gaps(lat, frame.axis)
    rows = []
    for z in zones:
        pr = opening_profile(lat, frame, z, u, beams, layers)
        if not len(pr["beams"]):
            continue
        ev = np.full(len(pr["o"]), np.iinfo(np.int64).max)
        np.minimum.at(ev, pr["gap"], broken_event[pr["beams"]])
        for wc in basins(pr["o"], pr["count"] > 0):
            share = float(wc @ pr["share"])
            pos = wc * np.maximum(pr["o"], 0.0)
            xc = float(pos @ pr["mid"] / pos.sum()) if pos.sum() > 0 else float(pr["mid"][np.argmax(wc)])
            rows.append([event, force, int(ev[wc > 0].min()), z.face, z.h_c_ef, xc,
                         int(pr["count"][wc > 0].sum()), share, float(wc @ pr["o"])])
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
