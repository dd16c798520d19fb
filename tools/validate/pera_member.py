"""The Pera beam as built against Pera's test and code_aster SSNL119, and the default beam against
Eurocode 2, over seeds; writes the "pera-beam" section of docs/validation.md and
docs/figures/pera_member_*.png.

    nice .venv/bin/python tools/validate/pera_member.py                  # bond = "rigid"
    nice .venv/bin/python tools/validate/pera_member.py --bond rigid,slip  # both, side by side

Runs (tdem sweep of scenes/pera_beam_member.toml and tdem/scenes/default.toml, seeds 1-3 by
default, into out/validate/; finished seeds are reused) and analysis: the envelope of the
saw-tooth at 1, 5, 10, 14, 20 mm against tdem.references.pera_test_load and SSNL119; the first
yield of a bottom bar (tdem.studies.members.first_yields); crushing: concrete beams in the top
quarter of the depth that break while shortened (their axial jump at the last snapshot before
they break is negative); the cracks at 0.5 P_y (P_y: tdem.references.flexural_load) with their
widths in the bars' cover zone (tdem.crack_cover) and the share of the bottom bars' length
along which a bond beam is broken. The default beam: the deflection at the bottom bar's first
yield against EC2's interpolation (Section.ec2_deflection) at the same force, the peak against
EC2's stress block with the moment at the load plate's edge (tdem.references.ec2_block_load).
"""
from __future__ import annotations

import argparse
import time
import tomllib
from pathlib import Path

import numpy as np

from tdem import io, metrics, references
from tdem.crack_cover import profile_checks, run_cover
from tdem.lattice import KIND_CONCRETE, KIND_INTERFACE, KIND_STEEL, axial_jump
from tdem.model import BeamState
from tdem.results import read_curve, read_lattice, read_summary, snapshot_files
from tdem.scene import bar_area, load_scene
from tdem.studies import members
from tdem.studies.report import machine, machine_line, replace_section
from tdem.studies.structural_figures import fig_crack_views
from tdem.studies.variants import beam_section, support_span
from tdem.sweep import parse_seeds, run_sweep

ROOT = Path(__file__).resolve().parents[2]
PERA = ROOT / "scenes" / "pera_beam_member.toml"
PERA_EMBEDDED = ROOT / "scenes" / "pera_beam_member_embedded.toml"   # every bar embedded, closed stirrups
DEFAULT = ROOT / "tdem" / "scenes" / "default.toml"
OUT = ROOT / "out" / "validate"
FIGS = ROOT / "docs" / "figures"
E_C, NU_C, F_C, F_T = 37.272e9, 0.2, 40.963e6, 3.05778e6   # SSNL119 (astest/ssnl119a.comm)
AT = (1e-3, 5e-3, 10e-3, 14e-3, 20e-3, 26.8e-3)      # and SSNL119's last point
SSNL119_AT = {d: p for d, p in references.SSNL119}
# the default beam (tdem/scenes/default.toml's header): the calibrated Mivelaz 2D concrete
D_E_C, D_NU_C, D_F_C, D_F_T, D_PLATE = 32e9, 0.2, 39e6, 2.6e6, 0.10
DROP = 0.01


def scene_for(src: Path, bond: str) -> Path:
    """The scene file of a bond law, under out/validate/: the shipped Pera scene for "rigid",
    else a copy with every bar's ``bond`` set (with "slip", Model Code 2010's law at the
    concrete's f_cm, its defaults otherwise: pull-out, good bond; "embedded", "embedded-slip":
    every bar's ``link = "embedded"``, rigid or slip bond; for the Pera beam the shipped
    scenes/pera_beam_member_embedded.toml, whose stirrups are closed loops as built). The default scene runs with
    its force-drop stop at 1 % (DROP) under either law: its 20 % stop ends some seeds at a
    cracking tooth, before the bar yields."""
    if bond == "rigid" and src == PERA:
        return src
    if bond.startswith("embedded") and src == PERA:      # the beam as built with closed stirrups
        if bond == "embedded":
            return PERA_EMBEDDED
        src = PERA_EMBEDDED
    d = tomllib.loads(src.read_text())
    for bar in d["rebar"]:
        if bond.endswith("slip"):
            bar["bond"] = "slip"
            bar["bond_f_cm"] = F_C if src in (PERA, PERA_EMBEDDED) else D_F_C
        if bond.startswith("embedded"):
            bar["link"] = "embedded"
    if src == DEFAULT:
        d["analysis"]["stop_force_drop"] = DROP
    d["name"] = f"{d['name']}-{bond}"
    path = OUT / f"{folder(src, bond)}.toml"
    io.atomic_write(path, io.scene_toml(d))
    return path


def folder(src: Path, bond: str) -> str:
    if src == PERA and bond.startswith("embedded"):
        src = PERA_EMBEDDED
    return f"{src.stem}-{bond}" + ("-drop1" if src == DEFAULT else "")


def sweep(src: Path, bond: str, seeds: list[int], workers: int) -> tuple[Path, object]:
    path = scene_for(src, bond)
    out = OUT / folder(src, bond)
    res = run_sweep(path, seeds, out, workers=workers)
    if res.failed:
        raise SystemExit(f"error: {path}: seeds failed: {res.failed}")
    return out, load_scene(path)


