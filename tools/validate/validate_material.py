#!/usr/bin/env python
"""The material: tdem's lattice against the concrete a scene names, before and after calibration.

    nice -n 10 .venv/bin/python tools/validate/validate_material.py [--quick]

For each concrete (Mivelaz: E 32 GPa, nu 0.2, f_t 2.6 MPa, f_c 39 MPa; C30/37: 33 GPa, 0.2,
2.9 MPa, 38 MPa) and dimension, the strength tests (tdem.material.run_strength, frictionless
platens along x) with the paper's printed parameters ("before") and with the calibrated
[concrete] tables of scenes/concrete/ ("after", written by `tdem calibrate ... -o`), on seeds
not used to fit (4-6) of the calibration prism and on one other box. Then G_F against the cell
size h beside fib Model Code 2010's G_F = 73 f_cm^0.18. Writes the section between
``<!-- material:begin -->`` and ``<!-- material:end -->`` of docs/validation.md from
tools/templates/material.md. Per-test results are cached in out/validate_material/results.json.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

from tdem.calibrate import STRENGTH_DROP as DROP  # noqa: E402
from tdem.material import CALIBRATED_CELL as CELL, HELD_OUT_SEEDS as HELD_OUT, PAPER_CONCRETE  # noqa: E402
from tdem.studies.report import JsonCache as Cache, render, replace_section  # noqa: E402
TOOL = "nice -n 10 .venv/bin/python tools/validate/validate_material.py"
TARGETS = {"mivelaz": (32e9, 0.2, 2.6e6, 39e6), "c30": (33e9, 0.2, 2.9e6, 38e6)}
PRISM = {2: (40, 20), 3: (16, 8, 8)}          # the calibration prism (tdem.calibrate._Prism)
OTHER = {2: (50, 20), 3: (20, 8, 8)}          # a held-out box
GF_CELLS = (0.01, 0.033, 0.083)


def concrete_of(name: str, dim: int, quick: bool = False):
    """The paper's printed parameters, or a calibrated table of scenes/concrete/."""
    from tdem.scene import Concrete, load_concrete
    if name == "paper":
        return Concrete(**PAPER_CONCRETE[dim])
    return load_concrete(ROOT / "scenes" / "concrete" / f"{name}_{dim}d.toml")


def strength(concrete, dim: int, cells, h: float, seed: int, mode: str) -> dict:
    from tdem.calibrate import prism_sample
    from tdem.material import run_strength
    from tdem.model import build_model
    solid, lat = prism_sample(dim, tuple(cells), h, seed)
    t = time.perf_counter()
    r = run_strength(build_model(lat, concrete), solid, 0, mode, "frictionless", 20000, DROP[mode])
    return {k: r[k] for k in ("peak_stress", "E", "nu", "fracture_energy", "events", "stop_reason")} | \
        {"seconds": time.perf_counter() - t}


def measure(cache: Cache, name: str, dim: int, quick: bool) -> dict:
    """Mean and sd of E, nu, f_t, f_c over the held-out seeds, and the other box (one seed)."""
    c = concrete_of(name, dim, quick)
    seeds = HELD_OUT[:1] if quick else HELD_OUT
    out = {}
    for label, cells, ss in (("prism", PRISM[dim], seeds), ("other", OTHER[dim], seeds[:1])):
        tests = {mode: [cache.get(f"{name}|{dim}|{cells}|{s}|{mode}",
                                  lambda s=s, mode=mode: strength(c, dim, cells, CELL[dim], s, mode))
                        for s in ss] for mode in ("tension", "compression")}
        t, k = tests["tension"], tests["compression"]
        out[label] = {"E": [x["E"] for x in t], "nu": [x["nu"] for x in t],
                      "f_t": [x["peak_stress"] for x in t], "f_c": [x["peak_stress"] for x in k],
                      "G_F": [x["fracture_energy"] for x in t]}
    return out


def fmt(values, scale: float, digits: int, target: float | None = None) -> str:
    v = np.asarray(values) / scale
    text = f"{v.mean():.{digits}f}" + (f" ± {v.std(ddof=1):.{digits}f}" if len(v) > 1 else "")
    if target is not None:
        text += f" ({(v.mean() * scale / target - 1) * 100:+.1f} %)"
    return text


def gf_tests(cache: Cache, quick: bool) -> list:
    """(h, tension test) of the 3D Mivelaz calibration at each cell size of GF_CELLS."""
    c = concrete_of("mivelaz", 3, quick)
    return [(h, cache.get(f"gf|{h}", lambda h=h: strength(c, 3, PRISM[3], h, HELD_OUT[0], "tension")))
            for h in (GF_CELLS[:2] if quick else GF_CELLS)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one seed, 2D only, no document")
    args = ap.parse_args()
    from tdem.backend import init_taichi
    init_taichi("cpu")
    cache = Cache(ROOT / "out" / "validate_material" / ("quick.json" if args.quick else "results.json"))
    dims = (2,) if args.quick else (2, 3)
    results = {}
    for dim in dims:
        for name in TARGETS:
            results[(name, dim)] = {"before": measure(cache, "paper", dim, args.quick),
                                    "after": measure(cache, name, dim, args.quick)}
    fc = TARGETS["mivelaz"][3]
    text = render(ROOT / "tools" / "templates" / "material.md", tool=TOOL, results=results, TARGETS=TARGETS,
                  gf=gf_tests(cache, args.quick) if not args.quick else [], fc=fc, fmt=fmt)
    if args.quick:
        print(text)
        return 0
    replace_section(ROOT / "docs" / "validation.md", text, "material")
    print("wrote docs/validation.md (material section)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
