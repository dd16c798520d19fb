#!/usr/bin/env python
"""Fracture energy identified: `tdem calibrate --GF` against the target it was given, on seeds the
fit did not use.

    nice -n 10 .venv/bin/python tools/validate/fracture_energy.py [--dim 2] [--seeds 3]

The C30/37 targets of scenes/concrete/c30_2d.toml (E 33 GPa, nu 0.2, f_t 2.9 MPa, f_c 38 MPa) at
the calibration cell size (tdem.material.CALIBRATED_CELL), with the fracture energy fib Model
Code 2010 gives for f_cm = 38 MPa (tdem.references.mc2010_fracture_energy) as --GF. The fit
(tdem.calibrate.calibrate_strength with gf, seeds 1..N on the default prism) is then tested on
the held-out seeds (tdem.material.HELD_OUT_SEEDS; with --seeds N above 3, N + 1 to N + 3) of the same prism: tension to separation (the
energy dissipated), compression to 80 % of the peak; beside it the brittle table fitted without
--GF (scenes/concrete/c30_2d.toml) on the same seeds, for the cost (events, s / event). Writes the
section "Fracture energy identified" of docs/validation.md; results cached in
out/validate_fracture_energy/results.json.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from tdem.backend import init_taichi
from tdem.calibrate import (GF_DROP, GF_EVENTS_FACTOR, STRENGTH_CELLS, STRENGTH_DROP, STRENGTH_EVENTS,
                            calibrate_strength, prism_sample)
from tdem.material import CALIBRATED_CELL, HELD_OUT_SEEDS, run_strength
from tdem.model import build_model
from tdem.references import mc2010_fracture_energy
from tdem.scene import Concrete, load_concrete
from tdem.studies.report import JsonCache, replace_titled_section

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "validation.md"
TITLE = "Fracture energy identified"
TOOL = "nice -n 10 .venv/bin/python tools/validate/fracture_energy.py"
TARGET = dict(E=33e9, nu=0.2, ft=2.9e6, fc=38e6)
KEYS = ("E_b", "alpha", "eps_cr", "theta_cr", "nu_b", "G_F")


def fit(dim: int, seeds: int, gf: float) -> dict:
    t = time.perf_counter()
    r = calibrate_strength(dim, TARGET["E"], TARGET["nu"], TARGET["ft"], TARGET["fc"],
                           CALIBRATED_CELL[dim], None, seeds, print, gf)
    return r | {"seconds": time.perf_counter() - t}


def held_seeds(count: int) -> tuple[int, ...]:
    """The three seeds a fit on seeds 1..count did not use."""
    return tuple(range(count + 1, count + 4)) if count > 3 else HELD_OUT_SEEDS


def held_out(dim: int, table: dict, seeds=HELD_OUT_SEEDS) -> dict:
    c = Concrete(**{k: table.get(k) for k in KEYS})
    n = STRENGTH_CELLS[dim]
    events = STRENGTH_EVENTS[dim] * GF_EVENTS_FACTOR
    rows = []
    for seed in seeds:
        solid, lat = prism_sample(dim, (2 * n,) + (n,) * (dim - 1), CALIBRATED_CELL[dim], seed)
        m = build_model(lat, c)
        t = run_strength(m, solid, 0, "tension", "frictionless", events, GF_DROP)
        k = run_strength(m, solid, 0, "compression", "frictionless", events, STRENGTH_DROP["compression"])
        rows.append({"f_t": t["peak_stress"], "f_c": k["peak_stress"], "W": t["fracture_energy"],
                     "events_t": t["events"], "events_c": k["events"],
                     "s_event": (t["seconds"] + k["seconds"]) / max(t["events"] + k["events"], 1)})
    return {key: [float(np.mean([r[key] for r in rows])), float(np.std([r[key] for r in rows], ddof=1))]
            for key in rows[0]} | {"W_seeds": [r["W"] for r in rows]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dim", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    init_taichi("cpu")
    dim = args.dim
    gf = mc2010_fracture_energy(TARGET["fc"])
    cache = JsonCache(ROOT / "out" / "validate_fracture_energy" / "results.json")
    cache.get(f"fit-{dim}-{args.seeds}", lambda: fit(dim, args.seeds, gf))
    brittle = load_concrete(ROOT / "scenes" / "concrete" / f"c30_{dim}d.toml")
    fits = sorted(int(k.rsplit("-", 1)[1]) for k in cache.data if k.startswith(f"fit-{dim}-"))
    n = STRENGTH_CELLS[dim]
    table = ["| table | fit seeds | held-out seeds | G_F dissipated (J/m^2) | / target | per seed | "
             "f_t (MPa) | f_c (MPa) | events tension + compression | s / event |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    notes = []
    for count in fits:
        fitted = cache.data[f"fit-{dim}-{count}"]
        held = held_seeds(count)
        rows = {"--GF": cache.get(f"held-{dim}-{count}", lambda: held_out(dim, fitted, held)),
                "brittle": cache.get(f"held-brittle-{dim}-{held[0]}", lambda: held_out(
                    dim, {k: getattr(brittle, k) for k in KEYS}, held))}
        for name, h in rows.items():
            table.append(f"| {name} | {'1-%d' % count if name == '--GF' else '-'} | "
                         f"{', '.join(map(str, held))} | {h['W'][0]:.1f} +- {h['W'][1]:.1f} | "
                         f"{h['W'][0] / gf:.2f} | {', '.join(f'{w:.0f}' for w in h['W_seeds'])} | "
                         f"{h['f_t'][0] / 1e6:.2f} +- {h['f_t'][1] / 1e6:.2f} | {h['f_c'][0] / 1e6:.2f} +- "
                         f"{h['f_c'][1] / 1e6:.2f} | {h['events_t'][0]:.0f} + {h['events_c'][0]:.0f} | "
                         f"{h['s_event'][0] * 1e3:.2f} ms |")
        notes.append(f"Fit on seeds 1-{count} ({fitted['seconds']:.0f} s): G_F = {fitted['G_F']:.4g} "
                     f"J/m^2 per facet, eps_cr = {fitted['eps_cr']:.4g}, theta_cr = "
                     f"{fitted['theta_cr']:.4g}; on its own seeds it dissipated "
                     f"{fitted['fracture_energy']['mean']:.1f} +- {fitted['fracture_energy']['sd']:.1f} "
                     f"J/m^2 with f_c {fitted['f_c']['mean'] / 1e6:.1f} MPa. "
                     + (" ".join(fitted.get("warnings", [])) or "It met f_c / f_t with the saw-tooth."))
    body = "\n".join([
        f"Regenerate: `{TOOL} --dim {dim} --seeds N` for N = {', '.join(map(str, fits))} (each "
        "adds its fit to the cached others). The C30/37 targets (E 33 GPa, nu "
        f"0.2, f_t 2.9 MPa, f_c 38 MPa) and MC2010's G_F = 73 f_cm^0.18 = {gf:.1f} J/m^2 for "
        f"f_cm = 38 MPa, {dim}D, {CALIBRATED_CELL[dim] * 1e3:g} mm cells, the {2 * n} x "
        f"{n}{' x %d' % n if dim == 3 else ''} prism; each fit tested on three seeds it did not "
        f"use (mean +- sd); `brittle` is scenes/concrete/c30_{dim}d.toml (no --GF) on the same "
        "seeds, its tension also run to separation. s / event: the event loop's wall time over "
        "its events (AMD EPYC, 2 cores shared).",
        "", *table, "", *notes])
    replace_titled_section(DOC, TITLE, body)
    print("\n".join(table))


if __name__ == "__main__":
    main()
