#!/usr/bin/env python
"""What the 3D strength fit costs at the shipped cell size (33 mm) against its prism size, and
what a smaller prism costs in accuracy.

    nice -n 10 .venv/bin/python tools/bench/calibrate_3d.py [--cells 6] [--seeds 3]

Fits the C30/37 targets (E 33 GPa, nu 0.2, f_t 2.9 MPa, f_c 38 MPa: scenes/concrete/c30_3d.toml's)
with `tdem calibrate`'s fit (tdem.calibrate.calibrate_strength) on the (2n, n, n) prism, timing
it (wall and this process's CPU seconds: on a busy machine the CPU seconds are what a quiet one
would take, the fit being one thread), then tests the fitted table on the held-out seeds
(tdem.material.HELD_OUT_SEEDS) of the default 16 x 8 x 8 prism, beside the shipped table (fitted
on that prism). Writes the section "Calibration cost in 3D" of docs/performance.md; results
cached in out/bench_calibrate_3d/results.json.
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from tdem.backend import init_taichi
from tdem.calibrate import (RATIO_FIRST, RATIO_FIRST_STEP, RATIO_TOL, STRENGTH_CELLS, STRENGTH_DROP,
                            calibrate_strength, prism_sample)
from tdem.material import CALIBRATED_CELL, HELD_OUT_SEEDS, run_strength
from tdem.model import build_model
from tdem.scene import Concrete, load_concrete
from tdem.studies.report import JsonCache, replace_titled_section

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "performance.md"
TITLE = "Calibration cost in 3D"
TOOL = "nice -n 10 .venv/bin/python tools/bench/calibrate_3d.py"
TARGET = dict(E=33e9, nu=0.2, ft=2.9e6, fc=38e6)
REFERENCE_N = 8          # the 16 x 8 x 8 prism the shipped tables of scenes/concrete/ were fitted on


def fit(n: int, seeds: int) -> dict:
    t, c = time.perf_counter(), time.process_time()
    r = calibrate_strength(3, TARGET["E"], TARGET["nu"], TARGET["ft"], TARGET["fc"],
                           CALIBRATED_CELL[3], n, seeds)
    return r | {"wall": time.perf_counter() - t, "cpu": time.process_time() - c}


def evaluation(n: int) -> dict:
    """One step of the strength fit on one seed: a tension and a compression test of the
    (2n, n, n) prism (seed 1) with the shipped table, their CPU and wall seconds and events."""
    concrete = load_concrete(ROOT / "scenes" / "concrete" / "c30_3d.toml")
    solid, lat = prism_sample(3, (2 * n, n, n), CALIBRATED_CELL[3], 1)
    m = build_model(lat, concrete)
    t0, c0 = time.perf_counter(), time.process_time()
    rt = run_strength(m, solid, 0, "tension", "frictionless", 8000, STRENGTH_DROP["tension"])
    rc = run_strength(m, solid, 0, "compression", "frictionless", 8000, STRENGTH_DROP["compression"])
    return dict(cpu=time.process_time() - c0, wall=time.perf_counter() - t0, ev_t=rt["events"],
                ev_c=rc["events"], ft=rt["peak_stress"], fc=rc["peak_stress"])


def step_count(bracket: str, n: int = 5) -> dict:
    """Strength tests of a one-seed fit on the (2n, n, n) prism with the fit's bracket start
    (``new``: tdem.calibrate.RATIO_FIRST, factors of RATIO_FIRST_STEP) or the former one
    (``old``: 10, factors of 4), both with Brent's method to its end, or (``tol``) the fit as it
    is: the new start, stopped at the first test within tdem.calibrate.RATIO_TOL of f_c / f_t;
    and the fitted ratio."""
    import tdem.calibrate as cal
    first, step, tol = cal.RATIO_FIRST, cal.RATIO_FIRST_STEP, dict(cal.RATIO_TOL)
    if bracket == "old":
        cal.RATIO_FIRST, cal.RATIO_FIRST_STEP = {2: 10.0, 3: 10.0}, 4.0
    if bracket != "tol":
        cal.RATIO_TOL[3] = 0.0
    try:
        lines = []
        c0 = time.process_time()
        r = cal.calibrate_strength(3, TARGET["E"], TARGET["nu"], TARGET["ft"], TARGET["fc"],
                                   CALIBRATED_CELL[3], n, 1, lines.append)
    finally:
        cal.RATIO_FIRST, cal.RATIO_FIRST_STEP = first, step
        cal.RATIO_TOL.update(tol)
    return {"tests": sum("strength test" in x for x in lines), "cpu": time.process_time() - c0,
            "ratio": r["theta_cr"] / r["eps_cr"], "f_c": r["f_c"]["mean"]}


def held_out(concrete: dict) -> dict:
    """E, nu, f_t, f_c of a table on the held-out seeds of the default prism."""
    c = Concrete(**{k: concrete[k] for k in ("E_b", "alpha", "eps_cr", "theta_cr", "nu_b")})
    n = REFERENCE_N
    out = {"E": [], "nu": [], "f_t": [], "f_c": []}
    for seed in HELD_OUT_SEEDS:
        solid, lat = prism_sample(3, (2 * n, n, n), CALIBRATED_CELL[3], seed)
        m = build_model(lat, c)
        t = run_strength(m, solid, 0, "tension", "frictionless", 8000, STRENGTH_DROP["tension"])
        k = run_strength(m, solid, 0, "compression", "frictionless", 8000, STRENGTH_DROP["compression"])
        for key, v in (("E", t["E"]), ("nu", t["nu"]), ("f_t", t["peak_stress"]), ("f_c", k["peak_stress"])):
            out[key].append(v)
    return {k: [float(np.mean(v)), float(np.std(v, ddof=1))] for k, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[6])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--steps", type=int, nargs="+", default=[6, 7, 8], help="prism sizes n timed")
    args = ap.parse_args()
    init_taichi("cpu")
    cache = JsonCache(ROOT / "out" / "bench_calibrate_3d" / "results.json")
    shipped = load_concrete(ROOT / "scenes" / "concrete" / "c30_3d.toml")
    rows = [("shipped c30_3d.toml", REFERENCE_N, None,
             cache.get("held-shipped", lambda: held_out(shipped.__dict__)))]
    for n in args.cells:
        tag = f"{n}-{args.seeds}-tol{RATIO_TOL[3]:g}"     # the fit as it stops now
        r = cache.get(f"fit-{tag}", lambda: fit(n, args.seeds))
        rows.append((f"fit on 2n x n x n, n = {n}", n, r, cache.get(f"held-{tag}",
                                                                     lambda: held_out(r))))
    table = ["| table | n | CPU s / seed | wall s / seed | E (GPa) | nu | f_t (MPa) | f_c (MPa) |",
             "|---|---|---|---|---|---|---|---|"]
    for name, n, r, h in rows:
        cost = (f"{r['cpu'] / args.seeds:.0f} | {r['wall'] / args.seeds:.0f}" if r else "- | -")
        table.append(f"| {name} | {n} | {cost} | {h['E'][0] / 1e9:.2f} +- {h['E'][1] / 1e9:.2f} | "
                     f"{h['nu'][0]:.3f} +- {h['nu'][1]:.3f} | {h['f_t'][0] / 1e6:.2f} +- {h['f_t'][1] / 1e6:.2f} | "
                     f"{h['f_c'][0] / 1e6:.2f} +- {h['f_c'][1] / 1e6:.2f} |")
    steps = ["| n | prism cells | CPU s (tension + compression) | events tension + compression | "
             "f_t (MPa) | f_c (MPa) |", "|---|---|---|---|---|---|"]
    for n in args.steps:
        e = cache.get(f"eval-{n}", lambda: evaluation(n))
        steps.append(f"| {n} | {2 * n} x {n} x {n} | {e['cpu']:.1f} | {e['ev_t']} + {e['ev_c']} | "
                     f"{e['ft'] / 1e6:.2f} | {e['fc'] / 1e6:.2f} |")
    counts = {b: cache.get(f"count-{b}-5", lambda: step_count(b)) for b in ("old", "new", "tol")}
    body = "\n".join([
        f"Regenerate: `{TOOL} --cells {' '.join(map(str, args.cells))} --seeds {args.seeds}` "
        f"(CPU: {os.uname().machine}, {os.cpu_count()} cores shared with other work: the CPU "
        "seconds are this process's, what a quiet machine's wall time would be for a one-thread "
        "fit). The C30/37 targets, E 33 GPa, nu 0.2, f_t 2.9 MPa, f_c 38 MPa at 33 mm cells; each "
        f"table tested on the held-out seeds {', '.join(map(str, HELD_OUT_SEEDS))} of the default "
        f"{2 * REFERENCE_N} x {REFERENCE_N} x {REFERENCE_N} prism the shipped tables were fitted on "
        f"(mean +- sd); `tdem calibrate --dim 3` fits on n = {STRENGTH_CELLS[3]} by default.",
        "", *table, "",
        "One step of the fit (a tension and a compression test of one seed, the shipped table, "
        "seed 1) against the prism size; a fit takes a few such steps a seed (the root find on "
        "theta_cr / eps_cr, then the final tests) besides the elastic fit:",
        "", *steps, "",
        "Strength tests of a one-seed fit (10 x 5 x 5 prism) with Brent's method to its end and the "
        f"bracket's start from 10 by factors of 4: {counts['old']['tests']} (theta_cr / eps_cr "
        f"{counts['old']['ratio']:.1f}); from {RATIO_FIRST[3]:g} by factors of {RATIO_FIRST_STEP:g}: "
        f"{counts['new']['tests']} ({counts['new']['ratio']:.1f}); from there stopped at the first test "
        f"within {100 * RATIO_TOL[3]:g} % of f_c / f_t (the fit as it is, tdem.calibrate.RATIO_TOL): "
        f"{counts['tol']['tests']} ({counts['tol']['ratio']:.1f}, f_c {counts['tol']['f_c'] / 1e6:.2f} "
        f"MPa against {counts['new']['f_c'] / 1e6:.2f} with Brent's end). With the final tests, a fit "
        f"on the default 16 x 8 x 8 prism then takes about {counts['tol']['tests'] + 1} steps of "
        f"{cache.data['eval-8']['cpu']:.0f} CPU s a seed, "
        f"{(counts['tol']['tests'] + 1) * cache.data['eval-8']['cpu'] / 60:.1f} min besides the "
        f"elastic fit (Brent's end: {(counts['new']['tests'] + 1) * cache.data['eval-8']['cpu'] / 60:.1f} "
        f"min; the first bracket: {(counts['old']['tests'] + 1) * cache.data['eval-8']['cpu'] / 60:.1f} "
        "min); a 12 x 6 x 6 prism would take a fifth of that but its f_c misses the 16 x 8 x 8 "
        "prism's by the table above."])
    replace_titled_section(DOC, TITLE, body)
    print("\n".join(table))


if __name__ == "__main__":
    main()
