"""Where the default beam's deflection at the bottom bar's first yield comes from, against EC2's
interpolation (7.4.3, zeta), under the concrete criteria and bond laws side by side; writes the
"default-deflection" section of docs/validation.md.

    nice -n 10 .venv/bin/python tools/validate/default_deflection.py            # seeds 1-6, about 4 min

Each run is tdem/scenes/default.toml (seed replaced) stepped in-process (tdem.studies.deflection
.run_beam) to a 1 % force drop, 20 mm or 5000 events (50000 with a saw-tooth table); at the event of the bottom bar's first
secant step its mid-span deflection is split into parts (tdem.studies.deflection.decompose)
and compared with tdem.references.Section at the event's force; the peak against EC2's block
with the moment at the load plate's edge (tdem.references.ec2_block_load). Variants: the
concrete's criterion ("strain": the scene's table, scenes/concrete/mivelaz_2d.toml's values;
"traction": scenes/concrete/mivelaz_2d_traction.toml, calibrated by its first line's command
to the same E, nu, f_t, f_c) and every bar's bond ("rigid", the scene's, or "slip": Model Code
2010's law at f_cm = 39 MPa, pull-out, good bond), on the scene's composite bars or on embedded
ones ("embedded", "embedded-slip": link = "embedded", no nucleus moved).
"""
from __future__ import annotations

import argparse
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

from tdem import metrics, references
from tdem.backend import init_taichi
from tdem.run import prepare
from tdem.scene import bar_area, parse_scene
from tdem.studies.deflection import beam_points, decompose, open_section, run_beam
from tdem.studies.report import machine, machine_line, replace_section
from tdem.sweep import parse_seeds

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "tdem" / "scenes" / "default.toml"
TRACTION = ROOT / "scenes" / "concrete" / "mivelaz_2d_traction.toml"
# the criteria besides the scene's own: the concrete table each takes
TABLES = {"traction": TRACTION, "strain-gf": ROOT / "scenes" / "concrete" / "mivelaz_2d_gf.toml",
          "traction-gf": ROOT / "scenes" / "concrete" / "mivelaz_2d_traction_gf.toml"}
GF_EVENTS = 50000           # a saw-tooth table's event limit: every softening beam takes its teeth
E_C, NU_C, F_C, F_T, PLATE = 32e9, 0.2, 39e6, 2.6e6, 0.10      # the scene's concrete; load plate (m)
DROP, STOP_U, MAX_EVENTS = 0.01, 0.02, 5000
# (criterion, bond, stirrups): the last one a diagnostic, the scene without its stirrups
VARIANTS = (("strain", "rigid", True), ("strain", "slip", True), ("traction", "rigid", True),
            ("traction", "slip", True), ("traction", "slip", False), ("strain", "embedded", True),
            ("strain", "embedded-slip", True), ("traction", "embedded", True), ("traction", "embedded-slip", True),
            ("strain-gf", "rigid", True), ("strain-gf", "slip", True), ("traction-gf", "slip", True))


def scene_data(criterion: str, bond: str, seed: int, stirrups: bool = True) -> dict:
    d = tomllib.loads(SCENE.read_text())
    d["seed"] = seed
    if not stirrups:
        d["rebar"] = [b for b in d["rebar"] if b["points"][0][1] == b["points"][1][1]]
    if criterion in TABLES:
        d["concrete"] = tomllib.loads(TABLES[criterion].read_text())["concrete"]
    for bar in d["rebar"]:
        if bond.endswith("slip"):
            bar["bond"], bar["bond_f_cm"] = "slip", F_C
        if bond.startswith("embedded"):
            bar["link"] = "embedded"
    d["name"] = f"default-{criterion}-{bond}"
    return d


