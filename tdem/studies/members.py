"""Members against the codes: a tie's cracks over seeds against Eurocode 2 and Model Code 2010,
read back from finished run folders, and the numbers of their reports.

Plain numpy on what tdem.results reads; the formulas are tdem.references, the crack measures
tdem.metrics. Forces are taken from the envelope of the saw-tooth curve only.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .. import io, metrics, references
from ..figures import agg_figure, save_png
from ..model import BeamState
from ..results import read_curve, read_lattice, snapshot_files
from ..scene import bar_area

STRAINS = (0.5e-3, 1.0e-3, 1.5e-3)        # mean strains of the tie's stages
OFF_AXIS = 45.0                           # degrees: a broken beam "off the axis"


def tie_references(scene, e_c: float, f_t: float) -> dict:
    """Eurocode 2 (7.3.4) and Model Code 2010 of a box tie along x with two symmetric bar layers:
    cover c to the bar surface, h_c,ef = min(2.5 (h - d), h / 2) per face, rho_eff = A_s / A_c,eff;
    s_r,max, its mean s_r,max / 1.7, l_s,max and 2 l_s,max; the first-cracking force
    f_t (A_c + (n - 1) A_s) with A_c the gross section."""
    length, width, thick = scene.geometry.box
    phi = scene.rebars[0].diameter
    z_bar = float(min(b.points[0][2] for b in scene.rebars))
    a_s = sum(bar_area(b.diameter) for b in scene.rebars)
    cover, e_s = z_bar - phi / 2, scene.rebars[0].E
    rho = a_s / (2 * min(2.5 * z_bar, thick / 2) * width)
    s_rmax = references.ec2_crack_spacing(cover, phi, rho)
    l_s = references.mc2010_transfer_length(cover, phi, rho)
    return {"L": length, "A_c": width * thick, "A_s": a_s, "E_s": e_s, "E_c": e_c, "f_t": f_t,
            "cover": cover, "phi": phi, "rho_eff": rho, "alpha_e": e_s / e_c,
            "s_rmax": s_rmax, "s_rm": s_rmax / 1.7, "l_smax": l_s, "mc_smax": 2 * l_s,
            "F_tr": f_t * (width * thick + (e_s / e_c - 1) * a_s)}


def code_widths(ref: dict, force: float) -> tuple[float, float]:
    """EC2 w_k and MC2010 w_d (m) at the steel stress of a crack, sigma_s = force / A_s."""
    args = (force / ref["A_s"], ref["cover"], ref["phi"], ref["f_t"], ref["rho_eff"],
            ref["alpha_e"], ref["E_s"])
    return float(references.ec2_crack_width(*args)), float(references.mc2010_crack_width(*args))


def first_cracking(curve: np.ndarray) -> float:
    """The envelope's force before the first jump (a 20 % drop): the first cracking force (N)."""
    return float(curve[: metrics.first_jump(curve[:, 3]), 3].max())


