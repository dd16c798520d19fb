#!/usr/bin/env python
"""The friction platens' settle on the platens' lateral dofs against the full rounds, side by side.

    nice -n 10 .venv/bin/python tools/bench/bench_platens.py [--seeds 4 5 6] [--mu 0.1]

The 150 mm cube of tools/validate/platens.py (2D 15^2 cells of 10 mm, 3D 5^3 cells of 30 mm)
in compression between platens with friction mu, for the C30 tables of scenes/concrete/ under
both criteria (c30_{2,3}d.toml, c30_{2,3}d_traction.toml), each seed run to the calibration's
force drop twice, alternately: with the condensed settle (tdem.platens.FrictionPredictor, as
shipped) and with every round a full solve (tdem.platens.CONDENSED_ROWS = 0: the
settle without the condensed system). Per run: events, stop, peak force, the process's CPU time
(time.process_time: every thread), the full solves of the friction fixed point
(FrictionPredictor._solve_once calls), refactorizations and set changes; per pair, the peaks'
relative difference and the largest difference of the two curves' forces over their common
events, relative to the peak. Writes the "platens-settle" section of docs/performance.md
(tools/templates/bench_platens.md).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from tdem.studies.report import machine, machine_line, render, replace_section

ROOT = Path(__file__).resolve().parents[2]

CUBE, CELLS = 0.15, {2: 15, 3: 5}


def one_run(dim: int, failure: str, seed: int, mu: float, condensed: bool) -> dict:
    from tdem import platens
    from tdem.calibrate import STRENGTH_DROP, prism_sample
    from tdem.material import _strength_loop, uniaxial_setup
    from tdem.model import build_model
    from tdem.scene import load_concrete
    name = f"c30_{dim}d.toml" if failure == "strain" else f"c30_{dim}d_traction.toml"
    concrete = load_concrete(ROOT / "scenes" / "concrete" / name)
    n = CELLS[dim]
    solid, lat = prism_sample(dim, (n,) * dim, CUBE / n, seed)
    model = build_model(lat, concrete)
    setup = uniaxial_setup(model, solid, 0, "compression", "friction")
    keep = platens.CONDENSED_ROWS
    platens.CONDENSED_ROWS = keep if condensed else 0
    try:
        pred = platens.FrictionPredictor(model, setup.dofmap, platens="friction", friction=mu,
                                         axis=0)
        once, solves = pred._solve_once, [0]

        def counted():
            solves[0] += 1
            return once()
        pred._solve_once = counted
        t = time.process_time()
        rows, reason, _ = _strength_loop(pred, 8000, STRENGTH_DROP["compression"])
        cpu = time.process_time() - t
    finally:
        platens.CONDENSED_ROWS = keep
    return {"events": len(rows), "stop": reason, "peak": float(rows[:, 3].max()),
            "forces": rows[:, 3], "cpu": cpu, "solves": solves[0],
            "refactorizations": pred.state.refactorizations, "changes": pred.slip_changes}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[4, 5, 6])
    ap.add_argument("--mu", type=float, default=0.1)
    args = ap.parse_args()
    from tdem.backend import init_taichi
    init_taichi("cpu")
    info = machine(ROOT)
    rows = []
    for failure in ("strain", "traction"):
        for dim in (2, 3):
            for seed in args.seeds:
                pair = {}
                for condensed in ((True, False) if seed % 2 else (False, True)):   # alternate
                    pair[condensed] = one_run(dim, failure, seed, args.mu, condensed)
                a, b = pair[True], pair[False]
                k = min(a["events"], b["events"])
                diff = float(np.max(np.abs(a["forces"][:k] - b["forces"][:k]))) / b["peak"]
                rows.append({"failure": failure, "dim": dim, "seed": seed, "new": a, "old": b,
                             "peak_diff": a["peak"] / b["peak"] - 1.0, "curve_diff": diff,
                             "parted": a["events"] != b["events"] or diff > 1e-6,
                             "speedup": b["cpu"] / a["cpu"]})
                print(failure, dim, seed, {x: rows[-1][x] for x in ("peak_diff", "curve_diff", "speedup")},
                      a["events"], b["events"], f"{a['cpu']:.1f} s / {b['cpu']:.1f} s", flush=True)
    sums = {}
    for r in rows:
        s = sums.setdefault((r["failure"], r["dim"]), {"new": 0.0, "old": 0.0})
        s["new"] += r["new"]["cpu"]
        s["old"] += r["old"]["cpu"]
    per_dim = {}
    for dim in (2, 3):
        mine = [r for r in rows if r["dim"] == dim]
        new = [r["new"]["solves"] / r["new"]["events"] for r in mine]
        old = [r["old"]["solves"] / r["old"]["events"] for r in mine]
        per_dim[dim] = {"new": (min(new), max(new)), "old": (min(old), max(old)),
                        "refac_new": sum(r["new"]["refactorizations"] for r in mine),
                        "refac_old": sum(r["old"]["refactorizations"] for r in mine)}
    cmd = "nice -n 10 .venv/bin/python tools/bench/bench_platens.py" + (
        f" --seeds {' '.join(map(str, args.seeds))}" if args.seeds != [4, 5, 6] else "") + (
        f" --mu {args.mu:g}" if args.mu != 0.1 else "")
    text = render(ROOT / "tools/templates/bench_platens.md", rows=rows, sums=sums, per_dim=per_dim, mu=args.mu,
                  machine=machine_line(info), date=info["date"], cmd=cmd)
    replace_section(ROOT / "docs/performance.md", text, "platens-settle")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