def one(criterion: str, bond: str, seed: int, stirrups: bool = True) -> dict:
    t = time.perf_counter()
    sc = parse_scene(scene_data(criterion, bond, seed, stirrups), SCENE)
    pipe = prepare(sc)
    run = run_beam(pipe, DROP, STOP_U, GF_EVENTS if criterion.endswith("-gf") else MAX_EVENTS)
    bar = sc.rebars[0]
    a_s, y_s = bar_area(bar.diameter), float(bar.points[0][1])
    h, b = sc.geometry.box[1], sc.geometry.thickness
    sec = references.Section(b, h, E_C, NU_C, bar.E, ((y_s, a_s),))
    elastic = decompose(pipe, run["first_u"], run["first"][0], sec, F_T)      # the intact beam
    span = elastic["span"]
    bend = run["first"][0] * sec.flexibility(span)[0]
    out = {"seed": seed, "span": span, "k0": run["first"][0] / run["first"][1], "k_theory": sec.stiffness(span),
           "P_cr": 4 * elastic["M_cr"] / span, "first_force": run["first"][0],
           "c_II": elastic["c_II"], "I_II": elastic["I_II"], "I_I": elastic["I_I"], "A_s": a_s, "d": h - y_s,
           "peak": run["peak"], "u_peak": run["u_peak"], "stop": run["stop"], "events": run["events"],
           "block": references.ec2_block_load(a_s, bar.f_y, h - y_s, b, F_C, span - PLATE), "yield": None,
           "elastic_rotation": elastic["bending"] / bend, "elastic_chord": elastic["chord"] / bend}
    x_load = beam_points(pipe)["x_load"]
    sec_peak = open_section(pipe, run["at_peak"], (x_load - span / 6, x_load + span / 6))
    out["peak_section"] = {**sec_peak, "yield_force": a_s * bar.f_y}
    if run["yield"] is not None:
        y = run["yield"]
        out["yield"] = decompose(pipe, y["u"], y["force"], sec, F_T, y["alive"])
        out["yield"]["event"] = y["event"]
    out["wall"] = time.perf_counter() - t
    return out


def ms(values, scale=1.0, spec=".2f") -> str:
    v = [x * scale for x in values if x is not None and np.isfinite(x)]
    if not v:
        return "-"
    m, sd = metrics.mean_sd(v)
    return f"{m:{spec}} ± {sd:{spec}}" if len(v) > 1 else f"{m:{spec}}"


def pct(values) -> str:
    v = [100 * (x - 1) for x in values if x is not None and np.isfinite(x)]
    if not v:
        return "-"
    m, sd = metrics.mean_sd(v)
    return f"{m:+.1f} ± {sd:.1f} %" if len(v) > 1 else f"{m:+.1f} %"


ROWS = (
    ("force at the first yield (kN)", lambda y, r: y["force"], 1e-3, ".2f"),
    ("mid-span deflection at the load (mm)", lambda y, r: y["total"], 1e3, ".3f"),
    ("bottom face at mid-span, relative to the bottom face at the supports (mm)", lambda y, r: y["bottom"], 1e3, ".3f"),
    ("top face beside the load plate, relative to the supports (mm)", lambda y, r: y["top"], 1e3, ".3f"),
    ("settlement of the support particles (mm)", lambda y, r: y["support_settlement"], 1e3, ".3f"),
    ("the load point into the top face (mm)", lambda y, r: y["indentation"], 1e3, ".3f"),
    ("bending: plane-section rotations integrated (mm)", lambda y, r: y["bending"], 1e3, ".3f"),
    ("bending: chord curvatures, bar row and top row, 40 mm gauges (mm)", lambda y, r: y["chord"], 1e3, ".3f"),
    ("the rest: shear, sliding, local (mm)", lambda y, r: y["rest"], 1e3, ".3f"),
    ("of it within 15 mm of a stirrup's line (mm)", lambda y, r: y["rest_at_stirrups"], 1e3, ".3f"),
    ("of it elsewhere between the supports (mm)", lambda y, r: y["rest_elsewhere"], 1e3, ".3f"),
    ("EC2 7.4.3 (zeta) bending at that force (mm)", lambda y, r: y["ec2_bending"], 1e3, ".3f"),
    ("the cracked section without tension stiffening (mm)", lambda y, r: y["bare_bending"], 1e3, ".3f"),
    ("the uncracked section's shear term (mm)", lambda y, r: y["shear_elastic"], 1e3, ".3f"),
    ("bar-row strain in the shear spans over the cracked section's M (d - c) / (E_c I_II)", lambda y, r: y["eps_bar_shear_span"], 1, ".2f"),
    ("beams broken at the first yield; of them within 20 mm of the bar's height", None, 1, ".0f"),
)