def tie_stage_at(lat, curve: np.ndarray, files: dict, strain: float, ref: dict, cover=None) -> dict:
    """The tie's cracks at the snapshot whose mean strain (displacement / L) is nearest to
    ``strain``: tdem.metrics.tie_stage, the envelope's force at that displacement, the share of
    the broken beams more than 45 degrees off the axis, and the code widths at the steel stress
    of that state (the snapshot's own force: its widths and its force belong together). With
    ``cover`` (a (frame, zones) pair of tdem.crack_cover), also the cracks' widths in the bars'
    cover zones, no width threshold: the cracks crossing the bars ("n_cover", both faces
    counted), their mean spacing ("s_cover", m), the largest and mean width ("w_cover_max",
    "w_cover_mean", m), and the coefficient of variation of the zones' opening profiles
    ("cv_cover", mean over the zones: near 0 where every gap opens alike) and the crossing
    cracks' mean spacing of the same profiles with their gaps shuffled ("s_cover_null", m:
    tdem.crack_cover.shuffled_spacing, what a profile without spatial structure reads) with the
    share of the zones whose own spacing differs from it at p < 0.05 ("resolved"; tdem.crack_cover.profile_checks)."""
    disp = dict(zip(curve[:, 0].astype(int).tolist(), curve[:, 2].tolist()))
    force = dict(zip(curve[:, 0].astype(int).tolist(), curve[:, 3].tolist()))
    ev = snapshot_near(curve, files, strain, ref["L"])
    s = io.read_npz(files[ev])
    u = float(s["load_factor"]) * s["u1"]
    st = metrics.tie_stage(lat, u, ref["f_t"] / ref["E_c"])
    x_env, f_env = metrics.curve_envelope(curve)
    broken = np.flatnonzero(s["beam_state"] == BeamState.BROKEN)
    w_k, w_d = code_widths(ref, force[ev])
    return {**st, "event": ev, "strain": disp[ev] / ref["L"], "force": force[ev],
            "k_t": tension_stiffening(ref, force[ev], disp[ev] / ref["L"]),
            "deps_ec2": float(references.ec2_strain_difference(force[ev] / ref["A_s"], ref["f_t"],
                                                               ref["rho_eff"], ref["alpha_e"], ref["E_s"])),
            "envelope": float(np.interp(disp[ev], x_env, f_env)), "w_k": w_k, "w_d": w_d,
            "broken": len(broken), "off_axis": metrics.off_axis_share(lat.beam_normal[broken], 0, OFF_AXIS),
            **(_cover_stage(lat, cover, u, broken, s["broken_event"], ev, force[ev]) if cover else {})}


def _cover_stage(lat, cover, u, broken, broken_event, ev, force) -> dict:
    """tie_stage_at's cover-zone keys: the stage rows of tdem.crack_cover over the zones."""
    from ..crack_cover import cover_stage, cover_widths, profile_checks
    frame, zones = cover
    st = np.array(cover_stage(cover_widths(lat, frame, zones, u, broken, broken_event, ev, force), ev, force,
                              [z.face for z in zones]))
    n = st[:, 3]
    w = [r[4] for r in st if r[3] > 0]
    check = profile_checks(lat, frame, zones, u, broken)
    return {"n_cover": float(n.mean()), "s_cover": float(np.nanmean(st[:, 7])) if np.isfinite(st[:, 7]).any() else math.nan,
            "w_cover_max": float(max(w)) if w else math.nan,
            "w_cover_mean": float(np.average([r[5] for r in st if r[3] > 0], weights=[r[3] for r in st if r[3] > 0]))
            if w else math.nan,
            "cv_cover": check["cv"], "s_cover_null": check["s_null"], "resolved": check["resolved"]}


def cover_of(out: str | Path, scene, e_c: float):
    """(frame, zones) of a run folder for tie_stage_at's ``cover``."""
    from ..crack_cover import cover_zones
    from ..cracks import member_frame
    lo, hi, _ = io.load_domain(Path(out))
    frame = member_frame(scene, lo, hi)
    return frame, cover_zones(scene, frame, e_c)


def snapshot_near(curve: np.ndarray, files: dict, strain: float, length: float) -> int:
    """The event of the snapshot whose mean strain (displacement / ``length``) is nearest to
    ``strain``."""
    events = np.array(sorted(files))
    disp = dict(zip(curve[:, 0].astype(int).tolist(), curve[:, 2].tolist()))
    return int(events[metrics.nearest([disp[e] / length for e in events], strain)])


def tension_stiffening(ref: dict, force: float, strain: float) -> float:
    """The tie's tension stiffening as EC2's k_t: (F / A_s - E_s eps_m) over
    f_ct / rho_eff (1 + alpha_e rho_eff) (EC2 takes 0.6 short-term, 0.4 long-term)."""
    carried = force / ref["A_s"] - ref["E_s"] * strain
    return float(carried / (ref["f_t"] / ref["rho_eff"] * (1 + ref["alpha_e"] * ref["rho_eff"])))