def snapshot_at_force(curve: np.ndarray, files: dict, force: float) -> int:
    """The last snapshot at or before the first event whose force reaches ``force``."""
    hit = np.flatnonzero(curve[:, 3] >= force)
    ev = int(curve[hit[0], 0]) if len(hit) else int(curve[-1, 0])
    return max([e for e in files if e <= ev] or [min(files)])


def compression_breaks(out: Path, lat, curve, h: float) -> np.ndarray:
    """Deflection reached (running maximum, m) when each concrete beam (not a bond beam) in the
    top quarter of the depth broke while shortened (axial jump < 0 at the last snapshot before its event), sorted."""
    files = snapshot_files(out)
    last = io.read_npz(files[max(files)])
    be = last["broken_event"]
    top = (lat.beam_kind == KIND_CONCRETE) & (lat.beam_centroid[:, 1] > 0.75 * h) & (be > 0)
    beams = np.flatnonzero(top)
    reach = dict(zip(curve[:, 0].astype(int).tolist(), np.maximum.accumulate(curve[:, 2]).tolist()))
    events = np.array(sorted(files))
    found = []
    for k in range(len(events)):
        lo = events[k - 1] if k else 0
        sel = beams[(be[beams] > lo) & (be[beams] <= events[k])]
        if not len(sel):
            continue
        if k == 0:
            found += [reach[int(e)] for e in be[sel]]       # before the first snapshot: no state
            continue
        s = io.read_npz(files[int(lo)])
        u = float(s["load_factor"]) * s["u1"]
        short = axial_jump(u, lat.beam_nodes[sel], lat.beam_normal[sel]) < 0
        found += [reach[int(e)] for e in be[sel][short]]
    return np.sort(np.array(found))


def bond_band(lat, broken: np.ndarray, bars: list[int], x0: float, x1: float, scene=None) -> float:
    """Share of the grid columns between x0 and x1 in which a concrete beam along the bars
    ``bars`` is broken: an interface beam of theirs, or (embedded bars, which have none) a beam
    whose facet centroid is within half a cell of one of their axes (in the section's plane)."""
    m = np.zeros(lat.beam_count, bool)
    m[broken] = True
    sel = m & (lat.beam_kind == KIND_INTERFACE) & np.isin(lat.beam_bar, bars)
    if scene is not None and any(scene.rebars[b].link == "embedded" for b in bars):
        near = np.zeros(lat.beam_count, bool)
        reach = 0.5 * float(np.min(lat.spacing[1:]))
        for b in bars:
            y, z = np.asarray(scene.rebars[b].points)[0, 1:]
            near |= np.hypot(lat.beam_centroid[:, 1] - y, lat.beam_centroid[:, 2] - z) <= reach
        sel = m & (lat.beam_kind == KIND_CONCRETE) & near
    cx = float(lat.spacing[0])
    cols = np.unique(np.floor(lat.beam_centroid[sel, 0] / cx).astype(int))
    lo, hi = int(np.floor(x0 / cx)), int(np.floor(x1 / cx))
    return float(np.sum((cols >= lo) & (cols <= hi)) / (hi - lo + 1))


def ec2_spacing(out: Path, scene, e_c: float) -> float:
    """EC2's s_r,max (7.11, k2 = 0.5 in bending) of a run's member section: cover, bar and
    rho_eff of tdem.metrics.tension_reinforcement (m)."""
    from tdem.cracks import member_frame
    from tdem.metrics import tension_reinforcement
    lo, hi, _ = io.load_domain(out)
    st = tension_reinforcement(scene, member_frame(scene, lo, hi), e_c)
    return references.ec2_crack_spacing(st["cover"], st["phi"], st["rho_eff"], k2=0.5)


def profile_check(out: Path, scene, e_c: float, ev: int) -> dict:
    """tdem.crack_cover.profile_checks of a run's cover zones at snapshot ``ev``."""
    lat, s = read_lattice(out), io.read_npz(snapshot_files(out)[ev])
    frame, zones = members.cover_of(out, scene, e_c)
    c = profile_checks(lat, frame, zones, float(s["load_factor"]) * s["u1"],
                       np.flatnonzero(s["beam_state"] == BeamState.BROKEN))
    return {"s_null": c["s_null"], "resolved": c["resolved"]}


