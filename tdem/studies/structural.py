"""The structural cases measured against engineering references: the Mivelaz tie in tension and
the Pera three-point bending beam (docs/validation.md, tools/validate/run_structural.py).

Each analysis reads a finished run folder, builds the reference variants of its scene
(tdem.studies.variants: plain lattice, homogenized moduli, a virtual tension prism) and returns a dict of
plain numbers, the input of the report template and of the figures (tdem.figures).
"""
from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..io import load_lattice
from ..lattice import KIND_INTERFACE, KIND_STEEL
from ..metrics import axial_cracks, first_jump, steel_stress, through_cracks, track_cracks
from ..references import (SSNL119, ec2_crack_spacing, ec2_shear_resistance, ec2_strain_difference,
                         transformed_axial_stiffness)
from ..results import read_cracks, read_curve, snapshots
from ..scene import bar_area, load_scene
from .variants import (beam_section, elastic_stiffness, lattice_tensile_strength, layer_length,
                       modulus_x, parallel_steel_modulus, plain_variant, remeshed_variant,
                       steel_area, support_span)

F_T = 2.6e6                      # Mivelaz concrete tensile strength (docs/model.md, section 8), Pa
F_CK = 39e6                      # Mivelaz f_c, used for the beam's EC2 shear scale (none given)


def _strength(res: dict, scene_path: Path, box, cells, out: Path) -> None:
    """The lattice's own tensile strength (virtual tension of a plain prism) into ``res``."""
    strength = lattice_tensile_strength(scene_path, box, cells, out)
    res["f_t_lattice"], res["first_break_stress"] = strength["f_t"], strength["first_break"]
    res["tension_prism"] = strength


def tie_moduli(res: dict, scene_path: Path, scene, work: Path) -> None:
    """Moduli of the tie's variants (plain, 1 m cube, composite, parallel, remeshed) and the
    lattice's tensile strength, into ``res``."""
    t = time.perf_counter()
    res["E_c"], res["nu_c"] = modulus_x(plain_variant(scene_path))
    cell = np.asarray(scene.geometry.box) / np.asarray(scene.lattice.cells)
    n_cube = int(round(1.0 / cell.mean()))
    res["E_c_cube"], _ = modulus_x(plain_variant(scene_path, box=[1.0, 1.0, 1.0], cells=[n_cube] * 3))
    res["cube_cells"] = n_cube
    comp = plain_variant(scene_path, rebars=True)
    res["E_composite"], _ = modulus_x(comp)
    res["E_parallel"] = parallel_steel_modulus(comp)
    res["E_remeshed"], _ = modulus_x(remeshed_variant(scene_path))
    res["link"] = scene.rebars[0].link
    _, width, thick = scene.geometry.box
    _strength(res, scene_path, [1.0, width, thick],
              [int(round(1.0 / cell[0])), *scene.lattice.cells[1:]], work / "tie-plain-tension")
    res["reference_seconds"] = time.perf_counter() - t


def tie_stiffness(res: dict, c: np.ndarray) -> None:
    """Pre-cracking stiffness against the transformed section, first cracking, into ``res``."""
    u, f = c[:, 2], c[:, 3]
    a_c, e_s, a_s, l_n = res["A_c"], res["E_s"], res["A_s"], res["L_n"]
    res["events"], res["u_end"], res["F_end"] = int(c[-1, 0]), float(u[-1]), float(f[-1])
    res["k0"] = float(f[0] / u[0])
    res["k_tr"] = transformed_axial_stiffness(res["E_c"], a_c, e_s, a_s, l_n)
    res["k_tr_L"] = transformed_axial_stiffness(res["E_c"], a_c, e_s, a_s, res["L"])
    res["k_tr_remeshed"] = transformed_axial_stiffness(res["E_remeshed"], a_c, e_s, a_s, l_n)
    res["k_composite"] = res["E_composite"] * a_c / l_n
    res["k_parallel"] = res["E_parallel"] * a_c / l_n
    res["first_break_force"] = float(f[0])
    j = first_jump(f)
    k = int(np.argmax(f[:j]))
    res["F_cr"], res["u_cr"], res["event_cr"] = float(f[k]), float(u[k]), int(c[k, 0])
    res["F_ft_Ac"] = F_T * a_c
    res["F_ft_tr"] = F_T * (a_c + (e_s / res["E_c"] - 1) * a_s)
    res["F_lattice"] = res["f_t_lattice"] / res["E_c"] * res["k0"] * l_n


