#!/usr/bin/env python
"""Where a tension test's fracture energy goes: how much of it the lattice dissipates before its
peak, how far the broken beams spread along the load, and what stress the box still carries at
Model Code 2010's w_c, for both criteria in 2D and 3D.

    nice -n 10 .venv/bin/python tools/validate/fracture_localization.py [--seeds 4 5 6]

The C30/37 tables without saw-tooth (scenes/concrete/c30_{2,3}d.toml, the paper's criterion;
c30_{2,3}d_traction.toml, the facet-traction law) on the fracture-energy test of
tdem.fracture_test (the n x 4n box in 2D, n x 2n x 2n in 3D, n the strength prism's cells across,
at the calibration cell size), run to MC2010's w_c = 5 G_F / f_t with G_F = 73 f_cm^0.18 for
f_cm = 38 MPa. Per run: the work of fracture (J/m^2) to the peak and to w_c; the force at the
crack openings 0.05 mm and w_c over the peak, beside MC2010's bilinear softening stress there
over f_t (tdem.references.mc2010_softening_stress); the beams broken before the peak and to w_c;
and the *band*: the fewest grid layers across the load (of the box's n along it) that hold 90 %
of the beams broken to w_c (a single crack: one or two layers). Writes the section "Where the
tension test's fracture energy goes" of docs/validation.md; runs cached in
out/validate_fracture_localization/results.json.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from tdem.backend import init_taichi
from tdem.calibrate import STRENGTH_CELLS, STRENGTH_EVENTS, GF_EVENTS_FACTOR, prism_sample
from tdem.fracture_test import crack_opening, fracture_cells, run_fracture, work_to_opening
from tdem.material import CALIBRATED_CELL, HELD_OUT_SEEDS
from tdem.model import build_model
from tdem.references import mc2010_crack_opening, mc2010_fracture_energy, mc2010_softening_stress
from tdem.scene import load_concrete
from tdem.studies.report import JsonCache, machine, machine_line, replace_titled_section

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "validation.md"
TITLE = "Where the tension test's fracture energy goes"
TOOL = "nice -n 10 .venv/bin/python tools/validate/fracture_localization.py"
F_T, F_CM = 2.9e6, 38e6
TABLES = {("strain", 2): "c30_2d.toml", ("traction", 2): "c30_2d_traction.toml",
          ("strain", 3): "c30_3d.toml", ("traction", 3): "c30_3d_traction.toml"}
PROBE = 0.05e-3          # a crack opening past MC2010's kink (m)
SHARE = 0.9              # the band holds this share of the broken beams


def force_at(opening: np.ndarray, force: np.ndarray, w: float) -> float:
    """The force of the first event whose crack opening passes ``w`` (the last event's if none)."""
    beyond = np.flatnonzero(opening > w)
    return float(force[beyond[0]] if len(beyond) else force[-1])


def band(x: np.ndarray, lo: float, length: float, layers: int) -> int:
    """The fewest of ``layers`` equal slabs along x over [lo, lo + length] that hold SHARE of
    the points x."""
    h = np.sort(np.histogram(x, bins=layers, range=(lo, lo + length))[0])[::-1]
    return int(np.searchsorted(np.cumsum(h), SHARE * len(x) - 1e-9) + 1)


def run(table: str, dim: int, seed: int, g_f: float) -> dict:
    n = STRENGTH_CELLS[dim]
    cells = fracture_cells(dim, n)
    solid, lat = prism_sample(dim, cells, CALIBRATED_CELL[dim], seed)
    r = run_fracture(build_model(lat, load_concrete(ROOT / "scenes" / "concrete" / table)), solid,
                     mc2010_crack_opening(g_f, F_T), STRENGTH_EVENTS[dim] * GF_EVENTS_FACTOR)
    rows = r["rows"]
    d, f, beam = rows[:, 2], rows[:, 3], rows[:, 4].astype(int)
    area = float(np.prod(solid.size[1:])) * lat.thickness
    w = crack_opening(d, f)
    k = int(np.argmax(f))
    broken = beam[beam >= 0]
    x = lat.beam_centroid[broken, 0]
    return {"peak": float(f[k]) / area, "W_peak": work_to_opening(d[:k + 2], f[:k + 2], np.inf) / area,
            "W_wc": r["work_of_fracture"], "probe": force_at(w, f, PROBE) / f[k],
            "at_wc": force_at(w, f, mc2010_crack_opening(g_f, F_T)) / f[k],
            "broken_peak": int(np.sum(beam[:k + 1] >= 0)), "broken": int(len(broken)),
            "beams": int(lat.beam_count), "band": band(x, float(solid.lo[0]), float(solid.size[0]), cells[0]),
            "layers": int(cells[0]), "events": int(len(rows)), "stop": r["stop_reason"],
            "seconds": r["seconds"]}


def reading(stats: dict, g_f: float, ref_probe: float, ref_wc: float) -> str:
    """What the rows say, from their means."""
    s3, t3 = stats["strain", 3], stats["traction", 3]
    return (
        f"In 3D both criteria spread the broken beams over about {s3['band']:.0f} (strain) and "
        f"{t3['band']:.0f} (traction) of the box's 8 layers: at 33 mm cells no single crack "
        "forms under either. What differs is the stress the broken band still carries: under the "
        f"paper's criterion {s3['probe']:.2f} of the peak at 0.05 mm and {s3['at_wc']:.2f} at w_c "
        f"(MC2010's softening: {ref_probe:.2f} and {ref_wc:.2f} f_t), under the facet law "
        f"{t3['probe']:.2f} and {t3['at_wc']:.2f}. That slow softening is where the facet law's "
        f"work to w_c ({t3['W_wc']:.0f} J/m^2, {t3['W_wc'] / g_f:.2f} x MC2010's {g_f:.1f}) comes "
        "from, and a saw-tooth, which only adds energy, cannot bring it down. A likely reason, not "
        "measured here: the facet law reads the particles' stresses, each an average over the "
        "particle's beams, where the paper's criterion reads each beam's own stretch, so a broken "
        "facet raises its neighbours' criterion less.")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=list(HELD_OUT_SEEDS))
    args = ap.parse_args()
    init_taichi("cpu")
    info = machine()
    g_f = mc2010_fracture_energy(F_CM)
    w_c = mc2010_crack_opening(g_f, F_T)
    cache = JsonCache(ROOT / "out" / "validate_fracture_localization" / "results.json")
    ref_probe = float(mc2010_softening_stress(PROBE, g_f, F_T)) / F_T
    ref_wc = float(mc2010_softening_stress(w_c, g_f, F_T)) / F_T
    lines = ["| criterion | dim | box (cells) | peak (MPa) | work to the peak (J/m^2) | work to w_c "
             "(J/m^2) | / MC2010 G_F | force at 0.05 mm / peak | at w_c / peak | beams broken "
             "before the peak | to w_c (of all) | band: layers holding 90 % of them | s |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    stats = {}
    for (failure, dim), table in TABLES.items():
        rs = [cache.get(f"{table}-{seed}", lambda: run(table, dim, seed, g_f)) for seed in args.seeds]

        def ms(key, scale=1.0, fmt=".1f"):
            v = np.array([r[key] for r in rs], float) * scale
            return f"{v.mean():{fmt}} ± {v.std(ddof=1):{fmt}}" if len(v) > 1 else f"{v[0]:{fmt}}"
        cells = " x ".join(map(str, fracture_cells(dim, STRENGTH_CELLS[dim])))
        lines.append(
            f"| {failure} | {dim}D | {cells} | {ms('peak', 1e-6, '.2f')} | {ms('W_peak')} | {ms('W_wc')} | "
            f"{np.mean([r['W_wc'] for r in rs]) / g_f:.2f} | {ms('probe', fmt='.2f')} | "
            f"{ms('at_wc', fmt='.2f')} | {ms('broken_peak', fmt='.0f')} | {ms('broken', fmt='.0f')} "
            f"({np.mean([r['beams'] for r in rs]):.0f}) | {ms('band', fmt='.1f')} of {rs[0]['layers']} | "
            f"{sum(r['seconds'] for r in rs):.0f} |")
        stats[failure, dim] = {k: float(np.mean([r[k] for r in rs])) for k in ("W_wc", "probe", "at_wc", "band")}
    body = "\n".join([
        f"Regenerate: `{TOOL}`. The C30/37 tables without saw-tooth (scenes/concrete/c30_2d.toml, "
        "c30_3d.toml: the paper's criterion; c30_2d_traction.toml, c30_3d_traction.toml: the "
        "facet-traction law) on the fracture-energy test (tdem.fracture_test, at the calibration "
        "cell size, 10 mm in 2D and 33 mm in 3D, frictionless platens), seeds "
        f"{', '.join(map(str, args.seeds))}, run to MC2010's w_c = 5 G_F / f_t = {w_c * 1e3:.3f} mm "
        f"(G_F = 73 f_cm^0.18 = {g_f:.1f} J/m^2 for f_cm = 38 MPa, f_t = 2.9 MPa); mean ± sd over "
        "the seeds. The crack opening is the imposed displacement less the intact box's elastic "
        "elongation at the event's force. MC2010's bilinear softening carries "
        f"{ref_probe:.2f} f_t at 0.05 mm and {ref_wc:.2f} f_t at w_c. Band: the fewest grid layers "
        "across the load that hold 90 % of the beams broken to w_c (a single crack takes one or "
        "two). s: the event loops' wall time of all the seeds. " + machine_line(info),
        "", *lines, "", reading(stats, g_f, ref_probe, ref_wc)])
    replace_titled_section(DOC, TITLE, body)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