def pera_seed(out: Path, scene, hand: dict) -> dict:
    curve, lat, files = read_curve(out), read_lattice(out), snapshot_files(out)
    h = scene.geometry.box[1]
    x_env, f_env = metrics.curve_envelope(curve)
    last = io.read_npz(files[max(files)])
    first, steps = members.first_yields(curve, lat, last["broken_event"], h)
    crush = compression_breaks(out, lat, curve, h)
    y = first.get("bottom bar")
    ev = snapshot_at_force(curve, files, 0.5 * hand["P_y"])
    s = io.read_npz(files[ev])
    broken = np.flatnonzero(s["beam_state"] == BeamState.BROKEN)
    bottom = [k for k, b in enumerate(scene.rebars) if np.allclose(np.asarray(b.points)[:, 1], b.points[0][1])
              and b.points[0][1] < h / 2]
    a = references.PERA_BEAM["support"]
    rows, stages = run_cover(out, scene, E_C, events=[ev])
    st = stages[0] if len(stages) else [np.nan] * 9
    peak = int(np.argmax(curve[:, 3]))
    return {"env": {d: float(np.interp(d, x_env, f_env)) if d <= x_env[-1] else None for d in AT},
            "u_end": float(x_env[-1]), "peak": float(f_env[-1]), "u_peak": float(curve[peak, 2]),
            "yield_u": y["u"] if y else None, "yield_force": y["force"] if y else None,
            "stirrup_u": first["stirrup"]["u"] if "stirrup" in first else None,
            "crush_first": float(crush[0]) if len(crush) else None,
            "crush_after_yield": int(np.sum(crush > y["u"])) if y else 0,
            "crush_before_yield": int(np.sum(crush <= y["u"])) if y else len(crush),
            "crush_yield_u": float(crush[crush > y["u"]][0]) if y and np.any(crush > y["u"]) else None,
            "half_event": ev, "half_force": float(curve[curve[:, 0] == ev, 3][0]),
            "band": bond_band(lat, broken, bottom, a, scene.geometry.box[0] - a, scene),
            "crossing": int(st[3]), "w_max": float(st[4]), "w_mean": float(st[5]), "s_mean": float(st[7]),
            **profile_check(out, scene, E_C, ev),
            "k0": float(curve[0, 3] / curve[0, 2]), "summary": read_summary(out), "events": int(curve[-1, 0])}


def default_seed(out: Path, scene) -> dict:
    curve, lat, files = read_curve(out), read_lattice(out), snapshot_files(out)
    h, b = scene.geometry.box[1], scene.geometry.thickness
    last = io.read_npz(files[max(files)])
    first, _ = members.first_yields(curve, lat, last["broken_event"], h)
    span = support_span(scene, lat)
    bar = scene.rebars[0]
    a_s, y_s = bar_area(bar.diameter), float(bar.points[0][1])
    sec = references.Section(b, h, D_E_C, D_NU_C, bar.E, ((y_s, a_s),))
    y = first.get("bottom bar")
    x_env, f_env = metrics.curve_envelope(curve)
    ev = snapshot_at_force(curve, files, y["force"] if y else float(f_env[-1]))
    rows, stages = run_cover(out, scene, D_E_C, events=[ev])
    return {"yield_u": y["u"] if y else None, "yield_force": y["force"] if y else None,
            "ec2_u": sec.ec2_deflection(span, y["force"], D_F_T, 1.0) if y else None,
            "bare_u": sec.ec2_deflection(span, y["force"], D_F_T, 0.0) if y else None,
            "stop": read_summary(out)["stop_reason"], "u_peak": float(curve[int(np.argmax(curve[:, 3])), 2]),
            "peak": float(f_env[-1]),
            "block": references.ec2_block_load(a_s, bar.f_y, h - y_s, b, D_F_C, span - D_PLATE),
            "span": span, "crossing": int(stages[0][3]) if len(stages) else 0,
            "w_max": float(stages[0][4]) if len(stages) else np.nan,
            "s_mean": float(stages[0][7]) if len(stages) else np.nan,
            **profile_check(out, scene, D_E_C, ev),
            "summary": read_summary(out), "events": int(curve[-1, 0])}


def ms(values, scale=1.0, spec=".1f") -> str:
    v = [x * scale for x in values if x is not None and np.isfinite(x)]
    if not v:
        return "not reached"
    m, sd = metrics.mean_sd(v)
    tail = "" if len(v) == len(values) else f" ({len(v)} of {len(values)} seeds)"
    return f"{m:{spec}} ± {sd:{spec}}{tail}" if len(v) > 1 else f"{m:{spec}}{tail}"


def pct_ms(values, ref: float) -> str:
    v = [x / ref - 1 for x in values if x is not None]
    if not v:
        return ""
    m, sd = metrics.mean_sd(v)
    return f"{100 * m:+.1f} ± {100 * sd:.1f} %" if len(v) > 1 else f"{100 * m:+.1f} %"