def tie_plateau(res: dict, c: np.ndarray) -> None:
    """The plateau after the first jump (envelope within 20 % of F_cr), its drops of more than
    5 %, and the post-cracking slope over the last 30 % of the displacement, into ``res``."""
    u, f = c[:, 2], c[:, 3]
    j = first_jump(f)
    end = int(np.flatnonzero(np.maximum.accumulate(f) <= 1.2 * res["F_cr"])[-1])
    plateau = slice(j, end + 1)
    res["plateau_u"] = (float(u[j]), float(u[end]))
    res["plateau_F"] = (float(f[plateau].min()), float(f[plateau].mean()), float(f[plateau].max()))
    rel = (f[:-1] - f[1:]) / f[:-1]
    jumps = np.flatnonzero(rel > 0.05) + 1
    res["jumps_5pct"] = int(len(jumps))
    res["jumps_5pct_plateau"] = int(np.sum((jumps >= j) & (jumps <= end)))
    res["largest_drops"] = [(int(c[k, 0]), float(f[k - 1]), float(f[k])) for k in
                            jumps[np.argsort(-rel[jumps - 1])][:5]]
    late = u >= 0.7 * u[-1]
    res["late_u"] = (float(u[late].min()), float(u[late].max()))
    res["k_post"] = float(np.polyfit(u[late], f[late], 1)[0])
    res["k_secant_end"] = float(f[-1] / u[-1])
    res["k_steel"] = res["E_s"] * res["A_s"] / res["L_n"]
    res["k_steel_L"] = res["E_s"] * res["A_s"] / res["L"]


def steel_broken(lat, beams: np.ndarray) -> int:
    """How many of the broken ``beams`` are steel beams."""
    steel = set(np.flatnonzero(lat.beam_kind == KIND_STEEL).tolist())
    return int(sum(int(b) in steel for b in beams))


def tie_cracks(res: dict, out: Path, lat, cell_x: float) -> list:
    """Cracks of the tie: the through macro-cracks of cracks.csv and the axial cracks (jumps of
    the mean axial displacement) of every snapshot, tracked; into ``res``. Returns the
    snapshots with their cracks, [(snapshot, x (C,), width (C,))]."""
    rows = read_cracks(out)
    thr = through_cracks(rows[rows[:, 0] == rows[:, 0].max()], res["A_c"])
    res["cluster_through"] = [{"id": int(r[1]), "x": float(r[6]), "area": float(r[3])}
                              for r in thr[np.argsort(thr[:, 6])]]
    eps_ref_max = res["f_t_lattice"] / res["E_c"]
    table_src = [(s, *axial_cracks(lat, s["u"], eps_ref_max)[:2]) for s in snapshots(out)]
    snaps = [(s["event"], s["force"], xs, ws) for s, xs, ws in table_src]
    tracked = track_cracks(snaps, tol=1.0 * cell_x)
    res["snap_events"] = [e for e, _, _, _ in snaps]
    res["snap_forces"] = [f for _, f, _, _ in snaps]
    res["cracks"] = [{"x": r["x"], "appeared": r["appeared"], "width_final": float(r["width"][-1]),
                      "width": r["width"].tolist()} for r in tracked]
    xs = np.sort(snaps[-1][2])
    res["crack_count"], res["crack_x"], res["spacing"] = int(len(xs)), xs.tolist(), np.diff(xs).tolist()
    res["first_three"] = tracked[:3]
    return table_src


