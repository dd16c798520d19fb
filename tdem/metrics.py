"""Measures of runs: envelopes, errors between two runs, crack spacing and count, broken-beam
statistics, the axial cracks of a member in tension. Pure numpy on arrays read by tdem.results.

A *run* (for compare and drift) is the dict of tdem.results.read_run: summary, curve (K, 5),
broken_event (B,), u1 (N, nd) of the last snapshot, wall and cpu seconds, stop (the scene's stop
displacement or None), cracks_n and cracks_s (tdem.metrics.crack_stats), timers.
"""
from __future__ import annotations

import math

import numpy as np

from .lattice import KIND_STEEL, axial_strain

GRID = 1001                  # points of the common displacement grid of envelope_l2
THROUGH_FRACTION = 0.5       # a tie crack is "through" when its facet area >= 0.5 A_c


def envelope(x: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The envelope of a saw-tooth curve: running maximum of the force against the running
    maximum of x (both (K,), same units as given). Monotone non-decreasing in both."""
    x, force = np.asarray(x, float), np.asarray(force, float)
    return np.maximum.accumulate(x), np.maximum.accumulate(force)


def curve_envelope(curve: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The envelope of a curve (K, 5) against the displacement, from the origin, repeated x
    collapsed to their largest force, so that it can be interpolated (np.interp) anywhere."""
    d, f = curve[:, 2], curve[:, 3]
    x = np.concatenate([[0.0], np.maximum.accumulate(d)])
    y = np.concatenate([[0.0], np.maximum.accumulate(f)])
    keep = np.r_[x[1:] != x[:-1], True]
    return x[keep], y[keep]


def stop_displacement(curve: np.ndarray, stop: float | None) -> float:
    """The displacement a run is compared up to: the scene's stop displacement when the run
    reached it, else the largest displacement it reached."""
    reach = float(np.max(curve[:, 2])) if len(curve) else 0.0
    return min(stop, reach) if stop is not None else reach


def peak_load(curve: np.ndarray, stop: float | None) -> float:
    """Peak load: the envelope at the stop displacement (= the largest force of the run for a
    run stopped otherwise, e.g. broken through). Scenes stopped at a displacement are so compared
    at the same displacement, not at their (event-dependent) overshoot of the stop."""
    x, y = curve_envelope(curve)
    return float(np.interp(stop_displacement(curve, stop), x, y))


def envelope_l2(curve: np.ndarray, ref: np.ndarray, stop: float | None) -> float:
    """Relative L2 error of the envelope on a common grid of GRID points over [0, D], D the
    smaller of the two runs' compared displacements: ||e - e_ref||_2 / ||e_ref||_2."""
    dmax = min(stop_displacement(curve, stop), stop_displacement(ref, stop))
    grid = np.linspace(0.0, dmax, GRID)
    a = np.interp(grid, *curve_envelope(curve))
    b = np.interp(grid, *curve_envelope(ref))
    return float(np.linalg.norm(a - b) / (np.linalg.norm(b) or 1.0))


def work(curve: np.ndarray, stop: float | None, drop: float | None = 0.1) -> float:
    """Work of fracture: the external work along the saw-tooth path up to the stop (J).

    Between events the stiffness is constant, so the path from event k-1 to event k runs on the
    secant K_k = F_k / d_k from d_{k-1} to d_k (the drop at d_{k-1} does no work):
    W = sum_k F_k / d_k (d_k^2 - d_{k-1}^2) / 2, d_0 = 0 (= the sum of the energies released by
    the breaks, each >= 0). A run stopped at a displacement D is cut at D on its last secant.
    A run without a stop displacement (the plate, run to break-through) is cut at the first event
    after the peak whose force is below ``drop`` x the peak (the stop rule stop_force_drop = drop
    applied after the fact); drop None: to break-through, where the last ligament's breaks at
    large displacement dominate the sum (see the report).
    """
    d, f = curve[:, 2], curve[:, 3]
    if len(d) == 0:
        return 0.0
    d, f = d.copy(), f.copy()
    if stop is None and drop is not None:
        k = int(np.argmax(f))
        below = np.flatnonzero(f[k:] < drop * f[k])
        if len(below):
            d, f = d[: k + below[0] + 1], f[: k + below[0] + 1]
    if stop is not None and d[-1] >= stop and (len(d) == 1 or d[:-1].max() < stop):
        f[-1] = f[-1] / d[-1] * stop          # same secant, cut at the stop
        d[-1] = stop
    k = np.divide(f, d, out=np.zeros_like(f), where=d != 0)
    prev = np.concatenate([[0.0], d[:-1]])
    return float(np.sum(0.5 * k * (d ** 2 - prev ** 2)))


def broken_at(curve: np.ndarray, broken_event: np.ndarray, x: float | None) -> np.ndarray:
    """Beams broken at (running-max) displacement <= x; x None: every beam broken in the run."""
    if x is None:
        return np.flatnonzero(broken_event > 0)
    runmax = np.maximum.accumulate(curve[:, 2])
    ok_events = curve[runmax <= x, 0].astype(np.int64)
    return np.flatnonzero(np.isin(broken_event, ok_events) & (broken_event > 0))


def jaccard(a: np.ndarray, b: np.ndarray) -> float:
    union = len(np.union1d(a, b))
    return 1.0 if union == 0 else len(np.intersect1d(a, b)) / union


def crack_stats(cracks: np.ndarray, section: float, fraction: float) -> tuple[int, float]:
    """(count, mean spacing in m) of the macro-cracks of the last snapshot of cracks.csv whose
    projected area (area * |n_x|) reaches ``fraction`` of the cross-section; the spacing is the
    mean gap between the sorted x-centroids (nan with fewer than two cracks)."""
    if len(cracks) == 0:
        return 0, math.nan
    last = cracks[cracks[:, 0] == cracks[:, 0].max()]
    big = last[last[:, 3] * np.abs(last[:, 9]) >= fraction * section]
    cx = np.sort(big[:, 6])
    return len(big), float(np.mean(np.diff(cx))) if len(cx) > 1 else math.nan


def rel(a: float, b: float) -> float:
    """Relative error |a - b| / |b| (nan when b is 0 or either is nan)."""
    if b == 0 or not (math.isfinite(a) and math.isfinite(b)):
        return math.nan if not (a == b) else 0.0
    return abs(a - b) / abs(b)


def compare(run: dict, ref: dict) -> dict:
    """Every error of ``run`` against ``ref`` (same scene, another knob setting)."""
    stop = run["stop"]
    pa, pb = peak_load(run["curve"], stop), peak_load(ref["curve"], stop)
    wa, wb = work(run["curve"], stop), work(ref["curve"], stop)
    if stop is not None:
        dmax = min(stop_displacement(run["curve"], stop), stop_displacement(ref["curve"], stop))
        j_stop = jaccard(broken_at(run["curve"], run["broken_event"], dmax),
                         broken_at(ref["curve"], ref["broken_event"], dmax))
        j_half = jaccard(broken_at(run["curve"], run["broken_event"], dmax / 2),
                         broken_at(ref["curve"], ref["broken_event"], dmax / 2))
    else:   # broken through: the final sets; midway: at the (smaller) peak displacement
        j_stop = jaccard(broken_at(run["curve"], run["broken_event"], None),
                         broken_at(ref["curve"], ref["broken_event"], None))
        dpk = min(run["summary"]["displacement_at_peak"], ref["summary"]["displacement_at_peak"])
        j_half = jaccard(broken_at(run["curve"], run["broken_event"], dpk),
                         broken_at(ref["curve"], ref["broken_event"], dpk))
    na, sa = run["cracks_n"], run["cracks_s"]
    nb, sb = ref["cracks_n"], ref["cracks_s"]
    out = {
        "peak": rel(pa, pb), "peak_value": pa, "envelope_l2": envelope_l2(run["curve"], ref["curve"], stop),
        "work": rel(wa, wb), "work_value": wa,
        "jaccard_half": j_half, "jaccard_stop": j_stop,
        "cracks": na, "cracks_ref": nb, "cracks_err": rel(na, nb) if nb else (0.0 if na == nb else math.nan),
        "spacing": sa, "spacing_ref": sb,
        "spacing_err": rel(sa, sb) if math.isfinite(sb) else (0.0 if not math.isfinite(sa) else math.nan),
        "events": run["summary"]["events"], "broken_beams": run["summary"]["broken_beams"],
        "multi_events": int(np.sum(np.bincount(run["broken_event"][run["broken_event"] > 0]) > 1)),
        "wall": run["wall"], "wall_ref": ref["wall"],
        "speedup_wall": ref["wall"] / run["wall"], "speedup_cpu": ref["cpu"] / run["cpu"],
        "speedup_solves": ref["summary"]["events"] / max(run["summary"]["events"], 1),
    }
    # every error as a fraction, for the "< 1 %" verdicts (nan counts as a failure)
    # the first event that broke 2+ beams: how many of its beams the reference never breaks
    be = run["broken_event"]
    cnt = np.bincount(be[be > 0]) if np.any(be > 0) else np.zeros(1, int)
    multi = np.flatnonzero(cnt > 1)
    if len(multi):
        first = np.flatnonzero(be == multi[0])
        out["first_batch"] = {"event": int(multi[0]), "beams": first.tolist(),
                              "never_in_ref": int(np.sum(ref["broken_event"][first] <= 0))}
    else:
        out["first_batch"] = None
    out["errors"] = {"peak": out["peak"], "envelope L2": out["envelope_l2"], "work": out["work"],
                     "1 - Jaccard": 1.0 - j_stop, "crack count": out["cracks_err"],
                     "crack spacing": out["spacing_err"]}
    return out


def drift(run: dict, ref: dict) -> dict:
    """Drift metrics of a refactorization policy against ref (refactor_every = 1)."""
    a, b = run["curve"], ref["curve"]
    n = min(len(a), len(b))
    same = np.flatnonzero(a[:n, 4] != b[:n, 4])
    first_diff = int(same[0]) + 1 if len(same) else 0          # 0: same beam at every event
    m = first_diff - 1 if first_diff else n
    lam = float(np.max(np.abs(a[:m, 1] - b[:m, 1]) / np.abs(b[:m, 1]))) if m else 0.0
    u = math.nan
    if len(a) == len(b) and run["u1"].shape == ref["u1"].shape and not first_diff:
        u = float(np.linalg.norm(run["u1"] - ref["u1"]) / np.linalg.norm(ref["u1"]))
    c = compare(run, ref)
    return {"lambda_max_rel": lam, "u1_rel": u, "first_different_event": first_diff,
            "same_length": len(a) == len(b), "peak": c["peak"], "envelope_l2": c["envelope_l2"],
            "jaccard_stop": c["jaccard_stop"], "events": run["summary"]["events"],
            "refactorizations": run["summary"]["refactorizations"],
            "max_residual": run["summary"]["max_residual"], "wall": run["wall"],
            "refactor_s": run["timers"].get("refactor", 0.0),
            "speedup_wall": ref["wall"] / run["wall"]}


def finite_run(run: dict) -> bool:
    """No NaN or inf anywhere in curve.csv, the summary's numbers, the final u1."""
    nums = [v for v in run["summary"].values() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    return bool(np.all(np.isfinite(run["curve"])) and all(math.isfinite(v) for v in nums)
                and np.all(np.isfinite(run["u1"])))


def first_jump(force: np.ndarray, drop: float = 0.2) -> int:
    """Index of the first event whose force falls below (1 - drop) x the running maximum."""
    hit = np.flatnonzero(force < (1 - drop) * np.maximum.accumulate(force))
    return int(hit[0]) if len(hit) else len(force) - 1


def steel_stress(lat, u: np.ndarray, e_s: float) -> np.ndarray:
    """Axial stress (Pa) of every steel beam at displacement u."""
    steel = np.flatnonzero(lat.beam_kind == KIND_STEEL)
    return e_s * axial_strain(u, lat.beam_nodes[steel], lat.beam_normal[steel], lat.beam_length[steel])


def axial_cracks(lat, u: np.ndarray, eps_ref_max: float, w_min: float = 2e-5,
                 merge_gaps: int | None = None):
    """Transverse cracks of a member pulled along x, from the jumps of the mean axial
    displacement between consecutive grid layers (concrete particles only).

    The excess of each gap over the elastic stretch, e_k = dU_k - eps_ref dX_k (eps_ref: the
    smallest gap strain, at most ``eps_ref_max``), is split at its local minima; every local
    maximum with e_k >= w_min is one crack, its width the sum of e over its gaps (the crack
    meanders over about one cell, so one crack spreads over two or three gaps); two neighbouring
    maxima whose valley keeps at least half of the lower one are one crack.

    ``merge_gaps`` (None: the rule above): merge only maxima at most that many gaps apart (2: a
    crack spread over three gaps stays one, cracks three cells apart always stay two, so a
    baseline raised by diffuse breaking between cracks does not merge them), and split a valley
    gap shared by two cracks evenly between them.

    Returns (x of each crack (m), width (m), per-gap excess (m), gap midpoints (m)).
    """
    layer = lat.cell_index[:, 0]
    conc = lat.particle_bar < 0
    ks = np.unique(layer)
    xl = np.array([lat.points[(layer == k) & conc, 0].mean() for k in ks])
    ul = np.array([u[(layer == k) & conc, 0].mean() for k in ks])
    du, dx = np.diff(ul), np.diff(xl)
    eps_ref = min(float(np.min(du / dx)), eps_ref_max)
    e = np.maximum(du - eps_ref * dx, 0.0)
    mid = 0.5 * (xl[1:] + xl[:-1])
    peaks = [k for k in range(len(e)) if e[k] >= w_min and (k == 0 or e[k] >= e[k - 1])
             and (k == len(e) - 1 or e[k] > e[k + 1])]
    segs = []
    for p in peaks:
        a = p
        while a > 0 and e[a - 1] < e[a] and e[a - 1] > 0:
            a -= 1
        b = p
        while b < len(e) - 1 and e[b + 1] <= e[b] and e[b + 1] > 0:
            b += 1
        segs.append([a, b, e[p], p])
    merged = []                      # neighbours with a shallow valley (>= half the lower peak): one crack
    for s in segs:
        near = merge_gaps is None or (merged and s[3] - merged[-1][3] <= merge_gaps)
        if merged and near and s[0] <= merged[-1][1] + 1 and \
                min(e[merged[-1][1]], e[s[0]]) >= 0.5 * min(merged[-1][2], s[2]):
            merged[-1] = [merged[-1][0], s[1], max(merged[-1][2], s[2]), s[3]]
        else:
            merged.append(s)
    xs, ws = _crack_sums(e, mid, merged, shared=merge_gaps is not None)
    return np.asarray(xs), np.asarray(ws), e, mid


def _crack_sums(e: np.ndarray, mid: np.ndarray, segs: list, shared: bool):
    """Width (sum of the excess over a crack's gaps) and excess-weighted position of each crack;
    with ``shared``, a gap covered by k cracks gives each of them 1/k of its excess."""
    cover = np.zeros(len(e))
    for a, b, *_ in segs:
        cover[a:b + 1] += 1
    share = e / np.maximum(cover, 1) if shared else e
    xs, ws = [], []
    for a, b, *_ in segs:
        seg = slice(a, b + 1)
        ws.append(float(share[seg].sum()))
        xs.append(float(np.average(mid[seg], weights=share[seg])))
    return xs, ws


def track_cracks(snaps: list[tuple[int, float, np.ndarray, np.ndarray]], tol: float):
    """Follow the final cracks back over the snapshots (nearest crack within ``tol`` m).

    snaps: (event, force, xs, ws) per snapshot, ascending. Returns a list, by order of
    appearance, of dicts: x (final), appeared (event), width (per snapshot), force, event.
    """
    xs_final = snaps[-1][2]
    widths = np.zeros((len(xs_final), len(snaps)))
    for j, (_, _, xs, ws) in enumerate(snaps):
        if not len(xs):
            continue
        d = np.abs(xs_final[:, None] - xs[None, :])
        for _ in range(min(d.shape)):            # nearest pairs first, each crack used once
            a, b = np.unravel_index(np.argmin(d), d.shape)
            if d[a, b] > tol:
                break
            widths[a, j] = ws[b]
            d[a, :], d[:, b] = np.inf, np.inf
    out = []
    for x, w in zip(xs_final, widths):
        first = int(np.flatnonzero(w > 0)[0]) if np.any(w > 0) else len(w) - 1
        out.append({"x": float(x), "appeared": snaps[first][0], "width": w})
    out.sort(key=lambda r: (r["appeared"], r["x"]))
    return out


def through_cracks(rows: np.ndarray, a_c: float, fraction: float = THROUGH_FRACTION,
                   min_nx: float = 0.7) -> np.ndarray:
    """Rows of cracks.csv that are transverse cracks through the tie: area >= fraction A_c and
    mean normal within ~45 degrees of the axis."""
    return rows[(rows[:, 3] >= fraction * a_c) & (np.abs(rows[:, 9]) >= min_nx)]



# ---------------------------------------------------------------- a member's cross-section
def cut_beams(lat, x_cut: float, alive: np.ndarray) -> np.ndarray:
    """Unbroken beams whose two nuclei lie on either side of the plane x = x_cut (2D)."""
    xi, xj = lat.points[lat.beam_nodes[:, 0], 0], lat.points[lat.beam_nodes[:, 1], 0]
    return np.flatnonzero(((xi - x_cut) * (xj - x_cut) < 0) & alive)


def section_moments(lat, ea, ei, u: np.ndarray, beams: np.ndarray, about) -> np.ndarray:
    """z-moment (N m) about the point ``about`` that each beam crossing a vertical cut applies to
    the part left of the cut: its end force and end couple on its left particle (2D).

    ea, ei: (B,) current section stiffnesses (the secant EA of yielded steel); u: (N, 3)
    displacements. Their sum balances the moment of the left part's external forces; for a
    beam on supports it is the bending moment at the cut, sagging positive.
    """
    from .beams import element_matrices
    i, j = lat.beam_nodes[beams, 0], lat.beam_nodes[beams, 1]
    k = element_matrices(2, lat.beam_normal[beams], lat.beam_length[beams], ea[beams], ei[beams],
                         np.zeros(len(beams)))
    f = -np.einsum("bij,bj->bi", k, np.hstack([u[i], u[j]]))
    left_i = lat.points[i, 0] < lat.points[j, 0]
    fl = np.where(left_i[:, None], f[:, :3], f[:, 3:])
    r = lat.points[np.where(left_i, i, j)] - np.asarray(about, float)
    return r[:, 0] * fl[:, 1] - r[:, 1] * fl[:, 0] + fl[:, 2]


def axial_forces(lat, ea, u: np.ndarray, beams: np.ndarray) -> np.ndarray:
    """Axial force (N, tension positive) of each of ``beams`` at displacement u."""
    i, j = lat.beam_nodes[beams, 0], lat.beam_nodes[beams, 1]
    d = lat.points.shape[1]
    eps = np.einsum("ij,ij->i", u[j, :d] - u[i, :d], lat.beam_normal[beams]) / lat.beam_length[beams]
    return ea[beams] * eps


# ---------------------------------------------------------------- a tie's cracks over seeds
def spacing_stats(xs: np.ndarray) -> tuple[int, float, float]:
    """(number of cracks, mean and largest spacing between neighbouring cracks (m)); the
    spacings are nan with fewer than two cracks."""
    gaps = np.diff(np.sort(np.asarray(xs, float)))
    if not len(gaps):
        return len(xs), math.nan, math.nan
    return len(xs), float(gaps.mean()), float(gaps.max())


def off_axis_share(normals: np.ndarray, axis: int = 0, angle: float = 45.0) -> float:
    """Share of the beams (unit axes, (M, d)) that lie more than ``angle`` degrees off the
    coordinate axis ``axis``; nan for no beam."""
    if not len(normals):
        return math.nan
    return float(np.mean(np.abs(normals[:, axis]) < np.cos(np.radians(angle))))


def nearest(values: np.ndarray, target: float) -> int:
    """Index of the value nearest to target (the first of equals)."""
    return int(np.argmin(np.abs(np.asarray(values, float) - target)))


def max_rel_diff(old: np.ndarray, new: np.ndarray) -> float:
    """max_k |new_k - old_k| / |old_k| over the entries with old_k != 0 (0 when there are none)."""
    nz = old != 0
    return float(np.max(np.abs(new[nz] - old[nz]) / np.abs(old[nz]), initial=0.0))


def mean_sd(values) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof = 1; nan for one value) of the finite values."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if not len(v):
        return math.nan, math.nan
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else math.nan


def tie_stage(lat, u: np.ndarray, eps_ref_max: float) -> dict:
    """Cracks of a tie pulled along x at displacement u (axial_cracks, maxima more than two gaps
    apart never merged): count, mean and largest spacing (m), mean and largest width (m), crack
    positions and spacings."""
    xs, ws, _, _ = axial_cracks(lat, u, eps_ref_max, merge_gaps=2)
    n, s_mean, s_max = spacing_stats(xs)
    return {"n": n, "s_mean": s_mean, "s_max": s_max,
            "w_mean": float(ws.mean()) if n else 0.0, "w_max": float(ws.max()) if n else 0.0,
            "x": np.sort(xs), "spacings": np.diff(np.sort(xs))}


# ---------------------------------------------------------------- serviceability (docs/engineering.md)
def bar_stress(bar, strain: np.ndarray) -> np.ndarray:
    """Stress (Pa) of a bar at axial strains: E eps, bilinear beyond f_y (E_h after it)."""
    sigma = bar.E * np.asarray(strain, float)
    if bar.f_y is None:
        return sigma
    eps_y = bar.f_y / bar.E
    over = np.abs(strain) > eps_y
    return np.where(over, np.sign(strain) * (bar.f_y + bar.E_h * (np.abs(strain) - eps_y)), sigma)


def steel_stress_of_bars(scene, lat, u: np.ndarray, bars) -> float:
    """The largest tensile stress (Pa) in the steel beams of ``bars`` (rebar indices) at u."""
    top = 0.0
    for k in bars:
        sel = np.flatnonzero((lat.beam_kind == KIND_STEEL) & (lat.beam_bar == k))
        if len(sel):
            eps = axial_strain(u, lat.beam_nodes[sel], lat.beam_normal[sel], lat.beam_length[sel])
            top = max(top, float(bar_stress(scene.rebars[k], eps).max()))
    return top


def tension_reinforcement(scene, frame, e_c: float) -> dict | None:
    """The bars EC2 7.3.4 counts, from the tension face (frame.faces[0] where both faces are in
    tension): the longitudinal bars in the tension half give d (their area-weighted distance
    from the compression face); in bending the cracked section's neutral axis x
    (tdem.references.Section.cracked: all longitudinal bars, elastic steel); h_c,ef; the bars
    within h_c,ef of the face give A_s, rho_eff = A_s / (b h_c,ef), phi_eq (EC2 7.12) and the
    cover c (face to the nearest bar's surface). None without longitudinal bars in the
    tension half."""
    from .cracks import longitudinal_bars
    from .references import Section, ec2_effective_height, ec2_equivalent_diameter
    from .scene import bar_area
    face, h = frame.faces[0], frame.h
    bars = [(k, abs(y - face)) for k, y in longitudinal_bars(scene, frame.axis, frame.depth, frame.band)]
    half = [(k, z) for k, z in bars if z <= h / 2]
    if not half:
        return None
    area = {k: bar_area(scene.rebars[k].diameter) for k, _ in bars}
    d = h - sum(area[k] * z for k, z in half) / sum(area[k] for k, _ in half)
    x = None
    if frame.bending:
        e_s = scene.rebars[half[0][0]].E
        x = Section(frame.width, h, e_c, 0.2, e_s, tuple((z, area[k]) for k, z in bars)).cracked()[0]
    h_ef = ec2_effective_height(h, d, x)
    inside = [(k, z) for k, z in half if z <= h_ef] or [min(half, key=lambda b: b[1])]
    a_s = sum(area[k] for k, _ in inside)
    return {"bars": [k for k, _ in inside], "d": d, "x": x, "h_c_ef": h_ef, "A_s": a_s,
            "rho_eff": a_s / (frame.width * h_ef),
            "phi": ec2_equivalent_diameter([scene.rebars[k].diameter for k, _ in inside]),
            "cover": min(z - scene.rebars[k].diameter / 2 for k, z in inside)}


def code_checks(scene, frame, lat, u: np.ndarray, f_ct: float, e_c: float) -> dict | None:
    """EC2 s_r,max and w_k, MC2010 2 l_s,max and w_d at the state u (m), with sigma_s the
    largest tensile stress of the tension bars there (the stress at a crack) and the section
    values of ``tension_reinforcement``; None without tension bars."""
    from .references import code_crack_widths
    steel = tension_reinforcement(scene, frame, e_c)
    if steel is None:
        return None
    e_s = scene.rebars[steel["bars"][0]].E
    sigma = steel_stress_of_bars(scene, lat, u, steel["bars"])
    widths = code_crack_widths(sigma, steel["cover"], steel["phi"], f_ct, steel["rho_eff"],
                               e_s / e_c, e_s, frame.bending)
    steel.pop("bars")
    return {"sigma_s": sigma, **steel, "f_ct": f_ct, "E_c": e_c, "E_s": e_s, **widths}