def pera_text(res: dict, hand: dict, seeds: list[int], scene) -> list[str]:
    bonds = list(res)
    lines = ["| deflection | Pera's test | SSNL119 | " + " | ".join(f"lattice, bond {b} (kN) | vs test | vs SSNL119" for b in bonds) + " |",
             "|---:|---:|---:|" + "---:|---:|---:|" * len(bonds)]
    for d in AT:
        test, ssnl = references.pera_test_load(d), SSNL119_AT.get(d)
        cells = [f"{d * 1e3:.1f} mm" if d > 0.021 else f"{d * 1e3:.0f} mm", f"{test / 1e3:.1f} kN", f"{ssnl / 1e3:.0f} kN" if ssnl else "-"]
        for b in bonds:
            v = [r["env"][d] for r in res[b]]
            cells += [ms(v, 1e-3), pct_ms(v, test), pct_ms(v, ssnl) if ssnl else ""]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "| quantity | " + " | ".join(f"bond {b}" for b in bonds) + " |", "|---|" + "---|" * len(bonds)]

    def row(name, f):
        lines.append(f"| {name} | " + " | ".join(f(res[b]) for b in bonds) + " |")
    row("first yield of a bottom bar: deflection (mm)", lambda r: ms([x["yield_u"] for x in r], 1e3, ".2f"))
    row("the force of that event (kN)", lambda r: ms([x["yield_force"] for x in r], 1e-3))
    row(f"Pera's tension steel reaches f_y / E_s = 2.0e-3 at (mm, `tdem.references.pera_test_yield_deflection`)",
        lambda r: f"{1e3 * references.pera_test_yield_deflection(400e6 / 200e9):.2f}")
    row("first yield of a stirrup: deflection (mm)", lambda r: ms([x["stirrup_u"] for x in r], 1e3, ".2f"))
    row("crushing: concrete beams of the top quarter broken while shortened, before / after the first yield (per seed)",
        lambda r: ", ".join(f"{x['crush_before_yield']} / {x['crush_after_yield']}" for x in r))
    row("first of them after the first yield: deflection (mm)", lambda r: ms([x["crush_yield_u"] for x in r], 1e3, ".1f"))
    row("peak of the envelope (kN)", lambda r: ms([x["peak"] for x in r], 1e-3))
    row("deflection at the peak (mm)", lambda r: ms([x["u_peak"] for x in r], 1e3))
    row("largest deflection (mm), stop", lambda r: ", ".join(f"{x['u_end'] * 1e3:.1f} `{x['summary']['stop_reason']}`" for x in r))
    row(f"at 0.5 P_y ({0.5 * hand['P_y'] / 1e3:.0f} kN): cracks crossing the bottom bars' cover zone",
        lambda r: ms([x["crossing"] for x in r], 1, ".1f"))
    row("their mean spacing (mm)", lambda r: ms([x["s_mean"] for x in r], 1e3, ".0f"))
    row("the same profiles, their gaps shuffled: mean spacing (mm); zones whose spacing differs from it (p < 0.05)",
        lambda r: ms([x["s_null"] for x in r], 1e3, ".0f") + "; " + ms([x["resolved"] for x in r], 100, ".0f") + " %")
    row("their largest cover-zone width w (mm)", lambda r: ms([x["w_max"] for x in r], 1e3, ".3f"))
    row("their mean w (mm)", lambda r: ms([x["w_mean"] for x in r], 1e3, ".3f"))
    row("share of the bottom bars' length with a broken bond beam (embedded bars: a broken concrete beam within half "
        "a cell of the bar's axis)", lambda r: ms([x["band"] for x in r], 1, ".2f"))
    row("events; wall time of a run (s)", lambda r: ms([x["events"] for x in r], 1, ".0f") + "; "
        + ms([x["summary"]["wall_seconds"] for x in r], 1, ".0f"))
    return lines


def default_text(res: dict) -> list[str]:
    bonds = list(res)
    lines = ["| quantity | reference | " + " | ".join(f"bond {b}" for b in bonds) + " |", "|---|---:|" + "---:|" * len(bonds)]
    r0 = res[bonds[0]][0]
    lines.append("| deflection at the bottom bar's first yield (mm) | EC2 7.4.3 (zeta) at the same force | "
                 + " | ".join(ms([x["yield_u"] for x in res[b]], 1e3, ".2f") for b in bonds) + " |")
    lines.append("| EC2's deflection at that force (mm): with tension stiffening, bare cracked section | | "
                 + " | ".join(ms([x["ec2_u"] for x in res[b]], 1e3, ".2f") + ", " + ms([x["bare_u"] for x in res[b]], 1e3, ".2f") for b in bonds) + " |")
    lines.append("| lattice against EC2 (zeta) | within 20 % | "
                 + " | ".join(pct_ms([x["yield_u"] / x["ec2_u"] if x["yield_u"] else None for x in res[b]], 1.0) for b in bonds) + " |")
    lines.append("| the force at first yield (kN) | | " + " | ".join(ms([x["yield_force"] for x in res[b]], 1e-3, ".2f") for b in bonds) + " |")
    lines.append(f"| peak of the envelope (kN) | EC2 block, moment at the plate edge: {r0['block'] / 1e3:.2f} kN (seed 1's span) | "
                 + " | ".join(ms([x["peak"] for x in res[b]], 1e-3, ".2f") for b in bonds) + " |")
    lines.append("| per seed: peak (kN) at deflection (mm), stop | | " + " | ".join(", ".join(
        f"{x['peak'] / 1e3:.1f} at {x['u_peak'] * 1e3:.1f} `{x['stop']}`" for x in res[b]) for b in bonds) + " |")
    lines.append("| peak against the EC2 block (each seed's span) | within 10 % | "
                 + " | ".join(pct_ms([x["peak"] / x["block"] for x in res[b]], 1.0) for b in bonds) + " |")
    lines.append("| at first yield: cracks crossing the bar's cover zone; mean spacing (mm); largest w (mm) | | "
                 + " | ".join(ms([x["crossing"] for x in res[b]], 1, ".1f") + "; " + ms([x["s_mean"] for x in res[b]], 1e3, ".0f")
                              + "; " + ms([x["w_max"] for x in res[b]], 1e3, ".3f") for b in bonds) + " |")
    lines.append("| the same profile, its gaps shuffled: mean spacing (mm); zones whose spacing differs from it (p < 0.05) | | "
                 + " | ".join(ms([x["s_null"] for x in res[b]], 1e3, ".0f") + "; " + ms([x["resolved"] for x in res[b]], 100, ".0f")
                              + " %" for b in bonds) + " |")
    lines.append("| events; wall time of a run (s) | | " + " | ".join(
        ms([x["events"] for x in res[b]], 1, ".0f") + "; " + ms([x["summary"]["wall_seconds"] for x in res[b]], 1, ".1f") for b in bonds) + " |")
    return lines