def bar_share_before_cracking(curve: np.ndarray, lat) -> tuple[float, float]:
    """Share of the beams broken up to the first jump that touch a bar particle, and the share
    of all breakable (not steel) beams that do."""
    from ..lattice import KIND_STEEL
    touch = (lat.particle_bar[lat.beam_nodes] >= 0).any(axis=1)
    early = curve[: metrics.first_jump(curve[:, 3]) + 1, 4].astype(int)
    return float(touch[early].mean()), float(touch[lat.beam_kind != KIND_STEEL].mean())


def tie_seed(out: str | Path, ref: dict, strains=STRAINS, scene=None) -> dict:
    """One seed's run folder: first cracking force (N), the share of the beams broken before it
    that touch a bar (and of all beams), and the stages at ``strains`` (with ``scene``, their
    cover-zone widths too: tie_stage_at)."""
    out = Path(out)
    curve, lat, files = read_curve(out), read_lattice(out), snapshot_files(out)
    cover = cover_of(out, scene, ref["E_c"]) if scene is not None else None
    return {"F_cr": first_cracking(curve), "k0": float(curve[0, 3] / curve[0, 2]),
            "bar_share": bar_share_before_cracking(curve, lat),
            "stages": [tie_stage_at(lat, curve, files, e, ref, cover) for e in strains]}


def over_seeds(seeds: list[dict], stage: int, key: str) -> tuple[float, float]:
    """Mean and sample sd over seeds of a stage's value."""
    return metrics.mean_sd([s["stages"][stage][key] for s in seeds])


def spacing_histogram(seeds: list[dict], ref: dict, stage: int, png: Path, cell: float) -> Path:
    """Histogram of the crack spacings of every seed at one stage (bins one grid cell wide),
    with EC2's band (s_r,max / 1.7 to s_r,max) and MC2010's (l_s,max to 2 l_s,max)."""
    gaps = np.concatenate([s["stages"][stage]["spacings"] for s in seeds])
    fig = agg_figure((6.4, 3.6))
    ax = fig.add_subplot()
    top = max(gaps.max() if len(gaps) else 0.0, ref["s_rmax"]) + cell
    ax.hist(gaps, bins=np.arange(0.0, top + cell, cell), color="0.45", edgecolor="white")
    for lo, hi, name, col in ((ref["s_rm"], ref["s_rmax"], "EC2 s_r,max/1.7 .. s_r,max", "tab:red"),
                              (ref["l_smax"], ref["mc_smax"], "MC2010 l_s,max .. 2 l_s,max", "tab:blue")):
        ax.axvspan(lo, hi, color=col, alpha=0.12, label=name)
    ax.set_xlabel("spacing of neighbouring cracks (m)")
    ax.set_ylabel(f"count ({len(seeds)} seeds)")
    strain = 1e3 * seeds[0]["stages"][stage]["strain"]
    ax.set_title(f"crack spacings at {strain:.2f} per mille (nearest snapshot)")
    ax.legend(fontsize=8)
    return save_png(fig, png)


STAGE_KEYS = ("strain", "envelope", "n", "s_mean", "s_max", "w_mean", "w_max", "w_k", "w_d", "off_axis")
COVER_KEYS = ("n_cover", "s_cover", "w_cover_max", "w_cover_mean", "cv_cover", "s_cover_null", "resolved")


def stage_stats(seeds: list[dict]) -> list[dict]:
    """Per stage, the (mean, sample sd) over seeds of each of ``STAGE_KEYS`` (and of
    ``COVER_KEYS`` where the stages have them)."""
    keys = STAGE_KEYS + (COVER_KEYS if "n_cover" in seeds[0]["stages"][0] else ())
    return [{k: over_seeds(seeds, i, k) for k in keys} for i in range(len(seeds[0]["stages"]))]


def _mean(values) -> float:
    return metrics.mean_sd(values)[0]