def tie_ec2_section(res: dict, scene) -> None:
    """Eurocode 2 (7.3.4) effective tension area and crack spacing of the tie (two bar layers,
    h_c,ef per face), into ``res``."""
    z_bar = float(min(b.points[0][2] for b in scene.rebars))
    phi = scene.rebars[0].diameter
    cover = z_bar - phi / 2
    h_ceff = min(2.5 * z_bar, scene.geometry.box[2] / 2)
    a_ceff = 2 * h_ceff * scene.geometry.box[1]
    rho_eff = res["A_s"] / a_ceff
    res.update(cover=cover, phi=phi, h_ceff=h_ceff, A_ceff=a_ceff, rho_eff=rho_eff,
               s_rmax=ec2_crack_spacing(cover, phi, rho_eff))
    res["s_rm"] = res["s_rmax"] / 1.7
    res["alpha_e"] = res["E_s"] / res["E_c"]


def tie_stages(snaps: list) -> list[int]:
    """The events shown: first snapshot with a crack, the middle of the rest, the last one."""
    ev = np.asarray([s["event"] for s, _, _ in snaps])
    with_crack = [s["event"] for s, x, _ in snaps if len(x)]
    first = with_crack[0] if with_crack else int(ev[0])
    later = ev[ev >= first]
    mid = int(later[np.argmin(np.abs(later - (first + ev[-1]) / 2))])
    return sorted({int(first), mid, int(ev[-1])})


def tie_ec2_row(res: dict, lat, s: dict, xs: np.ndarray, ws: np.ndarray, c: np.ndarray) -> dict:
    """One stage of the tie: lattice crack widths against EC2 w_k, w_m at sigma_s = F / A_s."""
    sig = s["force"] / res["A_s"]
    deps = float(ec2_strain_difference(sig, F_T, res["rho_eff"], res["alpha_e"], res["E_s"]))
    return {"event": s["event"], "force": s["force"],
            "strain": float(np.interp(s["event"], c[:, 0], c[:, 2])) / res["L"], "sigma_s": sig,
            "sigma_s_lattice_max": float(steel_stress(lat, s["u"], res["E_s"]).max()),
            "w_k": res["s_rmax"] * deps, "w_m": res["s_rm"] * deps, "cracks": int(len(xs)),
            "width_max": float(ws.max()) if len(ws) else 0.0,
            "width_mean": float(ws.mean()) if len(ws) else 0.0,
            "facet_max": float(s["opening"].max()) if len(s["opening"]) else 0.0}


def tie_analysis(out: Path, scene_path: Path, work: Path) -> dict:
    """The tie of run folder ``out`` (scene ``scene_path``) against the transformed section and
    Eurocode 2; ``work`` holds the runs of the reference variants."""
    out, work = Path(out), Path(work)
    scene, lat = load_scene(scene_path), load_lattice(out)
    length, width, thick = scene.geometry.box
    res = {"L": length, "L_n": layer_length(lat), "A_c": width * thick, "A_s": steel_area(scene),
           "E_s": scene.rebars[0].E, "particles": lat.particle_count}
    tie_moduli(res, scene_path, scene, work)
    c = read_curve(out)
    tie_stiffness(res, c)
    tie_plateau(res, c)
    res["steel_broken"] = steel_broken(lat, c[:, 4])
    snaps = tie_cracks(res, out, lat, length / scene.lattice.cells[0])
    tie_ec2_section(res, scene)
    res["stages"] = tie_stages(snaps)
    res["ec2_table"] = [tie_ec2_row(res, lat, s, xs, ws, c) for s, xs, ws in snaps
                        if s["event"] in res["stages"]]
    return res


def beam_theory(res: dict, scene) -> None:
    """The transformed section of the beam (tdem.references.Section): stiffness and cracking
    load, into ``res`` (needs E_c, nu_c, span, f_t_lattice)."""
    sec = beam_section(scene, res["E_c"], res["nu_c"])
    plain = replace(sec, bars=())
    res.update(I_tr=sec.inertia, y_c=sec.centroid, A_tr=sec.area, n=sec.n, I_plain=plain.inertia)
    res["flex_bending"], res["flex_shear"] = sec.flexibility(res["span"])
    res["k_theory"] = sec.stiffness(res["span"])
    res["k_theory_plain"] = plain.stiffness(res["span"])
    res["k_theory_bending_only"] = 1 / res["flex_bending"]
    res["P_cr_2p6"] = sec.cracking_load(res["span"], F_T)
    res["P_cr_lattice"] = sec.cracking_load(res["span"], res["f_t_lattice"])


