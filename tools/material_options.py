#!/usr/bin/env python
"""The material options beyond the paper: what contact on closed cracks adds to f_c and what it
costs, and what saw-tooth softening does to G_F against the cell size.

    nice -n 10 .venv/bin/python tools/material_options.py [--quick]

Contact: strength tests (tdem.material.run_strength, frictionless platens along x) of the
paper's printed parameters and of the calibrated tables of scenes/concrete/, contact off and on,
on seeds not used to fit (2D 40 x 20 cells of 10 mm, seeds 4-6; 3D 16 x 8 x 8 cells of 33 mm,
seed 4); the two runs of a test follow each other, so their times per event share the machine's
state. Saw-tooth: tension tests of the calibrated Mivelaz concrete run to separation, brittle and
with G_F = 141 J/m^2 (MC2010 for f_cm = 39 MPa), on the same cells at three cell sizes. Writes the
section ``material-options`` of docs/validation.md from tools/templates/material_options.md;
results are cached in out/material_options/.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
from validate_material import CELL, DROP, HELD_OUT, PRISM, Cache, concrete_of  # noqa: E402

TOOL = "nice -n 10 .venv/bin/python tools/material_options.py"
CONCRETES = ("paper", "mivelaz", "c30")
MODES = (("tension", "none"), ("compression", "none"), ("compression", "axial"))
G_F, GF_CELLS = 141.0, {2: (0.005, 0.01, 0.02), 3: (0.033, 0.083)}


def strength(concrete, dim: int, h: float, seed: int, mode: str, contact: str = "none",
             drop: float | None = None) -> dict:
    from tdem.calibrate import prism_sample
    from tdem.material import run_strength
    from tdem.model import build_model
    solid, lat = prism_sample(dim, PRISM[dim], h, seed)
    model = build_model(lat, concrete)
    r = run_strength(model, solid, 0, mode, "frictionless", 200000, drop or DROP[mode], contact=contact)
    t = r["timers"]
    return {"peak_stress": r["peak_stress"], "fracture_energy": r["fracture_energy"],
            "events": r["events"], "stop_reason": r["stop_reason"], "seconds": r["seconds"],
            "floor": t.get("downdate", 0.0) + t.get("solve", 0.0), "teeth": model.teeth}


def contact_row(cache: Cache, name: str, dim: int, quick: bool) -> dict:
    c = concrete_of(name, dim, quick)
    seeds = HELD_OUT[:1] if quick or dim == 3 else HELD_OUT
    runs = {m: [cache.get(f"contact|{name}|{dim}|{s}|{m[0]}|{m[1]}",
                          lambda s=s, m=m: strength(c, dim, CELL[dim], s, *m)) for s in seeds] for m in MODES}
    mean = {m: float(np.mean([r["peak_stress"] for r in rs])) / 1e6 for m, rs in runs.items()}
    per_event = {m: sum(r["seconds"] for r in rs) / sum(r["events"] for r in rs) for m, rs in runs.items()}
    off, on = MODES[1], MODES[2]
    floor = sum(r["floor"] for r in runs[off]) / sum(r["events"] for r in runs[off])
    return {"name": name, "dim": dim, "seeds": len(seeds), "ft": mean[MODES[0]], "fc_off": mean[off],
            "fc_on": mean[on], "events_off": np.mean([r["events"] for r in runs[off]]),
            "events_on": np.mean([r["events"] for r in runs[on]]),
            "time_ratio": per_event[on] / per_event[off], "cost": (per_event[on] - per_event[off]) / floor,
            "gain_ratio": mean[on] / mean[off]}


def tooth_row(cache: Cache, dim: int, h: float) -> dict:
    c = concrete_of("mivelaz", dim, False)
    runs = {gf: cache.get(f"teeth|{dim}|{h}|{gf}", lambda gf=gf: strength(
        replace(c, G_F=gf), dim, h, HELD_OUT[0], "tension", drop=0.02)) for gf in (None, G_F)}
    return {"dim": dim, "h": h, "brittle": runs[None], "teeth": runs[G_F]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2D, one seed, no document")
    args = ap.parse_args()
    from tdem.backend import init_taichi
    from tdem.report import machine, machine_line, render, replace_section
    init_taichi("cpu")
    info = machine(ROOT)
    cache = Cache(ROOT / "out/material_options" / ("quick.json" if args.quick else "results.json"))
    dims = (2,) if args.quick else (2, 3)
    contact = [contact_row(cache, n, d, args.quick) for d in dims for n in CONCRETES]
    teeth = [tooth_row(cache, d, h) for d in dims for h in (GF_CELLS[d][:2] if args.quick else GF_CELLS[d])]
    text = render(ROOT / "tools/templates/material_options.md", contact=contact, teeth=teeth, tool=TOOL,
                  machine=machine_line(info), G_F=G_F)
    print(text)
    if not args.quick:
        replace_section(ROOT / "docs/validation.md", text, "material-options")


if __name__ == "__main__":
    main()