def tie_mechanisms(seeds: list[dict], plain: list[dict], stage: int = 1) -> dict:
    """Means over the seeds that explain first cracking and the largest width at ``stage``:
    first cracking force of the plain and remeshed lattices (N, ``plain_cracking``), of the
    tie ((mean, sd), N), shares of the beams touching a bar (before the first jump, of all),
    k_t and mean spacing (m), w_max / w_mean, w_max / w_k and strain / (eps_sm - eps_cm); with
    the stages' cover-zone widths, "wk_cover": the largest of them over w_k."""
    at = [s["stages"][stage] for s in seeds]
    return {"plain": _mean([p["plain"] for p in plain]), "remeshed": _mean([p["remeshed"] for p in plain]),
            "F_cr": metrics.mean_sd([s["F_cr"] for s in seeds]),
            "early": _mean([s["bar_share"][0] for s in seeds]), "share": _mean([s["bar_share"][1] for s in seeds]),
            "k_t": over_seeds(seeds, stage, "k_t")[0], "s_mean": over_seeds(seeds, stage, "s_mean")[0],
            "ratio": _mean([m["w_max"] / m["w_mean"] for m in at]), "wk": _mean([m["w_max"] / m["w_k"] for m in at]),
            "de": _mean([m["strain"] / m["deps_ec2"] for m in at]),
            **({"wk_cover": _mean([m["w_cover_max"] / m["w_k"] for m in at])} if "w_cover_max" in at[0] else {})}


def run_stats(summaries: list[dict]) -> dict:
    """(mean, sd) of the events and of the wall time (s) of runs, and their total time (min)."""
    return {"events": metrics.mean_sd([s["events"] for s in summaries]),
            "wall": metrics.mean_sd([s["wall_seconds"] for s in summaries]),
            "minutes": sum(s["wall_seconds"] for s in summaries) / 60}


def layer_strains(lat, u: np.ndarray, eps_cr: float, across: int = 2) -> list[dict]:
    """A member pulled along x, layer by layer across axis ``across`` (grid layers): per layer,
    the share of its particles on a bar, and the axial strains of its cells along x (the mean
    axial displacement of each grid cell column (x-layer, layer), differenced over the mean
    nuclei positions): smallest and median over ``eps_cr``, the share of cells below ``eps_cr``
    (intact concrete) and the largest jump between neighbouring columns (m)."""
    layer, col = lat.cell_index[:, across], lat.cell_index[:, 0]
    rows = []
    for k in np.unique(layer):
        m = layer == k
        ks = np.unique(col[m])
        ux = np.array([u[m & (col == i), 0].mean() for i in ks])
        xs = np.array([lat.points[m & (col == i), 0].mean() for i in ks])
        du = np.diff(ux)
        strain = du / np.diff(xs)
        rows.append({"layer": int(k), "bar": float((lat.particle_bar[m] >= 0).mean()),
                     "min": float(strain.min() / eps_cr), "median": float(np.median(strain) / eps_cr),
                     "intact": float((strain < eps_cr).mean()),
                     "jump": float(du.max())})
    return rows


def broken_by_angle(lat, broken: np.ndarray, bounds=(0.0, 0.3, 0.6, 0.9, 1.0)) -> list[dict]:
    """Shares of the breakable (not steel) beams broken, by |cos| of their angle to x in the bins
    ``bounds`` (the last bin closed)."""
    from ..lattice import KIND_STEEL
    c = np.abs(lat.beam_normal[:, 0])
    breakable = lat.beam_kind != KIND_STEEL
    hit = np.zeros(len(c), bool)
    hit[broken] = True
    out = []
    for i, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:])):
        m = breakable & (c >= lo) & ((c <= hi) if i == len(bounds) - 2 else (c < hi))
        out.append({"lo": lo, "hi": hi, "beams": int(m.sum()), "broken": float(hit[m].mean()) if m.any() else 0.0})
    return out