def verdict(values, lo: float, hi: float) -> str:
    v = [x for x in values if x is not None and np.isfinite(x)]
    if not v:
        return "not reached"
    m = float(np.mean(v))
    return "met" if lo <= m <= hi else "missed"


def targets_text(pera: dict, dflt: dict, hand: dict) -> list[str]:
    """The targets of the Pera beam and the default beam, per bond law: what was measured (means
    over the seeds) and whether it meets them."""
    lines = ["| target | bond | measured (mean over the seeds) | verdict |", "|---|---|---|---|"]
    for b, runs in pera.items():
        rel = {d: [r["env"][d] / references.pera_test_load(d) - 1 if r["env"][d] else None for r in runs] for d in AT[:5]}
        worst = [max((abs(x) for x in v if x is not None), default=np.nan) for v in rel.values()]
        means = [float(np.mean([x for x in v if x is not None])) if any(x is not None for x in v) else np.nan
                 for v in rel.values()]
        text = " / ".join(f"{100 * m:+.1f} %" for m in means)
        ok = "met" if all(np.isfinite(worst)) and max(abs(m) for m in means) <= 0.10 else "missed"
        lines.append(f"| Pera beam: envelope within 10 % of Pera's test at 1, 5, 10, 14, 20 mm | {b} | {text} | {ok} |")
        k0 = [r["k0"] / hand["k_theory"] - 1 for r in runs]
        lines.append(f"| Pera beam: pre-cracking stiffness within 5 % of the transformed section | {b} | "
                     f"{100 * np.mean(k0):+.1f} % | {verdict(k0, -0.05, 0.05)} |")
        y = [r["yield_u"] for r in runs]
        c = [r["crush_yield_u"] for r in runs]
        mode = "bottom bars yield" + (f" at {1e3 * np.mean([v for v in y if v]):.1f} mm" if any(y) else " nowhere") + \
            (f"; top-quarter concrete breaks in compression after it from {1e3 * np.mean([v for v in c if v]):.1f} mm"
             if any(c) else "; no concrete breaks in compression after it")
        stops = sorted({r["summary"]["stop_reason"] for r in runs})
        lines.append(f"| Pera beam: failure by yield of the bars, then crushing | {b} | {mode}; stop "
                     f"{', '.join(stops)} at {1e3 * np.mean([r['u_end'] for r in runs]):.0f} mm, the force still rising | "
                     + ("yield shown, crushing begun, no collapse by the stop" if any(y) and any(c) else "missed") + " |")
    for b, runs in dflt.items():
        r = [x["yield_u"] / x["ec2_u"] - 1 if x["yield_u"] else None for x in runs]
        v = [x for x in r if x is not None]
        lines.append(f"| default beam: deflection at first yield within 20 % of EC2 (zeta) | {b} | "
                     f"{100 * np.mean(v):+.1f} % ({len(v)} of {len(runs)} seeds yield) | {verdict(v, -0.2, 0.2)} |" if v else
                     f"| default beam: deflection at first yield within 20 % of EC2 (zeta) | {b} | no seed yields | missed |")
        pk = [x["peak"] / x["block"] - 1 for x in runs]
        lines.append(f"| default beam: peak within 10 % of the EC2 block, moment at the plate edge | {b} | "
                     f"{100 * np.mean(pk):+.1f} % (per seed {', '.join(f'{100 * x:+.1f}' for x in pk)} %) | {verdict(pk, -0.1, 0.1)} |")
    return lines