def beam_curve(res: dict, out: Path, scene, c: np.ndarray) -> None:
    """Peak, stop and EC2 shear resistance of the beam, into ``res``."""
    u, f = c[:, 2], c[:, 3]
    res["events"], res["u_end"], res["F_end"], res["F_peak"] = int(c[-1, 0]), float(u[-1]), float(f[-1]), float(f.max())
    i_peak = int(np.argmax(f))
    res["u_peak"], res["event_peak"], res["u_max"] = float(u[i_peak]), int(c[i_peak, 0]), float(u.max())
    res["stop_reason"] = json.loads((out / "summary.json").read_text())["stop_reason"]
    res["stop_force_drop"] = scene.analysis.stop_force_drop
    h = res["h"]
    d_eff = h - min(bar.points[0][1] for bar in scene.rebars)
    a_sl = sum(bar_area(bar.diameter) for bar in scene.rebars if bar.points[0][1] < h / 2)
    res["f_ck"] = F_CK
    res["V_Rd_c"] = ec2_shear_resistance(res["b"], d_eff, a_sl, F_CK)
    res["k0"] = float(f[0] / u[0])


def _at(c: np.ndarray, cen: np.ndarray, k: int) -> dict:
    """Event, force and broken-beam position of curve row ``k``."""
    return {"event": int(c[k, 0]), "force": float(c[k, 3]), "x": float(cen[k, 0]), "y": float(cen[k, 1])}


def beam_first_breaks(res: dict, lat, c: np.ndarray, length: float) -> None:
    """The first break, the first flexural one (bottom quarter, middle half of the span) and the
    first off the supports, into ``res``."""
    cen = lat.beam_centroid[c[:, 4].astype(int)]
    res["first_break"] = _at(c, cen, 0) | {"event": 1}
    away = np.abs(cen[:, 0] - 0.5 * length) < res["span"] / 4
    k = int(np.flatnonzero(away & (cen[:, 1] < res["h"] / 4))[0])
    res["first_flexural"] = _at(c, cen, k)
    res["breaks_before_flexural"] = [(int(c[i, 0]), float(cen[i, 0]), float(cen[i, 1])) for i in range(k)]
    res["breaks_before_flexural_end"] = max((min(x, length - x) for _, x, _ in
                                             res["breaks_before_flexural"]), default=0)
    off = np.min(np.abs(cen[:, 0][:, None] - np.asarray([0.0, length])[None, :]), axis=1) > 0.3
    res["first_off_support"] = _at(c, cen, int(np.flatnonzero(off)[0]))


def beam_ssnl119(res: dict, c: np.ndarray) -> None:
    """The envelope at SSNL119's deflections, into ``res``."""
    env_u, env_f = np.maximum.accumulate(c[:, 2]), np.maximum.accumulate(c[:, 3])
    res["envelope_end"] = float(env_f[-1])
    res["ssnl119"] = [{"deflection": d, "reference": p,
                       "lattice": float(np.interp(d, env_u, env_f)) if d <= env_u[-1] else None}
                      for d, p in SSNL119]


def _flexural_rows(s: dict, lat, h: float, length: float) -> dict:
    """Flexural clusters of one snapshot (a facet in the bottom quarter, 0.3 m off the
    supports): {id: (event, force, top y, x at top, x at bottom, facets)}."""
    cy = lat.beam_centroid[s["beams"]]
    out = {}
    for cid in np.unique(s["ids"]):
        m = s["ids"] == cid
        y = cy[m, 1]
        if y.min() > h / 4 or np.min(np.abs(cy[m, 0].mean() - np.asarray([0.0, length]))) < 0.3:
            continue
        out[int(cid)] = (s["event"], s["force"], float(y.max()), float(cy[m][int(np.argmax(y)), 0]),
                         float(cy[m][int(np.argmin(y)), 0]), int(m.sum()))
    return out