def table(res: dict) -> list[str]:
    names = [f"{c}, bond {b}" + ("" if st else ", no stirrups") for c, b, st in res]
    lines = ["| at the bottom bar's first yield | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    for name, f, scale, spec in ROWS:
        cells = []
        for runs in res.values():
            ys = [(r["yield"], r) for r in runs if r["yield"] is not None]
            if f is None:
                cells.append(ms([y["broken"] for y, _ in ys], 1, ".0f") + "; " + ms([y["broken_near_bar"] for y, _ in ys], 1, ".0f"))
            else:
                cells.append(ms([f(y, r) for y, r in ys], scale, spec))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")

    def ratio_row(name, f):
        lines.append(f"| {name} | " + " | ".join(pct([f(r["yield"]) for r in runs if r["yield"] is not None])
                                                for runs in res.values()) + " |")
    ratio_row("**deflection against EC2 (zeta, with its shear term): target within 20 %**", lambda y: y["total"] / y["ec2"])
    ratio_row("bending (rotations) against EC2's bending", lambda y: y["bending"] / y["ec2_bending"])
    ratio_row("bending (chords) against EC2's bending", lambda y: y["chord"] / y["ec2_bending"])
    lines.append("| seeds whose bottom bar yields | " + " | ".join(
        f"{sum(r['yield'] is not None for r in runs)} of {len(runs)}" for runs in res.values()) + " |")
    lines.append("| peak of the run (kN) | " + " | ".join(ms([r["peak"] for r in runs], 1e-3) for runs in res.values()) + " |")
    lines.append("| **peak against EC2's block, moment at the plate edge: target within 10 %** | " + " | ".join(
        pct([r["peak"] / r["block"] for r in runs]) for runs in res.values()) + " |")
    lines.append("| at the peak, the cut of least concrete tension within L/6 of the load: its concrete beams' "
                 "tension (kN); the bar's force there over A_s f_y | " + " | ".join(
                     ms([r["peak_section"]["tension"] for r in runs], 1e-3) + "; " +
                     ms([r["peak_section"]["steel"] / r["peak_section"]["yield_force"] for r in runs])
                     for runs in res.values()) + " |")
    lines.append("| per seed: peak (kN) at deflection (mm), stop | " + " | ".join(", ".join(
        f"{r['peak'] / 1e3:.1f} at {r['u_peak'] * 1e3:.1f} `{r['stop']}`" for r in runs) for runs in res.values()) + " |")
    lines.append("| events; wall time of a run (s) | " + " | ".join(
        ms([r["events"] for r in runs], 1, ".0f") + "; " + ms([r["wall"] for r in runs], 1, ".1f") for runs in res.values()) + " |")
    return lines


def _m(runs, f) -> float:
    v = [f(r["yield"]) for r in runs if r["yield"] is not None]
    return float(np.mean(v)) if v else float("nan")


def reading(res: dict) -> list[str]:
    """What the table says, its numbers computed here."""
    sr, ss = res[("strain", "rigid", True)], res[("strain", "slip", True)]
    tr, ts, tn = res[("traction", "rigid", True)], res[("traction", "slip", True)], res[("traction", "slip", False)]
    pc = lambda runs, f, g: f"{round(100 * (_m(runs, f) / _m(runs, g) - 1)):+d}"   # noqa: E731
    lines = [
        f"- **The same quantity as EC2's**: the support particles settle by at most "
        f"{1e3 * max(abs(_m(v, lambda y: y['support_settlement'])) for v in res.values()):.3f} mm, the bottom face at "
        f"mid-span moves {1e3 * _m(sr, lambda y: y['bottom']):.3f} mm relative to the bottom face at the supports against "
        f"{1e3 * _m(sr, lambda y: y['total']):.3f} mm at the load point (strain, rigid), and the load point enters the top "
        f"face by at most {1e3 * max(_m(v, lambda y: y['indentation']) for v in res.values()):.3f} mm in any column: no "
        "settlement, indentation or local crushing under the plates inflates the deflection, and the reference's inputs "
        "(the line above the table) are the scene's own.",
        f"- **Strain criterion, rigid bond (the scene as shipped)**: {1e3 * _m(sr, lambda y: y['total']):.2f} mm = "
        f"{1e3 * _m(sr, lambda y: y['bending']):.2f} mm of bending (plane-section rotations; the chords give "
        f"{1e3 * _m(sr, lambda y: y['chord']):.2f} mm) + {1e3 * _m(sr, lambda y: y['rest']):.2f} mm of rest, where "
        f"EC2 has {1e3 * _m(sr, lambda y: y['ec2_bending']):.2f} mm + {1e3 * _m(sr, lambda y: y['shear_elastic']):.2f} mm. "
        f"The bending is {pc(sr, lambda y: y['bending'], lambda y: y['ec2_bending'])} % from EC2's, at the bare "
        f"cracked section's ({pc(sr, lambda y: y['bending'], lambda y: y['bare_bending'])} %): the comb of "
        f"cracks along the bar ({_m(sr, lambda y: y['broken_near_bar']):.0f} broken beams within 20 mm of its height) "
        f"leaves no tension stiffening; the rest is {_m(sr, lambda y: y['rest'] / y['shear_elastic']):.0f} times the "
        f"uncracked shear term, and the bar row strains {_m(sr, lambda y: y['eps_bar_shear_span']):.2f} times the "
        f"cracked section's strain in the shear spans. Of the excess over EC2, "
        f"{100 * _m(sr, lambda y: (y['rest'] - y['shear_elastic']) / (y['total'] - y['ec2'])):.0f} % is this rest, the "
        "other part bending without tension stiffening.",
        f"- **Strain criterion, slip**: the comb goes ({_m(ss, lambda y: y['broken_near_bar']):.0f} broken beams near "
        f"the bar) and the bending comes to {pc(ss, lambda y: y['bending'], lambda y: y['ec2_bending'])} % from "
        f"EC2's, but the rest stays ({1e3 * _m(ss, lambda y: y['rest']):.2f} mm): the deflection is "
        f"{pc(ss, lambda y: y['total'], lambda y: y['ec2'])} % from EC2's.",
        f"- **Traction criterion** (the law whose splitting, bending and biaxial strengths meet the codes, section "
        '"Facet-traction criterion"; the strain criterion\'s splitting strength is far below them, and the web of a '
        f"shear span is in that state): with slip the rest falls to {1e3 * _m(ts, lambda y: y['rest']):.2f} mm, the "
        f"bending is {pc(ts, lambda y: y['bending'], lambda y: y['ec2_bending'])} % from EC2's and the "
        f"deflection {pc(ts, lambda y: y['total'], lambda y: y['ec2'])} %; its peak is "
        f"{100 * (np.mean([r['peak'] / r['block'] for r in ts]) - 1):+.1f} % from the EC2 block. With rigid bond "
        f"{sum(r['yield'] is None for r in tr)} of {len(tr)} seeds lose their load before the bar yields (their peaks "
        + ", ".join(f"{r['peak'] / 1e3:.1f} kN at {r['u_peak'] * 1e3:.1f} mm" for r in tr if r["yield"] is None)
        + ").",
        f"- **Where the rest is**: under traction and slip {1e3 * _m(ts, lambda y: y['rest_at_stirrups']):.2f} mm of "
        f"the {1e3 * _m(ts, lambda y: y['rest']):.2f} mm lies within 15 mm of a stirrup's line, which covers "
        f"{100 * _m(ts, lambda y: y['stirrup_length_share']):.0f} % of the span, and "
        f"{1e3 * _m(ts, lambda y: y['rest_elsewhere']):.2f} mm elsewhere; without the stirrups (a diagnostic, not a "
        f"beam to ship) the rest is {1e3 * _m(tn, lambda y: y['rest']):.2f} mm (sd "
        f"{1e3 * metrics.mean_sd([r['yield']['rest'] for r in tn if r['yield']])[1]:.2f} mm over the seeds) and the "
        f"deflection {pc(tn, lambda y: y['total'], lambda y: y['ec2'])} % from EC2's. The rest is spread over the "
        "cracked shear spans: the shear and the sliding of a web crossed by inclined cracks, which EC2's interpolation "
        "of curvatures leaves out (it adds the uncracked shear term only).",
    ]
    er, es = res[("strain", "embedded", True)], res[("strain", "embedded-slip", True)]
    te, tes = res[("traction", "embedded", True)], res[("traction", "embedded-slip", True)]
    pk = lambda runs: 100 * (np.mean([r["peak"] / r["block"] for r in runs]) - 1)    # noqa: E731
    ten = lambda runs: np.mean([r["peak_section"]["tension"] for r in runs]) / 1e3   # noqa: E731
    bar = lambda runs: np.mean([r["peak_section"]["steel"] / r["peak_section"]["yield_force"] for r in runs])  # noqa: E731
    lines.append(
        f"- **What lifts a peak above the EC2 block**: at the peak, the most open cut within L/6 of the load "
        f"carries {ten(sr):.1f} kN of concrete tension under the strain criterion with rigid bond (peak "
        f"{pk(sr):+.1f} % from the block, the bar at {bar(sr):.2f} A_s f_y there) and {ten(tr):.1f} kN and "
        f"{ten(ts):.1f} kN under the facet law on the composite bars (rigid, slip; peaks {pk(tr):+.1f} % and "
        f"{pk(ts):+.1f} %), but {ten(te):.1f} kN and {ten(tes):.1f} kN under the facet law on embedded bars (rigid, "
        f"slip; peaks {pk(te):+.1f} % and {pk(tes):+.1f} %, the bar at {bar(te):.2f} and {bar(tes):.2f} A_s f_y): "
        "there no crack is open through the tension zone when the beam peaks, and the concrete still bridging it "
        "adds to the bar's moment what EC2's block, which gives concrete no tension, leaves out.")
    lines.append(
        f"- **Embedded bars**: rigid bond {pc(er, lambda y: y['total'], lambda y: y['ec2'])} % from EC2's deflection "
        f"({_m(er, lambda y: y['broken_near_bar']):.0f} broken beams near the bar, rest {1e3 * _m(er, lambda y: y['rest']):.2f} mm), "
        f"slip {pc(es, lambda y: y['total'], lambda y: y['ec2'])} % ({_m(es, lambda y: y['broken_near_bar']):.0f} near "
        f"the bar, rest {1e3 * _m(es, lambda y: y['rest']):.2f} mm), against the composite bars' "
        f"{pc(sr, lambda y: y['total'], lambda y: y['ec2'])} % and {pc(ss, lambda y: y['total'], lambda y: y['ec2'])} %: "
        "the stirrups, embedded too, no longer line the web up with straight chains of nuclei, and the rest (shear and "
        "sliding in the cracked shear spans) does not fall with them.")
    gr, gs, gt = res[("strain-gf", "rigid", True)], res[("strain-gf", "slip", True)], res[("traction-gf", "slip", True)]
    lines.append(
        f"- **Fracture energy (saw-tooth tables)**: with the paper's criterion fitted to Model Code 2010's G_F, rigid "
        f"bond gives a deflection {pc(gr, lambda y: y['total'], lambda y: y['ec2'])} % from EC2's "
        f"({_m(gr, lambda y: y['broken_near_bar']):.0f} broken beams near the bar, rest "
        f"{1e3 * _m(gr, lambda y: y['rest']):.2f} mm) and slip {pc(gs, lambda y: y['total'], lambda y: y['ec2'])} % "
        f"({_m(gs, lambda y: y['broken_near_bar']):.0f} near the bar, rest {1e3 * _m(gs, lambda y: y['rest']):.2f} mm), "
        f"peaks {pk(gr):+.1f} % and {pk(gs):+.1f} % from the block (the bar at {bar(gs):.2f} A_s f_y at the slip "
        f"runs' peak, {ten(gs):.1f} kN of concrete tension across the most open cut); the facet law fitted the same "
        f"way with slip: deflection {pc(gt, lambda y: y['total'], lambda y: y['ec2'])} %, peak {pk(gt):+.1f} %.")
    verdicts = []
    for (crit, bond, st), runs in res.items():
        if not st:
            continue
        dfl = _m(runs, lambda y: y["total"] / y["ec2"] - 1)
        pk = float(np.mean([r["peak"] / r["block"] for r in runs])) - 1
        got = sum(r["yield"] is not None for r in runs)
        verdicts.append(f"{crit} and {bond} bond: deflection {100 * dfl:+.1f} % "
                        f"({'met' if got == len(runs) and abs(dfl) <= 0.20 else 'missed'}"
                        f"{'' if got == len(runs) else f', {got} of {len(runs)} seeds yield'}), peak "
                        f"{100 * pk:+.1f} % ({'met' if abs(pk) <= 0.10 else 'missed'})")
    lines.append("- **Against the targets** (deflection at first yield within 20 % of EC2's zeta, peak within 10 % of "
                 "the EC2 block, means over the seeds): " + "; ".join(verdicts) + ". No variant meets both, so the "
                 "shipped scene is left as it is."
                 if not any(v.count("(met") == 2 for v in verdicts) else
                 "- **Against the targets** (deflection at first yield within 20 % of EC2's zeta, peak within 10 % of "
                 "the EC2 block, means over the seeds): " + "; ".join(verdicts) + ". Both are met by "
                 + ", ".join(v.split(":")[0] for v in verdicts if v.count("(met") == 2)
                 + "; `scenes/default_beam_member.toml` is the default beam with the paper's criterion fitted to "
                 "Model Code 2010's G_F and MC2010 bond slip on every bar.")
    return lines


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="1-6")
    p.add_argument("--no-write", action="store_true", help="print the section, leave the doc as it is")
    a = p.parse_args()
    seeds = parse_seeds(a.seeds)
    init_taichi("cpu")
    t0 = time.perf_counter()
    info = machine(ROOT)
    res = {}
    for crit, bond, st in VARIANTS:
        res[(crit, bond, st)] = []
        for s in seeds:
            r = one(crit, bond, s, st)
            res[(crit, bond, st)].append(r)
            y = r["yield"]
            print(f"{crit} {bond} {'stirrups' if st else 'no stirrups'} seed {s}: " + (f"yield at {y['force'] / 1e3:.2f} kN, {y['total'] * 1e3:.3f} mm, "
                  f"EC2 {y['ec2'] * 1e3:.3f} mm; " if y else "no yield; ")
                  + f"peak {r['peak'] / 1e3:.2f} kN `{r['stop']}` ({r['wall']:.0f} s)", flush=True)
    r0 = res[VARIANTS[0]][0]
    ref = (f"The references as the scene builds them (seed {seeds[0]}): span {r0['span']:.4f} m between the support "
           f"particles, d = {r0['d']:.3f} m, A_s = {r0['A_s'] * 1e6:.1f} mm^2, E_s 200 GPa, n = 6.25; uncracked "
           f"transformed I_I = {r0['I_I'] * 1e6:.2f}e-6 m^4, M_cr = f_ct I_I / y_c = {r0['yield']['M_cr'] / 1e3:.2f} kNm "
           f"(P_cr = 4 M_cr / L = {r0['P_cr'] / 1e3:.2f} kN; the lattice's first break at {r0['first_force'] / 1e3:.2f} kN), "
           f"cracked c = {r0['c_II'] * 1e3:.1f} mm, I_II = {r0['I_II'] * 1e6:.2f}e-6 m^4; first-event stiffness "
           f"{r0['k0'] / 1e6:.1f} kN/mm against the transformed section's {r0['k_theory'] / 1e6:.1f} kN/mm "
           f"(bending and shear); at that event the plane-section rotations give {100 * r0['elastic_rotation']:.1f} % of "
           f"beam theory's bending part L^3 / (48 E_c I_I) and the chords {100 * r0['elastic_chord']:.1f} % (the "
           f"measures' own bias on an intact lattice); EC2's block with the moment at the plate edge "
           f"{r0['block'] / 1e3:.2f} kN."
           ) if r0["yield"] else ""
    text = [
        "## Where the default beam's deflection at first yield comes from",
        "",
        f"Regenerate: `nice -n 10 .venv/bin/python tools/validate/default_deflection.py` (seeds "
        f"{', '.join(map(str, seeds))}; {(time.perf_counter() - t0) / 60:.1f} min). {machine_line(info)}",
        "",
        "`tdem/scenes/default.toml` stepped in-process to a 1 % force drop (or 20 mm, 5000 events; 50000 with a saw-tooth "
        "table); at the event of the "
        "bottom bar's first secant step (the state of that event, not a snapshot) the mid-span deflection is split "
        "into parts (`tdem.studies.deflection.decompose`): the load point's displacement; the bottom and top faces at "
        "mid-span relative to the same faces at the supports' x (the deflection EC2 means); the plane sections' "
        "rotations (per grid column the least-squares slope of u_x against y over its concrete particles) integrated "
        "from each support to the load, and independently the moment-area integral of the chord curvatures (mean u_x "
        "of the bar row's and of the top concrete row's particles over 40 mm gauges); the rest is shear, sliding and "
        "local deformation. EC2 (7.4.3, `Section.ec2_deflection`, f_ct 2.6 MPa, E_c 32 GPa, beta 1) at the event's own "
        "force over each seed's span. Variants: the concrete criterion (`strain`: the scene's table; `traction`: "
        "`scenes/concrete/mivelaz_2d_traction.toml`, the same E, nu, f_t, f_c by `tdem calibrate --failure traction`; "
        "`strain-gf` and `traction-gf`: `scenes/concrete/mivelaz_2d_gf.toml` and `mivelaz_2d_traction_gf.toml`, the same "
        "targets fitted with `--GF` to Model Code 2010's fracture energy, 141 J/m^2, so each cracking beam softens "
        "along a saw-tooth) "
        "and every bar's bond (`rigid`, the scene's; `slip`: MC2010, f_cm 39 MPa, pull-out, good bond), on the scene's "
        "composite bars or embedded ones (`embedded`, `embedded-slip`: `link = \"embedded\"`, no nucleus moved, "
        "docs/model.md, \"Embedded bars\"). Mean ± sd over the seeds.",
        "",
        ref,
        "",
        *table(res),
        "",
        "### What the rows say",
        "",
        *reading(res),
    ]
    section = "\n".join(text)
    print(section)
    if not a.no_write:
        replace_section(ROOT / "docs" / "validation.md", section, "default-deflection")
    return 0


if __name__ == "__main__":
    sys.exit(main())
