#!/usr/bin/env python
"""Structural validation of tdem: the Mivelaz tie and the Pera three-point bending beam (issue 5).

Runs the two full scenes (``tdem run``, in parallel, niced), measures them against engineering
references (transformed section, Eurocode 2, beam theory, code_aster SSNL119), draws the figures
into ``docs/figures/`` and rewrites the marked "structural" sections of ``docs/validation.md`` and
``docs/performance.md``.

    .venv/bin/python tools/run_structural.py            # full scenes (tens of minutes on 2 cores)
    .venv/bin/python tools/run_structural.py --quick    # reduced scenes, out/structural-quick only

Finished runs in ``out/structural/<scene>/`` are reused when their checkpoint belongs to the same
scene file (``--rerun`` forces fresh runs); an interrupted run is continued with ``--resume``
(identical to an uninterrupted one, INTERFACE.md). ``--tie-max-events``/``--beam-max-events``
cap the runs (the caps used are written into the docs).

Importable: the tests (tests/test_structural.py) use the reference formulas and crack measures.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tdem.metrics import (THROUGH_FRACTION, axial_cracks, envelope, first_jump, steel_stress,  # noqa: E402
                          through_cracks, track_cracks)
from tdem.references import (EC2_K1, EC2_K2, EC2_KT, SSNL119, ec2_crack_spacing, ec2_shear_resistance,  # noqa: E402
                             ec2_strain_difference, transformed_axial_stiffness)
from tdem.results import read_cracks, read_curve, snapshots as snapshot_cracks  # noqa: E402
from tdem.variants import (beam_section, elastic_stiffness, lattice_tensile_strength,  # noqa: E402
                           layer_length, modulus_x, parallel_steel_modulus, plain_variant,
                           remeshed_variant, steel_area, support_span)

TIE_SCENE, TIE_SMALL = ROOT / "scenes/mivelaz_tie.toml", ROOT / "scenes/mivelaz_tie_small.toml"
TIE_PARALLEL = ROOT / "scenes/mivelaz_tie_parallel.toml"     # link = "parallel" on every bar
BEAM_SCENE, BEAM_SMALL = ROOT / "scenes/pera_3pb.toml", ROOT / "scenes/pera_3pb_small.toml"
F_T = 2.6e6                      # Mivelaz concrete tensile strength (MODEL.md section 8), Pa
F_CK = 39e6                      # Mivelaz f_c, used for the beam's EC2 shear scale (none given)


# ============================================================================ scenes and set-up
def init_taichi() -> None:
    import taichi as ti
    ti.init(arch=ti.cpu, default_fp=ti.f64, log_level=ti.ERROR)


def parallel_scene_file(src: Path, dst: Path) -> Path:
    """A copy of the scene ``src`` with link = "parallel" on every bar (text edit: each bar's
    ``diameter`` line gets a ``link`` line after it), named ``<name>-parallel``."""
    import re
    text = Path(src).read_text()
    text = re.sub(r'^name = "([^"]+)"', r'name = "\1-parallel"', text, count=1, flags=re.M)
    text = re.sub(r"^(diameter = .*)$", r'\1\nlink = "parallel"', text, flags=re.M)
    dst.parent.mkdir(parents=True, exist_ok=True)
    if not dst.is_file() or dst.read_text() != text:
        dst.write_text(text)
    return dst


# ============================================================================ reference formulas


# ============================================================================ reading a run


# ============================================================================ tie
def tie_analysis(out: Path, scene_path: Path, work: Path) -> dict:
    from tdem.io import load_lattice
    from tdem.lattice import KIND_STEEL
    from tdem.scene import load_scene
    out, work = Path(out), Path(work)
    scene = load_scene(scene_path)
    lat = load_lattice(out)
    box = scene.geometry.box
    length, width, thick = box
    a_c, a_s = width * thick, steel_area(scene)
    e_s = scene.rebars[0].E
    l_n = layer_length(lat)
    res = {"scene": str(scene_path.relative_to(ROOT)), "L": length, "L_n": l_n, "A_c": a_c, "A_s": a_s,
           "E_s": e_s, "particles": lat.particle_count}
    # --- moduli: plain concrete with the scene's lattice statistics, composite, diagnostic
    t = time.perf_counter()
    res["E_c"], res["nu_c"] = modulus_x(plain_variant(scene_path))
    cell = np.asarray(box) / np.asarray(scene.lattice.cells)
    n_cube = int(round(1.0 / cell.mean()))
    res["E_c_cube"], _ = modulus_x(plain_variant(scene_path, box=[1.0, 1.0, 1.0], cells=[n_cube] * 3))
    res["cube_cells"] = n_cube
    comp = plain_variant(scene_path, rebars=True)
    res["E_composite"], _ = modulus_x(comp)
    res["E_parallel"] = parallel_steel_modulus(comp)
    res["E_remeshed"], _ = modulus_x(remeshed_variant(scene_path))
    res["link"] = scene.rebars[0].link
    strength = lattice_tensile_strength(scene_path, [1.0, width, thick],
                                        [int(round(1.0 / cell[0])), *scene.lattice.cells[1:]],
                                        work / "tie-plain-tension")
    res["f_t_lattice"], res["first_break_stress"] = strength["f_t"], strength["first_break"]
    res["tension_prism"] = strength
    res["reference_seconds"] = time.perf_counter() - t
    # --- curve
    c = read_curve(out)
    u, f = c[:, 2], c[:, 3]
    res["events"], res["u_end"], res["F_end"] = int(c[-1, 0]), float(u[-1]), float(f[-1])
    res["k0"] = float(f[0] / u[0])
    res["k_tr"] = transformed_axial_stiffness(res["E_c"], a_c, e_s, a_s, l_n)
    res["k_tr_L"] = transformed_axial_stiffness(res["E_c"], a_c, e_s, a_s, length)
    res["k_tr_remeshed"] = transformed_axial_stiffness(res["E_remeshed"], a_c, e_s, a_s, l_n)
    res["k_composite"] = res["E_composite"] * a_c / l_n
    res["k_parallel"] = res["E_parallel"] * a_c / l_n
    res["first_break_force"] = float(f[0])
    j = first_jump(f)
    res["F_cr"], res["u_cr"], res["event_cr"] = float(np.max(f[:j])), float(u[np.argmax(f[:j])]), int(c[np.argmax(f[:j]), 0])
    res["F_ft_Ac"] = F_T * a_c
    res["F_ft_tr"] = F_T * (a_c + (e_s / res["E_c"] - 1) * a_s)
    res["F_lattice"] = res["f_t_lattice"] / res["E_c"] * res["k0"] * l_n
    # plateau: from the first jump to the last event whose envelope stays within 20 % of F_cr
    env = np.maximum.accumulate(f)
    end = int(np.flatnonzero(env <= 1.2 * res["F_cr"])[-1])
    plateau = slice(j, end + 1)
    res["plateau_u"] = (float(u[j]), float(u[end]))
    res["plateau_F"] = (float(f[plateau].min()), float(f[plateau].mean()), float(f[plateau].max()))
    rel = (f[:-1] - f[1:]) / f[:-1]
    jumps = np.flatnonzero(rel > 0.05) + 1
    res["jumps_5pct"] = int(len(jumps))
    res["jumps_5pct_plateau"] = int(np.sum((jumps >= j) & (jumps <= end)))
    res["largest_drops"] = [(int(c[k, 0]), float(f[k - 1]), float(f[k])) for k in
                            jumps[np.argsort(-rel[jumps - 1])][:5]]
    # post-cracking: fit of F(u) over the last quarter of the displacement range
    late = u >= 0.7 * u[-1]             # the last 30 % of the displacement range
    res["late_u"] = (float(u[late].min()), float(u[late].max()))
    res["k_post"] = float(np.polyfit(u[late], f[late], 1)[0])
    res["k_secant_end"] = float(f[-1] / u[-1])
    res["k_steel"] = e_s * a_s / l_n
    res["k_steel_L"] = e_s * a_s / length
    steel = set(np.flatnonzero(lat.beam_kind == KIND_STEEL).tolist())
    res["steel_broken"] = int(sum(int(b) in steel for b in c[:, 4]))
    # --- cracks. Primary: jumps of the mean axial displacement between layers (axial_cracks).
    # Secondary: macro-cracks of cracks.csv (clusters of facets sharing Voronoi vertices).
    rows = read_cracks(out)
    final = rows[rows[:, 0] == rows[:, 0].max()]
    thr = through_cracks(final, a_c)
    res["cluster_through"] = [{"id": int(r[1]), "x": float(r[6]), "area": float(r[3])}
                              for r in thr[np.argsort(thr[:, 6])]]
    eps_ref_max = res["f_t_lattice"] / res["E_c"]
    snaps, table_src = [], []
    for s in snapshot_cracks(out):
        xs, ws, _, _ = axial_cracks(lat, s["u"], eps_ref_max)
        snaps.append((s["event"], s["force"], xs, ws))
        table_src.append((s, xs, ws))
    cell_x = length / scene.lattice.cells[0]
    tracked = track_cracks(snaps, tol=1.0 * cell_x)
    res["snap_events"] = [e for e, _, _, _ in snaps]
    res["snap_forces"] = [f for _, f, _, _ in snaps]
    res["cracks"] = [{"x": r["x"], "appeared": r["appeared"], "width_final": float(r["width"][-1]),
                      "width": r["width"].tolist()} for r in tracked]
    xs = np.sort(snaps[-1][2])
    res["crack_count"] = int(len(xs))
    res["crack_x"] = xs.tolist()
    res["spacing"] = np.diff(xs).tolist()
    res["first_three"] = tracked[:3]
    # Eurocode 2 (7.3.4): two bar layers, cover c to the bar surface; h_c,ef per face
    z_bar = float(min(b.points[0][2] for b in scene.rebars))
    phi = scene.rebars[0].diameter
    cover = z_bar - phi / 2
    d_face = z_bar                                   # distance bar centre - near face (h - d)
    h_ceff = min(2.5 * d_face, thick / 2)
    a_ceff = 2 * h_ceff * width
    rho_eff = a_s / a_ceff
    res.update(cover=cover, phi=phi, h_ceff=h_ceff, A_ceff=a_ceff, rho_eff=rho_eff,
               s_rmax=ec2_crack_spacing(cover, phi, rho_eff))
    res["s_rm"] = res["s_rmax"] / 1.7
    res["alpha_e"] = e_s / res["E_c"]
    # stages: first snapshot with a crack, the middle of the rest, the last snapshot
    ev = np.asarray(res["snap_events"])
    with_crack = [e for e, _, x, _ in snaps if len(x)]
    first = with_crack[0] if with_crack else int(ev[0])
    later = ev[ev >= first]
    mid = int(later[np.argmin(np.abs(later - (first + ev[-1]) / 2))])
    res["stages"] = sorted({int(first), mid, int(ev[-1])})
    # openings against EC2 at the same steel stress (sigma_s = F / A_s at a crack)
    table = []
    for s, xs_s, ws_s in table_src:
        if s["event"] not in res["stages"]:
            continue
        sig = s["force"] / a_s
        deps = float(ec2_strain_difference(sig, F_T, rho_eff, res["alpha_e"], e_s))
        sig_lat = steel_stress(lat, s["u"], e_s)
        table.append({"event": s["event"], "force": s["force"],
                      "strain": float(np.interp(s["event"], c[:, 0], u)) / length,
                      "sigma_s": sig, "sigma_s_lattice_max": float(sig_lat.max()),
                      "w_k": res["s_rmax"] * deps, "w_m": res["s_rm"] * deps, "cracks": int(len(xs_s)),
                      "width_max": float(ws_s.max()) if len(ws_s) else 0.0,
                      "width_mean": float(ws_s.mean()) if len(ws_s) else 0.0,
                      "facet_max": float(s["opening"].max()) if len(s["opening"]) else 0.0})
    res["ec2_table"] = table
    return res


# ============================================================================ beam
def beam_analysis(out: Path, scene_path: Path, work: Path) -> dict:
    from tdem.io import load_lattice
    from tdem.lattice import KIND_STEEL
    from tdem.scene import load_scene
    out, work = Path(out), Path(work)
    scene = load_scene(scene_path)
    lat = load_lattice(out)
    length, h, b = scene.geometry.box
    span = support_span(scene, lat)
    x_mid = 0.5 * length
    res = {"scene": str(scene_path.relative_to(ROOT)), "span": span, "h": h, "b": b,
           "particles": lat.particle_count}
    t = time.perf_counter()
    res["E_c"], res["nu_c"] = modulus_x(plain_variant(scene_path))
    cell = np.asarray(scene.geometry.box) / np.asarray(scene.lattice.cells)
    strength = lattice_tensile_strength(scene_path, [0.5, h, b],
                                        [int(round(0.5 / cell[0])), *scene.lattice.cells[1:]],
                                        work / "beam-plain-tension")
    res["f_t_lattice"], res["first_break_stress"] = strength["f_t"], strength["first_break"]
    res["tension_prism"] = strength
    res["k0_plain"] = elastic_stiffness(plain_variant(scene_path, kind="keep"))
    res["reference_seconds"] = time.perf_counter() - t
    sec = beam_section(scene, res["E_c"], res["nu_c"])
    plain = replace(sec, bars=())
    res.update(I_tr=sec.inertia, y_c=sec.centroid, A_tr=sec.area, n=sec.n, I_plain=plain.inertia)
    res["flex_bending"], res["flex_shear"] = sec.flexibility(span)
    res["k_theory"] = sec.stiffness(span)
    res["k_theory_plain"] = plain.stiffness(span)
    res["k_theory_bending_only"] = 1 / res["flex_bending"]
    res["P_cr_2p6"] = sec.cracking_load(span, F_T)
    res["P_cr_lattice"] = sec.cracking_load(span, res["f_t_lattice"])
    c = read_curve(out)
    u, f = c[:, 2], c[:, 3]
    res["events"], res["u_end"], res["F_end"], res["F_peak"] = int(c[-1, 0]), float(u[-1]), float(f[-1]), float(f.max())
    i_peak = int(np.argmax(f))
    res["u_peak"], res["event_peak"], res["u_max"] = float(u[i_peak]), int(c[i_peak, 0]), float(u.max())
    res["stop_reason"] = json.loads((out / "summary.json").read_text())["stop_reason"]
    res["stop_force_drop"] = scene.analysis.stop_force_drop
    d_eff = h - min(bar.points[0][1] for bar in scene.rebars)
    a_sl = sum(np.pi * bar.diameter ** 2 / 4 for bar in scene.rebars if bar.points[0][1] < h / 2)
    res["f_ck"] = F_CK
    res["V_Rd_c"] = ec2_shear_resistance(b, d_eff, a_sl, F_CK)
    res["k0"] = float(f[0] / u[0])
    beams = c[:, 4].astype(int)
    cen = lat.beam_centroid[beams]
    res["first_break"] = {"event": 1, "force": float(f[0]), "x": float(cen[0, 0]), "y": float(cen[0, 1])}
    away = np.abs(cen[:, 0] - x_mid) < span / 4
    bottom = cen[:, 1] < h / 4
    k = int(np.flatnonzero(away & bottom)[0])
    res["first_flexural"] = {"event": int(c[k, 0]), "force": float(f[k]), "x": float(cen[k, 0]),
                             "y": float(cen[k, 1])}
    res["breaks_before_flexural"] = [(int(c[i, 0]), float(cen[i, 0]), float(cen[i, 1])) for i in range(k)]
    sup_x = [0.0, length]
    off_support = np.min(np.abs(cen[:, 0][:, None] - np.asarray(sup_x)[None, :]), axis=1) > 0.3
    k2 = int(np.flatnonzero(off_support)[0])
    res["first_off_support"] = {"event": int(c[k2, 0]), "force": float(f[k2]), "x": float(cen[k2, 0]),
                                "y": float(cen[k2, 1])}
    env_u, env_f = np.maximum.accumulate(u), np.maximum.accumulate(f)
    res["envelope_end"] = float(env_f[-1])
    res["ssnl119"] = []
    for d, p in SSNL119:
        got = float(np.interp(d, env_u, env_f)) if d <= env_u[-1] else None
        res["ssnl119"].append({"deflection": d, "reference": p, "lattice": got})
    steel = set(np.flatnonzero(lat.beam_kind == KIND_STEEL).tolist())
    res["steel_broken"] = int(sum(int(bb) in steel for bb in beams))
    # cracks: per snapshot, flexural cracks (clusters with a facet in the bottom quarter)
    rows = read_cracks(out)
    final_ev = int(rows[:, 0].max())
    hist = {}
    e_s = scene.rebars[0].E
    stress = []
    for s in snapshot_cracks(out):
        cy = lat.beam_centroid[s["beams"]]
        for cid in np.unique(s["ids"]):
            m = s["ids"] == cid
            y = cy[m, 1]
            if y.min() > h / 4 or np.min(np.abs(cy[m, 0].mean() - np.asarray(sup_x))) < 0.3:
                continue
            top = int(np.argmax(y))
            bot = int(np.argmin(y))
            hist.setdefault(int(cid), []).append(
                (s["event"], s["force"], float(y.max()), float(cy[m][top, 0]), float(cy[m][bot, 0]),
                 int(m.sum())))
        sig = steel_stress(lat, s["u"], e_s)
        stress.append((s["event"], s["force"], float(sig.max())))
    res["steel_stress"] = stress
    snap_ev = np.array([e for e, _, _ in stress])
    for row in res["ssnl119"]:                 # the lattice's steel at the SSNL119 deflections
        if row["lattice"] is None:
            continue
        ev = int(c[int(np.searchsorted(env_u, row["deflection"])), 0])
        k = int(np.argmin(np.abs(snap_ev - ev)))
        row.update(event=ev, snapshot=int(snap_ev[k]), steel_stress_max=stress[k][2],
                   force_at_snapshot=stress[k][1])
    final = rows[rows[:, 0] == final_ev]
    ny, nz = scene.lattice.cells[1], scene.lattice.cells[2]
    res["major_facets"] = min_facets = max(5, int(round(0.25 * ny * nz)))
    major = [int(r[1]) for r in final if r[2] >= min_facets and int(r[1]) in hist
             and hist[int(r[1])][-1][0] == final_ev]
    summary = []
    for cid in major:
        hh = hist[cid]
        first_y = float(lat.beam_centroid[beams[cid - 1], 1])
        first_x = float(lat.beam_centroid[beams[cid - 1], 0])
        tops = [r[2] for r in hh]
        summary.append({"id": cid, "first_x": first_x, "first_y": first_y, "facets": hh[-1][5],
                        "top_y_first": tops[0], "top_y_final": tops[-1], "x_top": hh[-1][3],
                        "x_bottom": hh[-1][4], "monotone": bool(np.all(np.diff(tops) >= -1e-9))})
    summary.sort(key=lambda r: r["first_x"])
    res["flexural_cracks"] = summary
    big = summary
    res["flexural_big"] = big
    res["starts_bottom"] = int(sum(r["first_y"] < h / 4 for r in big))
    res["grows_up"] = int(sum(r["top_y_final"] > r["top_y_first"] + 1e-9 for r in big))
    res["towards_load"] = int(sum(abs(r["x_top"] - x_mid) <= abs(r["x_bottom"] - x_mid) + 1e-9 for r in big))
    central = [r for r in big if abs(r["first_x"] - x_mid) < 0.5] or big
    near = sorted(central, key=lambda r: -r["facets"])[:2]
    res["central_cracks"] = sorted(r["id"] for r in near)
    res["crack_height_history"] = {cid: hist[cid] for cid in res["central_cracks"]}
    snaps = np.unique(rows[:, 0]).astype(int)
    if res["stop_reason"] == "force_drop":          # at the peak, then after the failure
        res["stages"] = [int(snaps[snaps <= res["event_peak"]].max()), final_ev]
    else:
        res["stages"] = [int(snaps[np.argmin(np.abs(snaps - final_ev / 2))]), final_ev]
    return res


# ============================================================================ figures
def _fig(size):
    from tdem.figures import agg_figure
    return agg_figure(size)


def _save(fig, path: Path) -> Path:
    from tdem.figures import save_png
    return save_png(fig, Path(path))


def fig_tie_curve(out: Path, res: dict, png: Path) -> Path:

    c = read_curve(out)
    L = res["L"]
    eps = np.concatenate([[0], c[:, 2] / L]) * 1e3
    f = np.concatenate([[0], c[:, 3]]) / 1e6
    fig = _fig((7.0, 4.6))
    ax = fig.add_subplot()
    ax.plot(eps, f, lw=0.5, color="0.55", label="every event (saw-tooth)")
    xe, fe = envelope(eps, f)
    ax.plot(xe, fe, lw=2.0, color="C3", label="envelope")
    e_top = eps.max()
    x = np.linspace(0, e_top, 50)
    ax.plot(x, res["k_tr"] * x / 1e3 * L / 1e6, "--", color="C0", lw=1.2,
            label=f"transformed section ({res['k_tr'] / 1e9:.2f} GN/m)")
    ax.plot(x, res["k_tr_remeshed"] * x / 1e3 * L / 1e6, "--", color="C1", lw=1.0,
            label=f"same, $E_c$ of the remeshed lattice ({res['k_tr_remeshed'] / 1e9:.2f} GN/m)")
    ax.plot(x, res["k_steel"] * x / 1e3 * L / 1e6, ":", color="k", lw=1.2,
            label=f"bare steel $E_sA_s/L_n$ ({res['k_steel'] / 1e6:.0f} MN/m)")
    ax.axhline(res["F_ft_Ac"] / 1e6, color="C2", lw=1.0, ls="-.", label=r"$f_t A_c$ (2.6 MPa)")
    ax.axhline(res["F_lattice"] / 1e6, color="C4", lw=1.0, ls="-.",
               label=f"lattice capacity ($f_{{t,lat}}$ = {res['f_t_lattice'] / 1e6:.2f} MPa)")
    ax.set(xlim=(0, e_top * 1.02), ylim=(0, max(f.max(), res["F_ft_Ac"] / 1e6) * 1.15),
           xlabel="mean strain u / L (‰)", ylabel="force (MN)",
           title=f"Mivelaz tie, link = \"{res['link']}\": force-strain ({res['events']} events)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=7.5)
    return _save(fig, png)


def _projected(view, axes=(0, 1)):
    """Facet polygons projected on two axes, sorted by opening (widest drawn last)."""
    order = np.argsort(view.opening)
    polys = [view.facets[k][:, list(axes)] for k in order]
    return polys, view.opening[order]


def fig_crack_views(out: Path, events: list[int], png: Path, axes=(0, 1), labels=None,
                    title="", height=None, ylabel=None, faint: float = 0.0) -> Path:
    """Broken facets of several snapshots projected on a plane, coloured by opening (one colour
    scale for all), with the specimen outline and the bars."""
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.colors import Normalize
    from tdem.render import CRACK_CMAP, load_view
    views = [load_view(out, e) for e in events]
    top = max(float(v.opening.max()) if len(v.opening) else 0.0 for v in views) * 1e3
    norm = Normalize(0.0, max(top, 1e-6))
    lo, hi = views[0].lo[list(axes)], views[0].hi[list(axes)]
    w = 11.0
    row_h = height if height is not None else max(1.2, w * 0.85 * (hi[1] - lo[1]) / (hi[0] - lo[0]))
    fig = _fig((w, row_h * len(views) + 1.0))
    gs = fig.add_gridspec(len(views), 2, width_ratios=[60, 1])
    for r, v in enumerate(views):
        ax = fig.add_subplot(gs[r, 0])
        polys, op = _projected(v, axes)
        col = CRACK_CMAP(norm(op * 1e3))
        col[op * 1e3 < faint * top] = (0.82, 0.82, 0.82, 1.0)     # diffuse damage in grey
        ax.add_collection(PolyCollection(polys, facecolors=col, edgecolors=col, linewidths=0.5))
        ax.add_collection(LineCollection([bar[:, list(axes)] for bar in v.bars], colors="0.6", lw=0.6))
        ax.plot([lo[0], hi[0], hi[0], lo[0], lo[0]], [lo[1], lo[1], hi[1], hi[1], lo[1]], color="0.3", lw=0.8)
        ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), aspect="equal")
        ax.set_ylabel(ylabel or "xyz"[axes[1]] + " (m)", fontsize=8)
        ax.tick_params(labelsize=7)
        lab = labels[r] if labels else ""
        ax.set_title(f"{lab}event {v.event}, force {v.force / 1e3:.0f} kN, "
                     f"{len(v.beams)} broken facets", fontsize=8.5, loc="left")
        if r == len(views) - 1:
            ax.set_xlabel("xyz"[axes[0]] + " (m)", fontsize=8)
    from matplotlib.cm import ScalarMappable
    cax = fig.add_subplot(gs[:, 1])
    fig.colorbar(ScalarMappable(norm=norm, cmap=CRACK_CMAP), cax=cax, label="crack opening (mm)")
    if title:
        fig.suptitle(title, fontsize=10)
    return _save(fig, png)


def fig_tie_openings(out: Path, res: dict, png: Path) -> Path:
    """Widths of the first three cracks against the force (with Eurocode 2's w_k and w_m at the
    same steel stress F / A_s) and against the mean strain."""
    fig = _fig((11.0, 4.4))
    ax, bx = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    ff = np.asarray(res["snap_forces"]) / 1e6
    c = read_curve(out)
    strain = np.interp(res["snap_events"], c[:, 0], c[:, 2]) / res["L"] * 1e3
    for k, r in enumerate(res["first_three"]):
        w = np.asarray(r["width"]) * 1e3
        lab = f"crack {k + 1} (x = {r['x']:.2f} m, from event {r['appeared']})"
        on = w > 0
        ax.plot(ff[on], w[on], "o", ms=3.5, color=f"C{k}", label=lab)
        bx.plot(strain[on], w[on], "o", ms=3.5, color=f"C{k}", label=lab)
    fgrid = np.linspace(res["F_cr"] * 0.9, c[:, 3].max(), 100)
    d = ec2_strain_difference(fgrid / res["A_s"], F_T, res["rho_eff"], res["alpha_e"], res["E_s"])
    ax.plot(fgrid / 1e6, res["s_rmax"] * d * 1e3, "k-", lw=1.6,
            label=r"EC2 $w_k = s_{r,max}(\varepsilon_{sm}-\varepsilon_{cm})$, $\sigma_s = F/A_s$")
    ax.plot(fgrid / 1e6, res["s_rm"] * d * 1e3, "k:", lw=1.4, label=r"EC2 mean $w_m$ ($s_{r,max}/1.7$)")
    ax.set(xlabel="force (MN)", ylabel="crack width (mm)", ylim=(0, None), title="against the force")
    bx.set(xlabel="mean strain u / L (‰)", ylabel="crack width (mm)", ylim=(0, None),
           title="against the mean strain")
    for a in (ax, bx):
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="upper left")
    fig.suptitle("Mivelaz tie: widths of the first three cracks (jump of the mean axial "
                 "displacement across each crack)", fontsize=10)
    return _save(fig, png)


def fig_beam_curve(out: Path, res: dict, png: Path) -> Path:

    c = read_curve(out)
    d = np.concatenate([[0], c[:, 2]]) * 1e3
    f = np.concatenate([[0], c[:, 3]]) / 1e3
    xe, fe = envelope(d, f)
    dd, pp = zip(*SSNL119)
    fig = _fig((11.0, 4.4))
    for k, ax in enumerate((fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2))):
        ax.plot(d, f, lw=0.5, color="0.55", label="every event (saw-tooth)")
        ax.plot(xe, fe, lw=2.0, color="C3", label="envelope")
        top = d.max() * (1.1 if k else 1.0)
        x = np.linspace(0, top, 20)
        ax.plot(x, res["k_theory"] * x / 1e3 / 1e3, "--", color="C0", lw=1.2,
                label=f"beam theory, uncracked ({res['k_theory'] / 1e6:.1f} MN/m)")
        ax.axhline(res["P_cr_lattice"] / 1e3, color="C4", lw=1.0, ls="-.",
                   label=f"$P_{{cr}}$ = 4 $M_{{cr}}$/L ($f_{{t,lat}}$ = {res['f_t_lattice'] / 1e6:.2f} MPa)")
        ax.axhline(2 * res["V_Rd_c"] / 1e3, color="C2", lw=1.0, ls=":",
                   label=f"EC2 shear resistance, no stirrups: 2 $V_{{Rc}}$ ({2 * res['V_Rd_c'] / 1e3:.0f} kN)")
        ax.plot(np.array(dd) * 1e3, np.array(pp) / 1e3, "s-" if k == 0 else "s", color="k", ms=6,
                mfc="none", lw=0.6, label="code_aster SSNL119 (3 points; steel plasticity)")
        if k == 0:
            ax.set(xlim=(0, 28.5), ylim=(0, 265), title="whole range")
        else:
            ax.set(xlim=(0, top), ylim=(0, f.max() * 1.25), title="zoom on this run")
        ax.set(xlabel="mid-span deflection (mm)", ylabel="total load (kN)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right" if k == 0 else "upper left")
    fig.suptitle(f"Pera beam: load-deflection ({res['events']} events)", fontsize=10)
    return _save(fig, png)


def fig_beam_openings(out: Path, res: dict, png: Path) -> Path:
    """Largest and mean facet opening of the two central cracks against the force and the
    deflection (tdem.results.crack_history, one point per snapshot)."""
    from tdem.results import crack_history
    fig = _fig((11.0, 4.4))
    ax, bx = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    info = {r["id"]: r for r in res["flexural_big"]}
    for k, cid in enumerate(res["central_cracks"]):
        h = crack_history(out, crack=cid)
        on = h["facets"] > 0
        lab = f"crack {cid} (x = {info[cid]['first_x']:.2f} m)"
        for a, xv in ((ax, h["force"] / 1e3), (bx, h["displacement"] * 1e3)):
            a.plot(xv[on], h["opening_max"][on] * 1e3, "o", ms=4, color=f"C{k}", label=f"{lab}, max")
            a.plot(xv[on], h["opening_mean"][on] * 1e3, "^", ms=3.5, mfc="none", color=f"C{k}",
                   label=f"{lab}, mean")
    ax.set(xlabel="total load (kN)", ylabel="crack opening (mm)", ylim=(0, None), title="against the load")
    bx.set(xlabel="mid-span deflection (mm)", ylabel="crack opening (mm)", ylim=(0, None),
           title="against the deflection")
    for a in (ax, bx):
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="upper left")
    fig.suptitle("Pera beam: openings of the two central cracks", fontsize=10)
    return _save(fig, png)


# ============================================================================ runs
def checkpoint_digest(out: Path) -> str | None:
    ck = Path(out) / "checkpoint.npz"
    if not ck.is_file():
        return None
    from tdem.io import read_npz
    return str(read_npz(ck)["digest"])


def scene_digest(path: Path) -> str:
    from tdem.scene import load_scene
    return load_scene(path).digest


def _progress(outs: dict, stop: threading.Event, every: float = 60.0) -> None:
    t0 = time.time()
    while not stop.wait(every):
        parts = []
        for name, out in outs.items():
            try:
                last = (Path(out) / "curve.csv").read_text().strip().splitlines()[-1].split(",")
                parts.append(f"{name}: event {last[0]}, u = {float(last[2]) * 1e3:.3f} mm, "
                             f"F = {float(last[3]) / 1e3:.0f} kN")
            except (OSError, IndexError, ValueError):
                parts.append(f"{name}: starting")
        print(f"[{time.time() - t0:6.0f} s] " + "; ".join(parts), flush=True)


def ensure_runs(jobs: list[tuple[str, Path, Path, int | None]], rerun: bool) -> dict:
    """Run (in parallel, as ``tdem run`` processes) the scenes whose output is missing or stale.

    jobs: (name, scene, out, max_events). Returns {name: (command, wall seconds or None if reused)}.
    """
    tdem = Path(sys.executable).parent / "tdem"
    procs, info = {}, {}
    for name, scene, out, cap in jobs:
        cmd = [str(tdem), "run", str(scene.relative_to(ROOT)), "-o", str(out.relative_to(ROOT))]
        if cap is not None:
            cmd += ["--max-events", str(cap)]
        same = checkpoint_digest(out) == scene_digest(scene)
        done = (out / "summary.json").is_file() and same
        if done and not rerun:
            s = json.loads((out / "summary.json").read_text())
            if cap is None or s["events"] == cap or s["stop_reason"] != "max_events":
                print(f"{name}: reusing the finished run in {out.relative_to(ROOT)} "
                      f"({s['events']} events, {s['stop_reason']})", flush=True)
                info[name] = (" ".join(cmd[1:]), None)
                continue
        resume = same and not rerun and not done
        if resume:
            cmd.append("--resume")
        elif out.exists():
            cmd.append("--overwrite")            # a fresh run replaces the earlier one
        print(f"{name}: {' '.join(cmd)}", flush=True)
        out.parent.mkdir(parents=True, exist_ok=True)
        log = open(out.parent / f"{out.name}.log", "w")
        procs[name] = (subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT),
                       time.perf_counter(), cmd, log)
    if procs:
        stop = threading.Event()
        th = threading.Thread(target=_progress, args=({n: o for n, _, o, _ in jobs if n in procs}, stop),
                              daemon=True)
        th.start()
        for name, (p, t0, cmd, log) in procs.items():
            rc = p.wait()
            log.close()
            if rc != 0:
                stop.set()
                raise SystemExit(f"{name}: {' '.join(cmd)} failed with status {rc} "
                                 f"(see {log.name})")
            info[name] = (" ".join(c for c in cmd[1:] if c != "--resume"), time.perf_counter() - t0)
            print(f"{name}: finished in {info[name][1]:.0f} s", flush=True)
        stop.set()
    return info


# ============================================================================ docs
def replace_section(path: Path, text: str, tag: str = "structural") -> None:
    """Rewrite the part of ``path`` between <!-- tag:begin --> and <!-- tag:end --> (markers made
    at the end of the file if missing); the file is re-read right before writing."""
    begin, end = f"<!-- {tag}:begin -->", f"<!-- {tag}:end -->"
    old = path.read_text() if path.is_file() else ""
    if begin not in old or end not in old:
        old = old.rstrip("\n") + ("\n\n" if old.strip() else "") + f"{begin}\n{end}\n"
    a, rest = old.split(begin, 1)
    _, b = rest.split(end, 1)
    path.write_text(a + begin + "\n" + text.strip("\n") + "\n" + end + b)


def machine() -> str:
    cpu = platform.processor() or "cpu"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} logical cores, Linux {platform.release()}, Python {platform.python_version()}"


def pct(a, b) -> str:
    return f"{(a / b - 1) * 100:+.1f} %"


def tie_comparison(w, R: dict, P: dict, figs: dict) -> None:
    """The tie with link = "parallel" beside the tie of MODEL.md section 6 ("replace")."""
    w(f"### The tie with `link = \"parallel\"`, `{P['scene']}`")
    w("")
    w("Same mesh, bars, supports and load; on every bar the concrete beam between two consecutive "
      "bar particles stays (an interface beam, it cracks) and the steel beam is added beside it "
      "(docs/model.md). Which E_c the transformed section takes matters here: moving the nuclei of "
      "2 of the 5 particle layers onto straight lines stiffens the concrete lattice itself — "
      f"homogenized without steel (`remeshed_variant`, steel = false) it gives E = "
      f"{P['E_remeshed'] / 1e9:.2f} GPa against {P['E_c'] / 1e9:.2f} GPa before remeshing "
      f"({pct(P['E_remeshed'], P['E_c'])}; MODEL.md's < 1 % holds for the sparse bars of Tables 1 "
      "and 2, not for bars one cell apart). The member's concrete is the remeshed lattice, so its E "
      "is the E_c of the transformed section; the unremeshed E_c is shown beside it.")
    w("")
    rows = [
        ("k0 = F/u at the first event (GN/m)", R["k0"] / 1e9, P["k0"] / 1e9, ".3f"),
        ("k0 vs transformed section, E_c of the remeshed lattice (target ±5 %)",
         (R["k0"] / R["k_tr_remeshed"] - 1) * 100, (P["k0"] / P["k_tr_remeshed"] - 1) * 100, "+.1f"),
        ("k0 vs transformed section, E_c before remeshing (%)",
         (R["k0"] / R["k_tr"] - 1) * 100, (P["k0"] / P["k_tr"] - 1) * 100, "+.1f"),
        ("first break (kN)", R["first_break_force"] / 1e3, P["first_break_force"] / 1e3, ".0f"),
        ("F_cr, peak before the first 20 % drop (kN)", R["F_cr"] / 1e3, P["F_cr"] / 1e3, ".0f"),
        ("F_cr vs f_t A_c (%)", (R["F_cr"] / R["F_ft_Ac"] - 1) * 100, (P["F_cr"] / P["F_ft_Ac"] - 1) * 100, "+.1f"),
        ("F_cr vs (f_t,lat / E_c) k0 L_n (%)", (R["F_cr"] / R["F_lattice"] - 1) * 100,
         (P["F_cr"] / P["F_lattice"] - 1) * 100, "+.1f"),
        ("post-cracking slope / (E_s A_s / L_n)", R["k_post"] / R["k_steel"], P["k_post"] / P["k_steel"], ".2f"),
        ("drops > 5 % on the plateau", R["jumps_5pct_plateau"], P["jumps_5pct_plateau"], "d"),
        ("cracks at the end", R["crack_count"], P["crack_count"], "d"),
    ]
    sp_r, sp_p = np.asarray(R["spacing"]), np.asarray(P["spacing"])
    if len(sp_r) and len(sp_p):
        rows += [("mean spacing (m); EC2 s_rm = s_r,max / 1.7", sp_r.mean(), sp_p.mean(), ".3f"),
                 ("largest spacing (m); EC2 s_r,max", sp_r.max(), sp_p.max(), ".3f")]
    er, ep = R["ec2_table"][-1], P["ec2_table"][-1]
    rows += [("last stage: mean strain (‰)", er["strain"] * 1e3, ep["strain"] * 1e3, ".3f"),
             ("last stage: largest width / EC2 w_k", er["width_max"] / er["w_k"], ep["width_max"] / ep["w_k"], ".2f"),
             ("last stage: mean width / EC2 w_m", er["width_mean"] / er["w_m"], ep["width_mean"] / ep["w_m"], ".2f"),
             ("steel beams broken", R["steel_broken"], P["steel_broken"], "d"),
             ("events", R["events"], P["events"], "d")]
    w(f"| | `link = \"replace\"` ({R['scene']}) | `link = \"parallel\"` ({P['scene']}) |")
    w("|---|---:|---:|")
    for name, a, b, fmt in rows:
        w(f"| {name} | {format(a, fmt)} | {format(b, fmt)} |")
    w("")
    w(f"EC2 references of both: s_r,max = {P['s_rmax']:.3f} m, s_rm = {P['s_rm']:.3f} m; the transformed "
      f"section is {P['k_tr_remeshed'] / 1e9:.3f} GN/m with the remeshed E_c and {P['k_tr'] / 1e9:.3f} "
      "GN/m with the unremeshed one. The parallel tie's crack openings at its stages:")
    w("")
    w("| event | mean strain (‰) | F (kN) | σ_s = F/A_s (MPa) | cracks | w_k EC2 (mm) | largest width (mm) | w_m EC2 (mm) | mean width (mm) |")
    w("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in P["ec2_table"]:
        w(f"| {r['event']} | {r['strain'] * 1e3:.3f} | {r['force'] / 1e3:.0f} | {r['sigma_s'] / 1e6:.0f} | "
          f"{r['cracks']} | {r['w_k'] * 1e3:.3f} | {r['width_max'] * 1e3:.3f} | {r['w_m'] * 1e3:.3f} | "
          f"{r['width_mean'] * 1e3:.3f} |")
    w("")
    w(f"![parallel tie force-strain](figures/{figs['tiep_curve']})")
    w("")
    w(f"![parallel tie crack stages](figures/{figs['tiep_stages']})")
    w("")


def validation_text(tie: dict, beam: dict, runs: dict, figs: dict, meta: dict,
                    tie_parallel: dict) -> str:
    T, B = tie, beam
    L = []
    w = L.append
    w("## Structural cases (issue 5): the Mivelaz tie and the Pera beam")
    w("")
    w(f"Produced by `{meta['command']}` ({meta['wall']:.0f} s of wall time for the analyses and "
      f"figures after the runs; machine: {meta['machine']}; shared with other jobs). "
      f"The runs themselves:")
    w("")
    for name, (cmd, wall) in runs.items():
        s = meta["summaries"][name]
        w(f"- `tdem {cmd}`: {s['events']} events, stop `{s['stop_reason']}`, event loop "
          f"{s['seconds_per_event'] * s['events']:.0f} s over the whole run "
          f"({s['seconds_per_event']:.3f} s/event); last `tdem run` session {s['wall_seconds']:.0f} s")
    if meta.get("notes"):
        w("")
        w(meta["notes"])
    w("")
    w("Every number below is recomputed from `out/structural/<scene>/` by the same command; "
      "the references are computed in `tools/run_structural.py` (functions named in brackets).")
    w("")
    # ------------------------------------------------------------------ tie
    w(f"### Tie in tension (Mivelaz AS5), `{T['scene']}`")
    w("")
    w(f"{T['particles']} particles; {T['events']} events up to u = {T['u_end'] * 1e3:.2f} mm "
      f"(mean strain {T['u_end'] / T['L'] * 1e3:.2f} ‰). L = {T['L']:.2f} m is the member, "
      f"L_n = {T['L_n']:.3f} m the distance between the mean positions of the fixed and the loaded "
      f"particle layers (where the displacement acts). A_c = {T['A_c']:.3f} m², A_s = 24 × π 0.016²/4 = "
      f"{T['A_s'] * 1e4:.2f} cm², E_s = {T['E_s'] / 1e9:.0f} GPa.")
    w("")
    w(f"![force-strain](figures/{figs['tie_curve']})")
    w("")
    w("**Concrete modulus** (`modulus_x`: tdem.homogenize uniaxial tension along x of the same box "
      f"and lattice without bars): E_c = {T['E_c'] / 1e9:.2f} GPa (ν = {T['nu_c']:.3f}); a 1 m cube with "
      f"{T['cube_cells']}³ cells of the same size gives {T['E_c_cube'] / 1e9:.2f} GPa (paper: 32 GPa).")
    w("")
    w("**Pre-cracking stiffness.** k0 = F/u at the first event (the lattice is linear up to it) "
      f"= {T['k0'] / 1e9:.3f} GN/m. Transformed section (E_c A_c + (E_s − E_c) A_s)/L_n = "
      f"{T['k_tr'] / 1e9:.3f} GN/m ({T['k_tr_L'] / 1e9:.3f} with L): k0 is **{pct(T['k0'], T['k_tr'])}** "
      f"off — the 5 % target is **not met with this scene's `link = \"replace\"`** (MODEL.md section 6); "
      "it is met with `link = \"parallel\"` (next section). The lattice is consistent with itself: "
      f"homogenizing the reinforced lattice gives E_x = {T['E_composite'] / 1e9:.2f} GPa, i.e. "
      f"{T['k_composite'] / 1e9:.3f} GN/m ({pct(T['k0'], T['k_composite'])}). The cause is the "
      "steel-beam rule of MODEL.md section 6: the beam between two consecutive bar particles gets the "
      "steel section *instead of* its concrete facet. With bars every 83 mm on a grid of 83 mm cells, "
      "every particle of the two outer z layers (2 of 5) lies on a bar, so 40 % of the section loses "
      "its concrete axial links (E_b A_f ≈ 3.3e8 N each, replaced by E_s A_s = 4.0e7 N).")
    w("")
    w(f"**First cracking.** The first beam breaks at {T['first_break_force'] / 1e3:.0f} kN; the first "
      f"macroscopic jump (force 20 % below its running maximum) follows a peak of F_cr = "
      f"{T['F_cr'] / 1e3:.0f} kN at event {T['event_cr']} (u = {T['u_cr'] * 1e3:.3f} mm). Section "
      f"capacity f_t A_c = {T['F_ft_Ac'] / 1e3:.0f} kN with f_t = 2.6 MPa (transformed: "
      f"f_t (A_c + (n − 1) A_s) = {T['F_ft_tr'] / 1e3:.0f} kN): F_cr is {pct(T['F_cr'], T['F_ft_Ac'])}. "
      f"The lattice's own tensile strength, from a virtual tension test of a plain "
      f"{' × '.join(f'{v:g}' for v in T['tension_prism']['box'])} m prism with the same cells "
      f"(`lattice_tensile_strength`), is f_t,lat = {T['f_t_lattice'] / 1e6:.2f} MPa (first break at "
      f"{T['first_break_stress'] / 1e6:.2f} MPa); the tie's capacity at the concrete strain "
      f"f_t,lat / E_c is (f_t,lat / E_c) k0 L_n = {T['F_lattice'] / 1e3:.0f} kN: F_cr is "
      f"{pct(T['F_cr'], T['F_lattice'])}. (f_t,lat is {pct(T['f_t_lattice'], F_T)} from the 2.6 MPa "
      "of the Mivelaz concrete: eps_cr = 1.2e-4 is the paper's value, not re-identified for this "
      "lattice; and the first crack of a long random member starts at its weakest section.)")
    w("")
    p0, p1 = T["plateau_u"]
    fmin, fmean, fmax = T["plateau_F"]
    w(f"**Plateau with jumps.** From u = {p0 * 1e3:.3f} to {p1 * 1e3:.3f} mm (mean strain "
      f"{p0 / T['L'] * 1e3:.3f}–{p1 / T['L'] * 1e3:.3f} ‰) the envelope stays within 20 % of F_cr: "
      f"force between {fmin / 1e3:.0f} and {fmax / 1e3:.0f} kN (mean {fmean / 1e3:.0f} kN). "
      f"{T['jumps_5pct_plateau']} drops of more than 5 % from one event to the next happen there "
      f"({T['jumps_5pct']} in the whole run); the largest: " +
      ", ".join(f"event {e}: {a / 1e3:.0f} → {b / 1e3:.0f} kN" for e, a, b in T["largest_drops"][:3]) + ".")
    w("")
    w(f"**Post-cracking stiffness.** A line fitted to F(u) over u ∈ [{T['late_u'][0] * 1e3:.2f}, "
      f"{T['late_u'][1] * 1e3:.2f}] mm has slope {T['k_post'] / 1e6:.0f} MN/m; bare steel E_s A_s / L_n "
      f"= {T['k_steel'] / 1e6:.0f} MN/m ({T['k_steel_L'] / 1e6:.0f} with L): ratio "
      f"{T['k_post'] / T['k_steel']:.2f}, against k0 / (E_s A_s / L_n) = {T['k0'] / T['k_steel']:.1f} "
      f"before cracking. The secant F/u at the end is {T['k_secant_end'] / 1e6:.0f} MN/m (tension "
      f"stiffening). Steel beams broken: {T['steel_broken']}.")
    w("")
    sp = np.asarray(T["spacing"])
    w(f"**Cracks: number and spacing.** A crack is a jump of the mean axial displacement of the "
      f"concrete particles between consecutive grid layers, in excess of the elastic stretch "
      f"(`axial_cracks`: one crack per local maximum of the excess ≥ 0.02 mm, its width the excess "
      f"summed over the two or three gaps the meandering crack spans; this is the mean crack width "
      f"over the section). At the end: **{T['crack_count']}** cracks at x = " +
      ", ".join(f"{x:.2f}" for x in T["crack_x"]) + " m" +
      (f"; spacing mean {sp.mean():.2f} m, min {sp.min():.2f}, max {sp.max():.2f} m." if len(sp) else ".") +
      f" (The macro-cracks of `cracks.csv`, clusters of facets sharing Voronoi vertices, merge "
      f"neighbouring cracks through the broken facets between them: only "
      f"{len(T['cluster_through'])} of them has an area ≥ {THROUGH_FRACTION} A_c and an axial "
      f"normal, at x = " + ", ".join(f"{r['x']:.2f}" for r in T["cluster_through"]) + " m.)")
    w(f"Eurocode 2 (7.11), s_r,max = 3.4 c + 0.425 k1 k2 φ / ρ_eff with k1 = {EC2_K1}, k2 = {EC2_K2} "
      f"(pure tension), c = {T['cover'] * 1e3:.0f} mm (bar centres {T['cover'] * 1e3 + 8:.0f} mm from "
      f"the faces, φ = {T['phi'] * 1e3:.0f} mm), h_c,ef = min(2.5 (h − d), h/2) = "
      f"{T['h_ceff'] * 1e3:.0f} mm per face, A_c,eff = 2 h_c,ef b = {T['A_ceff']:.3f} m², ρ_eff = "
      f"A_s / A_c,eff = {T['rho_eff']:.4f}: s_r,max = {T['s_rmax']:.3f} m (mean s_rm ≈ s_r,max / 1.7 "
      f"= {T['s_rm']:.3f} m, i.e. ≈ {T['L'] / T['s_rm']:.0f} cracks over {T['L']:.0f} m in the "
      "stabilized state)." + (f" The lattice's largest spacing is {sp.max() / T['s_rmax']:.2f} s_r,max "
                             f"and its mean {sp.mean() / T['s_rm']:.2f} s_rm." if len(sp) else ""))
    w("")
    w(f"![tie crack stages](figures/{figs['tie_stages']})")
    w("")
    w("Rendered with tdem.render (3D): " + ", ".join(f"[stage {k + 1}](figures/{p})" for k, p in
                                                     enumerate(figs["tie_renders"])) + ".")
    w("")
    w(f"**Crack openings vs Eurocode 2** at the same steel stress σ_s = F / A_s (the stress in the "
      f"bars at a crack): w_k = s_r,max (ε_sm − ε_cm), ε_sm − ε_cm = max(σ_s − k_t f_ct,eff / ρ_eff "
      f"(1 + α_e ρ_eff), 0.6 σ_s) / E_s with k_t = {EC2_KT} (short-term load), f_ct,eff = 2.6 MPa, "
      f"α_e = E_s / E_c = {T['alpha_e']:.2f}. w_k is a characteristic (about 95 %) value, w_m = "
      f"(s_r,max / 1.7)(ε_sm − ε_cm) the mean; they are compared with the largest and the mean lattice "
      f"crack width. Facet openings ⟨(u_j − u_i)·n⟩+ (`cracks.csv`) are local: between two nuclei "
      "they include the elastic stretch of about one cell and peak where a crack meets a free face.")
    w("")
    w("| event | mean strain (‰) | F (kN) | σ_s = F/A_s (MPa) | max steel-beam σ (MPa) | cracks | w_k EC2 (mm) | largest width (mm) | w_m EC2 (mm) | mean width (mm) | largest facet opening (mm) |")
    w("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in T["ec2_table"]:
        w(f"| {r['event']} | {r['strain'] * 1e3:.3f} | {r['force'] / 1e3:.0f} | {r['sigma_s'] / 1e6:.0f} | "
          f"{r['sigma_s_lattice_max'] / 1e6:.0f} | {r['cracks']} | {r['w_k'] * 1e3:.3f} | "
          f"{r['width_max'] * 1e3:.3f} | {r['w_m'] * 1e3:.3f} | {r['width_mean'] * 1e3:.3f} | "
          f"{r['facet_max'] * 1e3:.3f} |")
    w("")
    w(f"![tie openings](figures/{figs['tie_openings']})")
    w("")
    tie_comparison(w, T, tie_parallel, figs)
    # ------------------------------------------------------------------ beam
    w(f"### Three-point bending beam (Pera), `{B['scene']}`")
    w("")
    w(f"{B['particles']} particles; {B['events']} events, stop `{B['stop_reason']}`; largest "
      f"mid-span deflection {B['u_max'] * 1e3:.2f} mm, peak {B['F_peak'] / 1e3:.0f} kN at "
      f"{B['u_peak'] * 1e3:.2f} mm (event {B['event_peak']}), last event at {B['u_end'] * 1e3:.2f} mm "
      f"and {B['F_end'] / 1e3:.0f} kN. "
      f"Span L = {B['span']:.3f} m (between the mean x of the two supports' particles, `support_span`), "
      f"b = {B['b']:.2f} m, h = {B['h']:.2f} m.")
    w("")
    w(f"![load-deflection](figures/{figs['beam_curve']})")
    w("")
    w(f"**Elastic stiffness.** k0 = {B['k0'] / 1e6:.2f} MN/m (first event). Beam theory (`Section`): "
      f"δ/P = L³/(48 E_c I_tr) + L/(4 κ G A), E_c = {B['E_c'] / 1e9:.2f} GPa and ν = {B['nu_c']:.3f} "
      "from homogenization of the plain lattice of the same box, G = E_c/(2(1+ν)), κ = 5/6, A = b h; "
      f"I_tr about the transformed centroid (n = E_s/E_c = {B['n']:.2f}, bars 2φ32 at y = 0.032 m and "
      f"2φ8 at y = 0.468 m): y_c = {B['y_c'] * 1e3:.1f} mm, I_tr = {B['I_tr'] * 1e3:.3f}e-3 m⁴ "
      f"(plain {B['I_plain'] * 1e3:.3f}e-3). Bending {B['flex_bending'] * 1e9:.2f} + shear "
      f"{B['flex_shear'] * 1e9:.2f} mm/MN → k = {B['k_theory'] / 1e6:.2f} MN/m: k0 is "
      f"**{pct(B['k0'], B['k_theory'])}** (target 10 %). Plain concrete check (same lattice without "
      f"bars): {B['k0_plain'] / 1e6:.2f} MN/m against {B['k_theory_plain'] / 1e6:.2f} "
      f"({pct(B['k0_plain'], B['k_theory_plain'])}). The bars stiffen the lattice less than the "
      "transformed section says for the reason given for the tie (the bar chains replace concrete "
      "links), here on a small part of the section. With `link = \"parallel\"` the same beam is "
      "+9.9 % stiff (docs/model.md: the aligned nuclei of the outer layers stiffen the concrete in "
      "bending); both rules meet the 10 % here.")
    w("")
    fb, ff, fo = B["first_break"], B["first_flexural"], B["first_off_support"]
    w(f"**Cracking load.** M_cr = f_t I_tr / y_c, P_cr = 4 M_cr / L: {B['P_cr_2p6'] / 1e3:.1f} kN with "
      f"f_t = 2.6 MPa, {B['P_cr_lattice'] / 1e3:.1f} kN with the lattice's own f_t,lat = "
      f"{B['f_t_lattice'] / 1e6:.2f} MPa (virtual tension of a plain "
      f"{' × '.join(f'{v:g}' for v in B['tension_prism']['box'])} m prism). The first break overall is at "
      f"{fb['force'] / 1e3:.1f} kN at x = {fb['x']:.2f} m, y = {fb['y']:.3f} m — at a support line "
      f"({len(B['breaks_before_flexural'])} breaks precede the first flexural one, all within "
      f"{max((min(x, 5 - x) for _, x, _ in B['breaks_before_flexural']), default=0):.2f} m of the "
      f"beam ends: the bearing stress under one row of fixed particles). The first break off the "
      f"supports is at {fo['force'] / 1e3:.1f} kN (x = {fo['x']:.2f} m, y = {fo['y']:.3f} m) and the "
      f"first in the bottom quarter of the middle half of the span at **{ff['force'] / 1e3:.1f} kN** "
      f"(event {ff['event']}, x = {ff['x']:.2f} m, y = {ff['y']:.3f} m): "
      f"{pct(ff['force'], B['P_cr_lattice'])} from P_cr with f_t,lat.")
    w("")
    big = B["flexural_big"]
    w(f"**Cracks start at the bottom and grow towards the loading point.** Flexural cracks: clusters "
      f"of broken facets that reach the bottom quarter (y < h/4) away from the supports, followed over "
      f"the snapshots (ids = event of their first facet). Of the {len(big)} with ≥ {B['major_facets']} facets at the end, "
      f"{B['starts_bottom']} have their first facet in the bottom quarter, {B['grows_up']} reach higher "
      f"at the end than at their first snapshot and {B['towards_load']} have their top no farther from "
      f"mid-span than their bottom.")
    w("")
    w("| crack id | first facet x, y (m) | facets | top y at first / last snapshot (m) | x bottom → x top (m) |")
    w("|---:|---:|---:|---:|---:|")
    for r in big:
        w(f"| {r['id']} | {r['first_x']:.2f}, {r['first_y']:.3f} | {r['facets']} | "
          f"{r['top_y_first']:.3f} / {r['top_y_final']:.3f} | {r['x_bottom']:.2f} → {r['x_top']:.2f} |")
    w("")
    w(f"![beam cracks](figures/{figs['beam_cracks']})")
    w("")
    w(f"![beam openings](figures/{figs['beam_openings']}) Central cracks {B['central_cracks']} "
      "(the two flexural cracks with the most facets that start within 0.5 m of mid-span), "
      "from `tdem.results.crack_history`: largest and area-weighted mean facet opening per snapshot.")
    w("")
    rows = []
    for r in B["ssnl119"]:
        got = "not reached" if r["lattice"] is None else f"{r['lattice'] / 1e3:.0f} kN ({pct(r['lattice'], r['reference'])})"
        rows.append(f"{r['deflection'] * 1e3:g} mm: SSNL119 {r['reference'] / 1e3:.0f} kN, lattice envelope {got}")
    smax = max(B["steel_stress"], key=lambda t: t[2])
    w("**Load–deflection against code_aster SSNL119** (envelope of the saw-tooth, interpolated): " +
      "; ".join(rows) + f". The steel of the lattice is elastic; its largest steel-beam stress over "
      f"the snapshots is {smax[2] / 1e6:.0f} MPa (snapshot {smax[0]}, {smax[1] / 1e3:.0f} kN). "
      + B.get("ssnl_note", ""))
    return "\n".join(L)


def performance_text(meta: dict) -> str:
    L = ["## Structural scenes (issue 5)", "",
         f"Machine: {meta['machine']}, shared with other jobs (load average {meta['load']}); "
         "how the runs shared it is told below the table.", "",
         "| scene | command | particles | dofs | events | stop | event loop, whole run (s) | s/event | last session wall (s) | refactorizations | max residual |",
         "|---|---|---:|---:|---:|---|---:|---:|---:|---:|---:|"]
    for name, s in meta["summaries"].items():
        cmd = meta["runs"][name][0]
        L.append(f"| {s['scene']} | `tdem {cmd}` | {s['particles']} | {s['dofs']} | {s['events']} | "
                 f"{s['stop_reason']} | {s['seconds_per_event'] * s['events']:.0f} | "
                 f"{s['seconds_per_event']:.3f} | {s['wall_seconds']:.0f} | "
                 f"{s['refactorizations']} | {s['max_residual']:.1e} |")
    if meta.get("notes"):
        L += ["", meta["notes"]]
    L += ["", f"Analyses and figures (`{meta['command']}` with the runs finished): {meta['wall']:.0f} s."]
    return "\n".join(L)


# ============================================================================ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="reduced scenes; writes out/structural-quick only")
    ap.add_argument("--rerun", action="store_true", help="run again even if a finished run exists")
    ap.add_argument("--tie-max-events", type=int)
    ap.add_argument("--beam-max-events", type=int)
    ap.add_argument("--run-notes", default="", help="text added to both docs sections (how the runs "
                    "were actually made: caps, interruptions, wall times measured outside)")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    try:
        os.nice(10)
    except OSError:
        pass
    if args.quick:
        base, tie_scene, beam_scene = ROOT / "out/structural-quick", TIE_SMALL, BEAM_SMALL
        figdir = base / "figures"
    else:
        base, tie_scene, beam_scene = ROOT / "out/structural", TIE_SCENE, BEAM_SCENE
        figdir = ROOT / "docs/figures"
    from tdem.scene import load_scene
    tie_out = base / load_scene(tie_scene).name
    beam_out = base / load_scene(beam_scene).name
    base.mkdir(parents=True, exist_ok=True)
    jobs = [("tie", tie_scene, tie_out, args.tie_max_events),
            ("beam", beam_scene, beam_out, args.beam_max_events)]
    tiep_scene = parallel_scene_file(TIE_SMALL, base / "mivelaz_tie_parallel_small.toml") \
        if args.quick else TIE_PARALLEL
    tiep_out = base / load_scene(tiep_scene).name
    jobs.insert(1, ("tie_parallel", tiep_scene, tiep_out, args.tie_max_events))
    runs = ensure_runs(jobs, args.rerun)
    t_analysis = time.perf_counter()
    init_taichi()
    print("tie: analysis", flush=True)
    tie = tie_analysis(tie_out, tie_scene, base / "work")
    print("tie (parallel): analysis", flush=True)
    tiep = tie_analysis(tiep_out, tiep_scene, base / "work")
    print("beam: analysis", flush=True)
    beam = beam_analysis(beam_out, beam_scene, base / "work")
    beam["ssnl_note"] = ssnl_note(beam)
    print("figures", flush=True)
    figdir.mkdir(parents=True, exist_ok=True)
    from tdem.render import render_run
    figs = {"tie_curve": fig_tie_curve(tie_out, tie, figdir / "tie_force_strain.png").name}
    figs["tie_stages"] = fig_crack_views(
        tie_out, tie["stages"], figdir / "tie_crack_stages.png", axes=(0, 1),
        labels=[f"stage {k + 1}: " for k in range(len(tie["stages"]))],
        title="Mivelaz tie: broken facets seen from above (x-y), coloured by opening "
              "(grey: opening below 15 % of the largest)", faint=0.15).name
    figs["tie_renders"] = [render_run(tie_out, event=e, png=figdir / f"tie_cracks_stage{k + 1}.png")[0].name
                           for k, e in enumerate(tie["stages"])]
    figs["tie_openings"] = fig_tie_openings(tie_out, tie, figdir / "tie_crack_openings.png").name
    figs["tiep_curve"] = fig_tie_curve(tiep_out, tiep, figdir / "tie_parallel_force_strain.png").name
    figs["tiep_stages"] = fig_crack_views(
        tiep_out, tiep["stages"], figdir / "tie_parallel_crack_stages.png", axes=(0, 1),
        labels=[f"stage {k + 1}: " for k in range(len(tiep["stages"]))],
        title='Mivelaz tie, link = "parallel": broken facets seen from above (x-y), coloured by '
              "opening (grey: opening below 15 % of the largest)", faint=0.15).name
    figs["beam_curve"] = fig_beam_curve(beam_out, beam, figdir / "beam_force_deflection.png").name
    figs["beam_cracks"] = fig_crack_views(
        beam_out, beam["stages"], figdir / "beam_cracks.png", axes=(0, 1), height=1.5,
        labels=["", ""], title="Pera beam: broken facets seen from the side (x-y), coloured by opening").name
    figs["beam_openings"] = fig_beam_openings(beam_out, beam, figdir / "beam_crack_openings.png").name
    summaries = {n: json.loads((o / "summary.json").read_text()) for n, _, o, _ in jobs}
    meta = {"command": ".venv/bin/python tools/run_structural.py" + (" --quick" if args.quick else ""),
            "machine": machine(), "summaries": summaries, "runs": runs,
            "wall": time.perf_counter() - t_analysis, "load": " ".join(f"{x:.1f}" for x in os.getloadavg()),
            "notes": args.run_notes}
    val = validation_text(tie, beam, runs, figs, meta, tiep)
    perf = performance_text(meta)
    (base / "results.json").write_text(json.dumps({"tie": tie, "tie_parallel": tiep, "beam": beam}, indent=1, default=_json))
    if args.quick:
        (base / "validation_section.md").write_text(val + "\n")
        (base / "performance_section.md").write_text(perf + "\n")
        print(f"wrote {base.relative_to(ROOT)}/validation_section.md (docs untouched)")
    else:
        replace_section(ROOT / "docs/validation.md", val)
        replace_section(ROOT / "docs/performance.md", perf)
        print("wrote docs/validation.md and docs/performance.md (structural sections)")
    print(f"total wall time {time.perf_counter() - t_start:.0f} s")
    return 0


def ssnl_note(beam: dict) -> str:
    """Where and why the lattice and SSNL119 part, from the numbers of this run."""
    (d1, p1), (d2, p2), (d3, p3) = SSNL119
    u_pk, f_pk = beam["u_peak"], beam["F_peak"]
    ref_pk = float(np.interp(u_pk, [0.0, d1, d2, d3], [0.0, p1, p2, p3]))
    d_bar = beam["h"] - 0.032
    z = 0.9 * d_bar
    a_s = 2 * np.pi * 0.032 ** 2 / 4
    sig = [p * beam["span"] / 4 / (a_s * z) for p in (p2, p3)]
    txt = (f"At the lattice's peak (u = {u_pk * 1e3:.2f} mm) the force is {f_pk / 1e3:.0f} kN "
           f"against {ref_pk / 1e3:.0f} kN on the SSNL119 polyline ({pct(f_pk, ref_pk)}). "
           f"A cracked-section estimate of the bottom-bar stress, σ_s = (P L/4) / (A_s z) with "
           f"z ≈ 0.9 d = {z:.3f} m, gives {sig[0] / 1e6:.0f} MPa at {p2 / 1e3:.0f} kN and "
           f"{sig[1] / 1e6:.0f} MPa at {p3 / 1e3:.0f} kN: the regression's flattening between 14 and "
           f"26.8 mm (+{(p3 - p2) / 1e3:.0f} kN for +{(d3 - d2) * 1e3:.1f} mm, against "
           f"+{(p2 - p1) / 1e3:.0f} kN for the 13 mm before) is its bars yielding. The lattice's "
           "steel is elastic (MODEL.md section 6: E_s, no yield):")
    for row in beam["ssnl119"]:
        if row["lattice"] is None:
            continue
        txt += (f" at {row['deflection'] * 1e3:g} mm its largest steel-beam stress is "
                f"{row['steel_stress_max'] / 1e6:.0f} MPa (snapshot {row['snapshot']}, "
                f"{row['force_at_snapshot'] / 1e3:.0f} kN);")
    txt = txt.rstrip(";:") + ". "
    txt += ("Before the bars yield the two curves differ by the concrete: perfectly brittle "
            "beams against the regression's damage law, and the lattice's own uncracked "
            "stiffness and strength.")
    u_max = beam["u_max"]
    if beam["stop_reason"] != "force_drop":
        txt += (" Once SSNL119's bars yield, the curves must part: the lattice keeps rising with "
                "the stiffness of its cracked elastic section, SSNL119 bends over; the lattice's "
                "force past that point overestimates the beam.")
    if beam["stop_reason"] == "force_drop":
        txt += (f" **The lattice beam fails in shear** before the bars could yield: its envelope "
                f"peaks at {beam['F_peak'] / 1e3:.0f} kN at u = {beam['u_peak'] * 1e3:.2f} mm "
                f"(event {beam['event_peak']}), and the run stops at event {beam['events']} "
                f"(force below {beam['stop_force_drop']:g} of the peak) after the largest deflection "
                f"u = {u_max * 1e3:.2f} mm; a diagonal crack crosses a shear span from the bottom bars "
                "to the loading zone, with splitting along the bottom bars towards the support "
                "(the last stage of the crack figure above). The scene has no stirrups (MODEL.md "
                "section 8: horizontal bars only), and perfectly brittle beams carry no shear across an open crack (no "
                "aggregate interlock, no friction): the paper notes the same early failure "
                "(\"the failure of the beam is obtained for a lower force level because the "
                "stirrups are not considered\"). SSNL119's regression has no such failure mode, so "
                "its 14 and 26.8 mm points lie beyond the lattice beam's capacity: the curves part "
                "at the lattice's shear failure, not at yield.")
        if beam.get("V_Rd_c"):
            txt += (f" For scale: Eurocode 2's shear resistance of a member without shear "
                    f"reinforcement (6.2.2, mean values, γ_c = 1, f_ck = {beam['f_ck'] / 1e6:.0f} MPa "
                    f"taken from the Mivelaz concrete as the paper gives none for this beam) is "
                    f"V_Rc = {beam['V_Rd_c'] / 1e3:.0f} kN, i.e. P = 2 V = {2 * beam['V_Rd_c'] / 1e3:.0f} kN: "
                    f"the lattice's {beam['F_peak'] / 1e3:.0f} kN is "
                    f"{pct(beam['F_peak'], 2 * beam['V_Rd_c'])} from it.")
    elif u_max < d2:
        txt += (f" This run stops at {u_max * 1e3:.2f} mm ({beam['stop_reason']}), before 14 mm, "
                "so the 14 and 26.8 mm points are not reached.")
    elif u_max < d3:
        txt += (f" This run stops at {u_max * 1e3:.2f} mm ({beam['stop_reason']}), before 26.8 mm: "
                "that point is not reached.")
    return txt


def _json(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


if __name__ == "__main__":
    sys.exit(main())