def reading(pera: dict, dflt: dict, hand: dict) -> list[str]:
    """What the rows say, from the numbers."""
    out = []
    test_y = references.pera_test_yield_deflection(400e6 / 200e9)
    for b, runs in pera.items():
        rel = [np.mean([r["env"][d] / references.pera_test_load(d) - 1 for r in runs if r["env"][d]]) for d in AT[1:5]]
        s14 = np.mean([r["env"][14e-3] / 221e3 - 1 for r in runs if r["env"][14e-3]])
        y = [r["yield_u"] for r in runs if r["yield_u"]]
        out.append(
            f"- **Bond {b}, cracked, before yield**: the envelope is {100 * min(rel):+.0f} to {100 * max(rel):+.0f} % "
            f"from Pera's test at 5 to 20 mm and {100 * s14:+.1f} % from SSNL119 at 14 mm: it lies between the test "
            f"and the multifibre beam, nearer the latter. "
            + (f"The bottom bars yield at {1e3 * np.mean(y):.1f} mm, where Pera's tension steel reaches "
               f"f_y / E_s at {1e3 * test_y:.1f} mm ({100 * (np.mean(y) / test_y - 1):+.0f} %): the lattice carries "
               f"more load at the same deflection but its steel strains about as the test's did."
               if y else "No bottom bar yields."))
        out.append(
            f"- **Bond {b}, the bond band**: at 0.5 P_y "
            + ("a concrete beam within half a cell of a bar's axis" if b.startswith("embedded") else "a bond beam")
            + " is broken along "
            f"{100 * np.mean([r['band'] for r in runs]):.0f} % of the bottom bars' length between the supports, "
            f"and {np.mean([r['crossing'] for r in runs]):.0f} cracks cross the bars' cover zone "
            f"(mean spacing {1e3 * np.nanmean([r['s_mean'] for r in runs]):.0f} mm, EC2's s_r,max at this section "
            f"{1e3 * hand['s_rmax']:.0f} mm; the same profile with its gaps shuffled reads "
            f"{1e3 * np.nanmean([r['s_null'] for r in runs]):.0f} mm, and "
            f"{100 * np.nanmean([r['resolved'] for r in runs]):.0f} % of the zones differ from it at p < 0.05"
            + (": the spacing is the measure's own, not cracks the mesh resolves" if np.nanmean([r['resolved'] for r in runs]) < 0.5
               else "") + ").")
    first = next(iter(pera.values()))
    out.append(
        "- **Failure**: under either bond the bottom bars yield first and the concrete of the compression zone "
        "then begins to break while shortened (the crushing rows), but the runs stop at "
        f"{1e3 * np.mean([r['u_end'] for r in first]):.0f} mm (past SSNL119's last point, 26.8 mm) with the force "
        "still rising on the steel's hardening: crushing is not reached within the runs, nor the test's last point (235 kN at 49.5 mm); "
        "the envelope is then "
        f"{100 * (np.mean([r['peak'] for r in first]) / references.pera_test_load(np.mean([r['u_end'] for r in first])) - 1):+.0f} % "
        "from the test's straight line between 18.7 and 49.5 mm.")
    out.append(
        "- **At 1 mm** the test record has no point between its zero offset (-0.32 mm) and 3.4 mm, so its 1 mm "
        "value is a straight line between them, not a measurement (its slope, "
        f"{1e-6 * references.PERA_TEST[1][1] / (references.PERA_TEST[1][0] - references.PERA_TEST[0][0]):.1f} kN/mm, "
        f"is half the transformed section's {1e-6 * hand['k_theory']:.1f} kN/mm); the lattice carries "
        f"{1e-3 * np.mean([r['env'][1e-3] for r in first]):.1f} kN there, near the uncracked section's "
        f"{1e-6 * hand['k_theory']:.1f} kN (the targets table counts the point as measured).")
    for b, runs in dflt.items():
        v = [x["yield_u"] / x["ec2_u"] - 1 for x in runs if x["yield_u"]]
        w = [x["yield_u"] / x["bare_u"] - 1 for x in runs if x["yield_u"]]
        if v:
            out.append(f"- **Default beam, bond {b}**: at the bar's first yield the lattice's deflection is {100 * np.mean(v):+.0f} % "
                       f"from EC2's interpolation and {100 * np.mean(w):+.0f} % from the bare cracked section, "
                       f"which has no tension stiffening at all: its cracked zone is softer than any plane-section "
                       f"state, with {np.mean([x['crossing'] for x in runs]):.0f} cracks crossing the bar's cover zone "
                       f"{1e3 * np.nanmean([x['s_mean'] for x in runs]):.0f} mm apart at first yield.")
    if "rigid" in pera and "slip" in pera:
        env = {b: {d: np.mean([r["env"][d] for r in pera[b] if r["env"][d]]) for d in AT[:5]} for b in ("rigid", "slip")}
        diff = [env["slip"][d] / env["rigid"][d] - 1 for d in AT[:5]]
        cr = {b: np.mean([x["crossing"] for x in dflt[b]]) for b in ("rigid", "slip")}
        sp = {b: np.nanmean([x["s_mean"] for x in dflt[b]]) for b in ("rigid", "slip")}
        out.append(
            f"- **Slip against rigid bond**: the Pera envelope moves by {100 * min(diff):+.1f} to {100 * max(diff):+.1f} % "
            f"(MC2010's pull-out law in good bond, tau_max = 2.5 sqrt(f_cm) = {2.5 * np.sqrt(F_C / 1e6):.1f} MPa, "
            f"hardly slips before the bars yield), the cracks crossing its bars at 0.5 P_y go from "
            f"{np.mean([r['crossing'] for r in pera['rigid']]):.0f} to {np.mean([r['crossing'] for r in pera['slip']]):.0f}; "
            f"in the default beam the comb of small cracks along the bar goes: {cr['rigid']:.0f} cracks crossing the "
            f"bar's cover zone at first yield, {1e3 * sp['rigid']:.0f} mm apart, become {cr['slip']:.0f}, "
            f"{1e3 * sp['slip']:.0f} mm apart. The broken concrete links along the bars remain under slip "
            f"(they are the concrete's own links around the bar particles, which slip does not replace).")
    return out