def tie_bond(out: str | Path, ref: dict, eps_cr: float, strain: float = 1.0e-3) -> dict:
    """Where a tie's concrete has cracked at the snapshot nearest ``strain``: layer_strains across
    z, broken_by_angle, and the share of the breakable beams broken."""
    from ..lattice import KIND_STEEL
    out = Path(out)
    curve, lat, files = read_curve(out), read_lattice(out), snapshot_files(out)
    ev = snapshot_near(curve, files, strain, ref["L"])
    s = io.read_npz(files[ev])
    u = float(s["load_factor"]) * s["u1"]
    broken = np.flatnonzero(s["beam_state"] == BeamState.BROKEN)
    strain_at = float(curve[curve[:, 0] == ev, 2][0]) / ref["L"]
    return {"event": ev, "strain": strain_at, "layers": layer_strains(lat, u, eps_cr),
            "angles": broken_by_angle(lat, broken),
            "broken": len(broken) / int((lat.beam_kind != KIND_STEEL).sum())}


# ---------------------------------------------------------------- a beam's peak, section by section
def peak_state(pipe, max_events: int, drop: float) -> dict:
    """Run the event loop of a prepared fracture scene until the force falls below ``drop`` x
    its peak (or ``max_events``), keeping the first event's (force, displacement) and, at the
    peak event, u = lambda u1 with the beams alive and the EA (secants included) it was solved
    with; the count of steel beams that took a secant step."""
    from ..prediction import Predictor
    pred = Predictor(pipe.model, pipe.dofmap)
    first, peak = None, None
    while pred.state.events < max_events:
        ea, alive = pred.kernels.ea.copy(), pred.state.beam_state != BeamState.BROKEN
        ev = pred.step()
        first = first or (ev.force, ev.displacement)
        if peak is None or ev.force > peak["force"]:
            peak = {"force": ev.force, "displacement": ev.displacement, "event": ev.index,
                    "u": ev.load_factor * ev.u1, "ea": ea, "alive": alive}
        if ev.force < drop * peak["force"]:
            break
    return {"first": first, "peak": peak, "events": pred.state.events,
            "yielded": int(np.count_nonzero(pred.state.yield_stage))}


def moment_partition(lat, ei: np.ndarray, peak: dict, x: float) -> dict:
    """The bending moment at the vertical cut x of a 2D beam (tdem.metrics.section_moments about
    the centroid of the concrete compression, sagging positive) and the shares of it carried by
    the steel, the concrete beams in tension and those in compression; steel force (N) and the
    lever arm from the compression centroid to the bar (m)."""
    from ..lattice import KIND_STEEL
    cut = metrics.cut_beams(lat, x, peak["alive"])
    n = metrics.axial_forces(lat, peak["ea"], peak["u"], cut)
    steel = lat.beam_kind[cut] == KIND_STEEL
    y = lat.points[lat.beam_nodes[cut]].mean(axis=1)[:, 1]
    comp = ~steel & (n < 0)
    y_c = float((n[comp] * y[comp]).sum() / n[comp].sum())
    m = metrics.section_moments(lat, peak["ea"], ei, peak["u"], cut, (x, y_c))
    total = float(m.sum())
    return {"x": x, "M": total, "steel": float(m[steel].sum() / total),
            "tension": float(m[~steel & (n >= 0)].sum() / total),
            "compression": float(m[comp].sum() / total),
            "T_s": float(n[steel].sum()), "z": float(y_c - y[steel].mean()) if steel.any() else math.nan}


def plain_cracking(scene_path: Path, seed: int, out: Path) -> dict:
    """First cracking force (N) of a tie's concrete alone, with the scene's supports and load:
    "plain" (no bars, the lattice as drawn) and "remeshed" (the bar nuclei moved onto the bars,
    no steel: the remeshing of docs/model.md, section 6, alone), each to a 50 % force drop."""
    from ..run import run_scene
    from .variants import parse, scene_data
    res = {}
    for name in ("plain", "remeshed"):
        d = scene_data(scene_path)
        d["seed"] = seed
        if name == "plain":
            d.pop("rebar")
        for bar in d.get("rebar", []):
            bar["steel"] = False
            bar.pop("link", None)
        d["analysis"] = {"max_events": 3000, "stop_force_drop": 0.5}
        d["output"] = {"every": 100000, "vtu": False, "render": False}
        run_scene(parse(d, scene_path), out / f"{name}-{seed}", overwrite=True)
        res[name] = first_cracking(read_curve(out / f"{name}-{seed}"))
    return res