def beam_history(res: dict, out: Path, lat, length: float, e_s: float) -> dict:
    """Per snapshot, the flexural cracks and the largest steel-beam stress; the steel stress at
    SSNL119's deflections into ``res``. Returns {crack id: [rows of _flexural_rows]}."""
    hist, stress = {}, []
    for s in snapshots(out):
        for cid, row in _flexural_rows(s, lat, res["h"], length).items():
            hist.setdefault(cid, []).append(row)
        stress.append((s["event"], s["force"], float(steel_stress(lat, s["u"], e_s).max())))
    res["steel_stress"] = stress
    return hist


def beam_steel_at_ssnl(res: dict, c: np.ndarray) -> None:
    """The snapshot nearest each reached SSNL119 deflection and its steel stress, into ``res``."""
    env_u = np.maximum.accumulate(c[:, 2])
    stress = res["steel_stress"]
    snap_ev = np.array([e for e, _, _ in stress])
    for row in res["ssnl119"]:
        if row["lattice"] is None:
            continue
        ev = int(c[int(np.searchsorted(env_u, row["deflection"])), 0])
        k = int(np.argmin(np.abs(snap_ev - ev)))
        row.update(event=ev, snapshot=int(snap_ev[k]), steel_stress_max=stress[k][2],
                   force_at_snapshot=stress[k][1])


def beam_major_cracks(res: dict, lat, hist: dict, rows: np.ndarray, beams: np.ndarray, cells) -> list:
    """The flexural cracks with at least a quarter of a cross-section's cells in facets at the
    end, sorted by the x of their first facet (ids are the event of the first facet)."""
    final_ev = int(rows[:, 0].max())
    res["major_facets"] = min_facets = max(5, int(round(0.25 * cells[1] * cells[2])))
    major = [int(r[1]) for r in rows[rows[:, 0] == final_ev] if r[2] >= min_facets
             and int(r[1]) in hist and hist[int(r[1])][-1][0] == final_ev]
    summary = []
    for cid in major:
        hh, first = hist[cid], lat.beam_centroid[beams[cid - 1]]
        tops = [r[2] for r in hh]
        summary.append({"id": cid, "first_x": float(first[0]), "first_y": float(first[1]),
                        "facets": hh[-1][5], "top_y_first": tops[0], "top_y_final": tops[-1],
                        "x_top": hh[-1][3], "x_bottom": hh[-1][4],
                        "monotone": bool(np.all(np.diff(tops) >= -1e-9))})
    return sorted(summary, key=lambda r: r["first_x"])


def beam_crack_counts(res: dict, big: list, hist: dict, x_mid: float) -> None:
    """How the flexural cracks start and grow, and the two central ones, into ``res``."""
    h = res["h"]
    res["flexural_cracks"] = res["flexural_big"] = big
    res["starts_bottom"] = int(sum(r["first_y"] < h / 4 for r in big))
    res["grows_up"] = int(sum(r["top_y_final"] > r["top_y_first"] + 1e-9 for r in big))
    res["towards_load"] = int(sum(abs(r["x_top"] - x_mid) <= abs(r["x_bottom"] - x_mid) + 1e-9 for r in big))
    central = [r for r in big if abs(r["first_x"] - x_mid) < 0.5] or big
    res["central_cracks"] = sorted(r["id"] for r in sorted(central, key=lambda r: -r["facets"])[:2])
    res["crack_height_history"] = {cid: hist[cid] for cid in res["central_cracks"]}


def beam_stages(res: dict, rows: np.ndarray) -> list[int]:
    """The events shown: at the peak and the last (after a shear failure), else mid-run and last."""
    snaps, final_ev = np.unique(rows[:, 0]).astype(int), int(rows[:, 0].max())
    if res["stop_reason"] == "force_drop":
        return [int(snaps[snaps <= res["event_peak"]].max()), final_ev]
    return [int(snaps[np.argmin(np.abs(snaps - final_ev / 2))]), final_ev]