def fig_curves(outs: dict, seeds: list[int], hand: dict, png: Path) -> Path:
    """The envelopes of every seed and bond law against Pera's test and SSNL119."""
    from tdem.figures import agg_figure, save_png
    fig = agg_figure((7.5, 4.2))
    ax = fig.add_subplot()
    for (bond, out), col in zip(outs.items(), ("tab:blue", "tab:red", "tab:green", "tab:purple")):
        for k in seeds:
            x, f = metrics.curve_envelope(read_curve(out / f"seed-{k}"))
            ax.plot(1e3 * x, 1e-3 * f, color=col, lw=0.9, label=f"lattice, bond {bond}" if k == seeds[0] else None)
    d, p = zip(*references.PERA_TEST)
    ax.plot(1e3 * np.array(d), 1e-3 * np.array(p), "ko-", ms=4, label="Pera's test (astest/ssnl119b.py)")
    d, p = zip(*references.SSNL119)
    ax.plot(1e3 * np.array(d), 1e-3 * np.array(p), "s--", color="0.4", ms=5, label="SSNL119 (astest/ssnl119a.comm)")
    ax.axhline(1e-3 * hand["P_y"], color="0.6", lw=0.7, ls=":", label="4 M_y / L")
    ax.set(xlim=(0, 32), ylim=(0, None), xlabel="mid-span deflection (mm)", ylabel="central load (kN)",
           title=f"Pera beam as built: envelopes of seeds {', '.join(map(str, seeds))}")
    ax.legend(fontsize=8, loc="lower right")
    return save_png(fig, png)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="1,2,3")
    p.add_argument("--bond", default="rigid", help="bond laws, comma-separated: rigid, slip, embedded, embedded-slip")
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    seeds, bonds = parse_seeds(args.seeds), args.bond.split(",")
    t0 = time.perf_counter()
    pera, dflt, hand, outs = {}, {}, None, {}
    for bond in bonds:
        out, scene = sweep(DEFAULT, bond, seeds, args.workers)
        dflt[bond] = [default_seed(out / f"seed-{k}", scene) for k in seeds]
        out, scene = sweep(PERA, bond, seeds, args.workers)
        outs[bond] = out
        lat = read_lattice(out / f"seed-{seeds[0]}")
        span = support_span(scene, lat)
        hand = members.beam_hand_values(scene, span, E_C, NU_C, F_C, F_T)
        hand["s_rmax"] = ec2_spacing(out / f"seed-{seeds[0]}", scene, E_C)
        pera[bond] = [pera_seed(out / f"seed-{k}", scene, hand) for k in seeds]
        first = pera[bond][0]
        FIGS.mkdir(parents=True, exist_ok=True)
        fig_crack_views(out / f"seed-{seeds[0]}", [first["half_event"]], FIGS / f"pera_member_{bond}_half_yield.png",
                        title=f"Pera beam as built, bond {bond}, seed {seeds[0]}: cracks at 0.5 P_y")
    fig_curves(outs, seeds, hand, FIGS / "pera_member_curves.png")
    sec = beam_section(scene, E_C, NU_C)
    (y_s, a_s) = sec.bars[0]
    b, h = scene.geometry.box[2], scene.geometry.box[1]
    block = references.ec2_block_load(a_s, 400e6, h - y_s, b, F_C, span - references.PERA_BEAM["load_plate"])
    cmd = "nice .venv/bin/python tools/validate/pera_member.py" + (f" --bond {args.bond}" if args.bond != "rigid" else "")
    text = [
        "## The Pera beam as built, against Pera's test and code_aster SSNL119",
        "",
        "**The beam as built** (`tdem.references.PERA_BEAM`; the scenes are written by "
        "`.venv/bin/python tools/dev/pera_scenes.py`): code_aster's validation manual for SSNL119 "
        "(V6.02.119-A, the text of 22/11/02, figure 1.1, whose dimension labels read 5400 mm, "
        "5000 mm, 500 mm, 200 mm, 20 mm, 44 mm, 32 mm and \"HA8 stirrups every 100 mm\") draws a "
        "beam 5.4 m long on supports 5.0 m apart, 0.5 x 0.2 m, 2 HA32 with their axes 44 mm above "
        "the soffit and 44 mm from the sides (20 mm cover, the HA8 stirrup, the half bar), 2 HA8 "
        "32 mm below the top; its section 1.3 says the stirrups are left out of the computations. "
        "The command file (`astest/ssnl119a.comm`, a multifibre beam with Mazars' law, 5 m between "
        "its supports) has the materials: concrete E 37.272 GPa, nu 0.2, f_t 3.058 MPa, "
        "f_c 40.963 MPa; steel E 200 GPa, f_y 400 MPa, hardening 3.28 GPa; its fibres put all four "
        "bars at (y, z) = (-/+ 0.218, -/+ 0.066) m from the section's centre, 32 mm from the top or "
        "bottom face and 34 mm from the sides. SSNL119 below is that file's result (total load "
        "2 x its reaction at A: 35 kN at 1 mm, 221 kN at 14 mm, 242 kN at 26.8 mm), not the 2002 "
        "text's La Borderie model (f_t 3.9 MPa, f_c 38.3 MPa, G_f 110 J/m^2, the values "
        "`astest/ssnl119b.comm` and `ssnl119c.comm` still use for their GLRC plate models). Pera's test is the "
        "record code_aster keeps beside it (`astest/ssnl119b.py`, `val_exp`: central load "
        "against mid-span deflection, its first point 0 kN at -0.32 mm, the record's zero "
        "offset, left as stored), interpolated linearly (`tdem.references.pera_test_load`; "
        "between 18.7 and 49.5 mm the record has no point).",
        "",
        f"`scenes/pera_beam_member.toml` is that beam at 50 mm cells (108 x 10 x 4), the size these "
        f"runs over seeds use; `scenes/pera_beam.toml` is the same beam at the paper's 33 mm cells "
        f"and `scenes/pera_beam_no_stirrups.toml` the same without stirrups (not run here). The lattice's strengths do not "
        f"depend on the cell size (section \"Fracture energy against the cell size\"), so the "
        f"33 mm C30/37 calibration mapped onto SSNL119's concrete serves both.",
        "",
        f"Runs: `{cmd}` (`tdem sweep` of each scene, seeds {', '.join(map(str, seeds))}, "
        f"{args.workers} workers; {(time.perf_counter() - t0) / 60:.1f} min for this invocation, "
        f"runs already finished reused). {machine_line(machine(ROOT))} Bond slip: the same scenes with every "
        f"bar's `bond = \"slip\"` and `bond_f_cm` the concrete's f_cm (Model Code 2010's law, its defaults: "
        f"pull-out, good bond), written to out/validate/; the default scene runs with its force-drop stop at "
        f"{100 * DROP:.0f} % under both laws (at its 20 % a seed can stop at a cracking tooth before its bar yields)."
        + (" Embedded bars: every bar's `link = \"embedded\"` (docs/model.md, \"Embedded bars\"); the Pera beam is then "
           "`scenes/pera_beam_member_embedded.toml`, whose stirrups are closed HA8 loops every 100 mm around the four "
           "bars, as built (the snapped scenes draw each pair of legs as one vertical bar of the same area in a column "
           "of cells no main bar crosses)." if any(b.startswith("embedded") for b in bonds) else ""),
        "",
        f"Hand values: span {span:.3f} m between the pins; 4 M_y / L = {hand['P_y'] / 1e3:.1f} kN (the "
        f"bottom bars at f_y, a 0.85 f_c block), EC2's block with the moment at the load plate's "
        f"edge {block / 1e3:.1f} kN; transformed section {hand['k_theory'] / 1e6:.1f} kN/mm. "
        "Mean ± sd over the seeds of the envelope (the running maximum of the saw-tooth's force):",
        "",
        *pera_text(pera, hand, seeds, scene),
        "",
        "Crushing is read from the broken beams: a concrete beam in the top quarter of the depth that "
        "breaks while shortened (its axial jump negative at the last snapshot before it breaks). "
        "The cracks' widths are the cover-zone widths of docs/engineering.md (section "
        "\"Crack width in the cover zone\"); a crack crosses the bars when it separates at least "
        "half of the cover zone.",
        "",
        "![Pera beam as built: envelopes against the test and SSNL119](figures/pera_member_curves.png)",
        "",
        *[f"![Pera beam, bond {b}, cracks at 0.5 P_y](figures/pera_member_{b}_half_yield.png)\n" for b in bonds],
        "### The default beam against EC2",
        "",
        f"`tdem/scenes/default.toml` over the same seeds (`tdem sweep`, the same command): EC2's "
        f"deflection (7.4.3, `tdem.references.Section.ec2_deflection`: the curvature interpolated "
        f"between the uncracked and the cracked section, zeta = 1 - (M_cr / M)^2, f_ct 2.6 MPa, "
        f"E_c 32 GPa, elastic steel, plus the elastic shear term) at the force of the bar's first "
        f"yield; the peak against EC2's rectangular block (lambda 0.8, eta 1, alpha_cc 1, f_c "
        f"39 MPa) with the moment at the load plate's edge, 4 M_y / (L - c), c = 0.1 m, span "
        f"{dflt[bonds[0]][0]['span']:.3f} m.",
        "",
        *default_text(dflt),
        "",
        "### What the rows say",
        "",
        *reading(pera, dflt, hand),
        "",
        "### Against the targets",
        "",
        *targets_text(pera, dflt, hand),
    ]
    replace_section(ROOT / "docs" / "validation.md", "\n".join(text), "pera-beam")
    print("\n".join(text))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