# ---------------------------------------------------------------- a beam member against SSNL119
def beam_hand_values(scene, span: float, e_c: float, nu_c: float, f_c: float,
                     f_t: float | None = None, at: float = 14e-3) -> dict:
    """Hand values of a simply supported beam under a central load: the transformed section's
    stiffness (bending and shear, tdem.references.Section), the load at which the bottom layer
    yields (tdem.references.flexural_load, rectangular block at f_c), and EC2's V_Rc (6.2.2,
    f_ck = f_c, gamma_c = 1) as the central load 2 V_Rc; with ``f_t``, also the central loads
    at the deflection ``at`` by EC2's deflection rule (7.4.3, Section.ec2_load: "P_ec2" with
    tension stiffening, beta = 1; "P_II" the bare cracked section, beta = 0) and the steel
    stress of the cracked section under P_ec2 ("sigma_II": n M (d - c) / I_II, elastic)."""
    from .variants import beam_section
    length, h, b = scene.geometry.box
    sec = beam_section(scene, e_c, nu_c)
    (y_s, a_s), f_y = sec.bars[0], scene.rebars[0].f_y
    bend, shear = sec.flexibility(span)
    return {"span": span, "k_theory": sec.stiffness(span), "k_bending": 1.0 / bend,
            "shear_share": shear / (bend + shear), "d": h - y_s, "A_s": a_s, "f_y": f_y,
            "P_y": references.flexural_load(a_s, f_y, h - y_s, b, f_c, span) if f_y else math.nan,
            "P_Rc": 2.0 * references.ec2_shear_resistance(b, h - y_s, a_s, f_c)} | (
        {} if f_t is None else _ec2_deflection_values(sec, span, f_t, at, h - y_s))


def deflection_parts(out: Path, scene, near: tuple, envelope: float = 0.95) -> list[dict]:
    """Where a beam run's mid-span deflection comes from, at the snapshots nearest to each
    deflection in ``near`` (m) among those on the envelope (force at least ``envelope`` times
    the largest force before them): the deflection imposed at the load, the force, and the part
    of it that the rotations of the plane sections give ("rotation"): per grid layer along x,
    the least-squares slope of u_x against y over its concrete particles (the section's mean
    rotation, cracks included), integrated from each of the first two supports to the load,
    the mean of the two halves. The rest ("rest") is the shear and local deformation that plane
    sections leave out."""
    from ..geometry import region_particles
    lat, curve = read_lattice(out), read_curve(out)
    sup = [region_particles(s.region, lat.points, lat.cell_index) for s in scene.supports[:2]]
    x_sup = sorted(float(lat.points[p, 0].mean()) for p in sup)
    x_load = float(lat.points[region_particles(scene.loads[0].region, lat.points,
                                               lat.cell_index), 0].mean())
    layer, conc = lat.cell_index[:, 0], lat.particle_bar < 0
    groups = [np.flatnonzero((layer == k) & conc) for k in np.unique(layer[conc])]
    xl = np.array([lat.points[g, 0].mean() for g in groups])
    order = np.argsort(xl)
    by_event = {int(r[0]): r for r in curve}
    running = np.maximum.accumulate(curve[:, 3])
    peak_before = {int(e): f for e, f in zip(curve[:, 0], running)}
    cands = [(e, f) for e, f in snapshot_files(out).items()
             if e in by_event and by_event[e][3] >= envelope * peak_before[e]]
    rows = []
    for target in near:
        e, f = min(cands, key=lambda c: abs(by_event[c[0]][2] - target))
        z = np.load(f)
        u = float(z["load_factor"]) * z["u1"]
        slope = np.array([np.polyfit(lat.points[g, 1], u[g, 0], 1)[0] for g in groups])

        def integral(a: float, b: float) -> float:
            x = np.linspace(a, b, 2001)
            y = np.interp(x, xl[order], slope[order])
            return float(np.sum((y[1:] + y[:-1]) / 2 * np.diff(x)))
        rot = 0.5 * (integral(x_sup[0], x_load) - integral(x_load, x_sup[1]))
        disp = float(by_event[e][2])
        rows.append({"target": target, "event": e, "deflection": disp,
                     "force": float(by_event[e][3]), "rotation": rot, "rest": disp - rot})
    return rows