def beam_references(res: dict, scene_path: Path, scene, work: Path) -> None:
    """E_c, nu_c and f_t of the plain lattice and the plain beam's stiffness, into ``res``."""
    t = time.perf_counter()
    res["E_c"], res["nu_c"] = modulus_x(plain_variant(scene_path))
    cell = np.asarray(scene.geometry.box) / np.asarray(scene.lattice.cells)
    _strength(res, scene_path, [0.5, res["h"], res["b"]],
              [int(round(0.5 / cell[0])), *scene.lattice.cells[1:]], work / "beam-plain-tension")
    res["k0_plain"] = elastic_stiffness(plain_variant(scene_path, kind="keep"))
    res["reference_seconds"] = time.perf_counter() - t


def cracked_section(res: dict, bar_y: float = 0.032, phi: float = 0.032) -> dict:
    """SSNL119 at the lattice's peak, and a cracked-section estimate of the bottom-bar stress
    sigma_s = (P L / 4) / (A_s z), z = 0.9 d, at SSNL119's 14 and 26.8 mm loads (two bars)."""
    (d1, p1), (d2, p2), (d3, p3) = SSNL119
    z = 0.9 * (res["h"] - bar_y)
    a_s = 2 * bar_area(phi)
    return {"ref_peak": float(np.interp(res["u_peak"], [0.0, d1, d2, d3], [0.0, p1, p2, p3])),
            "z": z, "sigma": [p * res["span"] / 4 / (a_s * z) for p in (p2, p3)]}


def beam_analysis(out: Path, scene_path: Path, work: Path) -> dict:
    """The beam of run folder ``out`` (scene ``scene_path``) against beam theory, EC2 and
    SSNL119; ``work`` holds the runs of the reference variants."""
    out, work = Path(out), Path(work)
    scene, lat = load_scene(scene_path), load_lattice(out)
    length, h, b = scene.geometry.box
    res = {"span": support_span(scene, lat), "h": h, "b": b, "particles": lat.particle_count}
    beam_references(res, scene_path, scene, work)
    beam_theory(res, scene)
    c = read_curve(out)
    beam_curve(res, out, scene, c)
    beam_first_breaks(res, lat, c, length)
    beam_ssnl119(res, c)
    res["steel_broken"] = steel_broken(lat, c[:, 4].astype(int))
    hist = beam_history(res, out, lat, length, scene.rebars[0].E)
    beam_steel_at_ssnl(res, c)
    rows = read_cracks(out)
    big = beam_major_cracks(res, lat, hist, rows, c[:, 4].astype(int), scene.lattice.cells)
    beam_crack_counts(res, big, hist, 0.5 * length)
    res["stages"] = beam_stages(res, rows)
    return res


def interface_breaks(out: Path, scene_path: Path) -> dict:
    """The beam run ``out``: its peak, how it ended and how much of the breaking happened in
    interface beams (to the peak, overall, on the bottom bars after the peak)."""
    scene, lat, c = load_scene(scene_path), load_lattice(out), read_curve(out)
    s = json.loads((Path(out) / "summary.json").read_text())
    u, f, beams = c[:, 2], c[:, 3], c[:, 4].astype(int)
    i = int(np.argmax(f))
    kind = lat.beam_kind[beams]
    bottom = np.array([b.points[0][1] for b in scene.rebars]) < scene.geometry.box[1] / 2
    on_bottom = np.isin(lat.beam_bar[beams], np.flatnonzero(bottom)) & (kind == KIND_INTERFACE)
    return {"theta_cr_interface": scene.rebars[0].theta_cr_interface, "events": s["events"],
            "stop_reason": s["stop_reason"], "seconds_per_event": s["seconds_per_event"],
            "wall_seconds": s["wall_seconds"], "F_peak": float(f[i]), "u_peak": float(u[i]),
            "event_peak": int(c[i, 0]), "u_max": float(u.max()),
            "interface_share": float(np.mean(kind == KIND_INTERFACE)),
            "interface_share_to_peak": float(np.mean(kind[:i + 1] == KIND_INTERFACE)),
            "bottom_interface_after_peak": int(on_bottom[i + 1:].sum()),
            "broken_after_peak": int(len(beams) - i - 1),
            "steel_broken": int(np.sum(kind == KIND_STEEL)),
            "envelope_1mm": float(np.interp(1e-3, np.maximum.accumulate(u), np.maximum.accumulate(f)))}