def _ec2_deflection_values(sec, span: float, f_t: float, at: float, d: float) -> dict:
    p_ec2 = sec.ec2_load(span, at, f_t, 1.0)
    c, i2 = sec.cracked()
    return {"at": at, "P_ec2": p_ec2, "P_II": sec.ec2_load(span, at, f_t, 0.0),
            "sigma_II": sec.n * p_ec2 * span / 4 * (d - c) / i2}


def yield_events(curve: np.ndarray, lat, broken_event: np.ndarray) -> np.ndarray:
    """Rows of ``curve`` that are secant steps of the steel (the event's beam is a steel beam
    that the event did not break)."""
    from ..lattice import KIND_STEEL
    beams, events = curve[:, 4].astype(int), curve[:, 0].astype(int)
    return np.flatnonzero((lat.beam_kind[beams] == KIND_STEEL) & (broken_event[beams] != events))


def first_yields(curve: np.ndarray, lat, broken_event: np.ndarray, h: float) -> tuple[dict, int]:
    """The first secant step of a bottom bar (a steel beam along x below mid-height), of a top
    bar (above it) and of a stirrup (one across x): {name: {u (m, the largest deflection
    reached by then), force (N, the event's own), event}}; and the number of secant steps."""
    reach = np.maximum.accumulate(curve[:, 2])
    rows = yield_events(curve, lat, broken_event)
    beams = curve[rows, 4].astype(int)
    along = np.abs(lat.beam_normal[beams, 0]) > 0.9
    low = lat.beam_centroid[beams, 1] < h / 2
    first = {}
    for name, sel in (("bottom bar", rows[along & low]), ("top bar", rows[along & ~low]), ("stirrup", rows[~along])):
        if len(sel):
            k = sel[0]
            first[name] = {"u": float(reach[k]), "force": float(curve[k, 3]), "event": int(curve[k, 0])}
    return first, len(rows)


def beam_member(out: str | Path, scene) -> dict:
    """A beam run against code_aster SSNL119 and Pera's test: the initial stiffness (first
    event's F / u), the envelope at their deflections (None past the run's reach), the peak,
    the first yields (``first_yields``), the deepest tooth before the peak (smallest event force
    over the running peak), the largest event force within 1 mm of the largest deflection (the branch
    the run ended on), the summary."""
    out = Path(out)
    curve, lat = read_curve(out), read_lattice(out)
    last = io.read_npz(snapshot_files(out)[max(snapshot_files(out))])
    x_env, f_env = metrics.curve_envelope(curve)
    first, steps = first_yields(curve, lat, last["broken_event"], scene.geometry.box[1])
    peak = int(np.argmax(curve[:, 3]))
    at = lambda points: [{"u": d, "reference": p, "lattice": float(np.interp(d, x_env, f_env))  # noqa: E731
                          if d <= x_env[-1] else None} for d, p in points]
    return {"summary": json.loads((out / "summary.json").read_text()), "k0": float(curve[0, 3] / curve[0, 2]),
            "ssnl119": at(references.SSNL119), "test": at(references.PERA_TEST[1:]),
            "peak": float(f_env[-1]), "u_peak": float(curve[peak, 2]),
            "u_end": float(x_env[-1]), "first_yield": first, "yield_steps": steps,
            "deepest_tooth": float(np.min((curve[:, 3] / np.maximum.accumulate(curve[:, 3]))[:peak + 1])),
            "last_branch": float(curve[curve[:, 2] >= x_env[-1] - 1e-3, 3].max())}
