#!/usr/bin/env python
"""Platens with friction: a 150 mm cube in compression against the uniaxial prism.

    nice -n 10 .venv/bin/python tools/validate/platens.py [--dims 2 3] [--seeds 4 5 6]
        [--failure strain traction] [--concrete c30|mivelaz|c50]

The concrete is scenes/concrete/c30_{2d,3d}.toml (the paper's criterion) and
c30_{2d,3d}_traction.toml (the facet-traction criterion), calibrated at the cells of
tdem.material.CALIBRATED_CELL. On the seeds the fit did not use (tdem.material.HELD_OUT_SEEDS),
the calibration prism (2n x n [x n] cells, frictionless platens, compression to 80 % of the
peak on the envelope: the test that fixed f_c) and a 150 mm cube (cells of about the calibration
size) between frictionless platens, platens with friction 0.1 and 0.2, and fixed platens. The
reference: EC2 Table 3.1 gives the cube strength about 1.2-1.25 times the cylinder's for normal
concrete (tdem.references.CUBE_TO_CYLINDER), the uniaxial prism standing for the cylinder.
Writes the section "Platens with friction: the cube against the prism" of docs/validation.md;
results cached in out/validate_platens/results.json. ``--concrete`` names another concrete's
tables, scenes/concrete/{name}_{2d,3d}[_traction].toml, each with its own section (the criteria
whose tables exist by default).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from tdem.backend import init_taichi
from tdem.calibrate import STRENGTH_DROP, prism_sample
from tdem.material import CALIBRATED_CELL, HELD_OUT_SEEDS, run_strength
from tdem.model import build_model
from tdem.prediction import IllConditioned
from tdem.references import CUBE_TO_CYLINDER, kupfer_biaxial
from tdem.scene import load_concrete
from tdem.studies.report import JsonCache, replace_titled_section, table_tag

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "validation.md"
TITLE = "Platens with friction: the cube against the prism"
TOOL = "nice -n 10 .venv/bin/python tools/validate/platens.py"
PRISM = {2: (40, 20), 3: (16, 8, 8)}           # the calibration prism
CUBE = 0.15                                     # m
CUBE_CELLS = {2: 15, 3: 5}                      # 10 mm and 30 mm cells
CASES = (("frictionless", None), ("friction", 0.1), ("friction", 0.2), ("fixed", None))
CONCRETES = {"c30": "C30", "mivelaz": "Mivelaz", "c50": "C50/60"}   # name -> label


def table(dim: int, failure: str, name: str = "c30") -> Path:
    return ROOT / "scenes" / "concrete" / (f"{name}_{dim}d.toml" if failure == "strain"
                                           else f"{name}_{dim}d_traction.toml")


def strength(dim: int, seed: int, cells, h: float, platens: str, mu, failure: str = "strain",
             name: str = "c30") -> dict:
    concrete = load_concrete(table(dim, failure, name))
    solid, lat = prism_sample(dim, tuple(cells), h, seed)
    t = time.perf_counter()
    try:
        r = run_strength(build_model(lat, concrete), solid, 0, "compression", platens, 8000,
                         STRENGTH_DROP["compression"], friction=mu)
    except IllConditioned as exc:       # the run is kept as failed, with the solver's message
        return {"failed": str(exc), "seconds": time.perf_counter() - t}
    return {"peak": r["peak_stress"], "events": r["events"], "seconds": time.perf_counter() - t,
            "loop": r["seconds"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dims", type=int, nargs="+", default=[2, 3])
    ap.add_argument("--seeds", type=int, nargs="+", default=list(HELD_OUT_SEEDS))
    ap.add_argument("--failure", nargs="+", choices=("strain", "traction"),
                    help="the criteria (default: those whose tables the concrete has)")
    ap.add_argument("--concrete", choices=tuple(CONCRETES), default="c30")
    args = ap.parse_args()
    conc = args.concrete
    have = [f for f in ("strain", "traction") if all(table(d, f, conc).is_file() for d in args.dims)]
    args.failure = args.failure or have
    for failure in args.failure:
        if failure not in have:
            ap.error(f"--failure {failure}: the {CONCRETES[conc]} concrete has no such tables")
    init_taichi("cpu")
    cache = JsonCache(ROOT / "out" / "validate_platens" / "results.json")
    rows, failed = [], []
    for failure in args.failure:
        for dim in args.dims:
            h = CALIBRATED_CELL[dim]
            n = CUBE_CELLS[dim]
            # the C30 strain runs keep their first keys; the others are keyed by their table
            tag = ("" if failure == "strain" and conc == "c30"
                   else f"-{failure}-{table_tag(table(dim, failure, conc))}")
            prism = {s: cache.get(f"{dim}{tag}-prism-{s}", lambda: strength(
                dim, s, PRISM[dim], h, "frictionless", None, failure, conc)) for s in args.seeds}
            for platens, mu in CASES:
                res = {s: cache.get(f"{dim}{tag}-cube-{platens}-{mu}-{s}", lambda: strength(
                    dim, s, (n,) * dim, CUBE / n, platens, mu, failure, conc)) for s in args.seeds}
                case = platens if mu is None else f"friction {mu:g}"
                done = [s for s in args.seeds if "failed" not in res[s] and "failed" not in prism[s]]
                failed += [f"{failure}, {dim}D, {case}, seed {s}: {(res[s] | prism[s])['failed']}"
                           for s in args.seeds if s not in done]
                ratio = np.array([res[s]["peak"] / prism[s]["peak"] for s in done])
                events = np.mean([res[s]["events"] for s in done])
                per_event = np.mean([res[s]["loop"] / max(res[s]["events"], 1) for s in done])
                rows.append((failure, dim, case, np.mean([res[s]["peak"] for s in done]) / 1e6,
                             ratio.mean(), ratio.std(ddof=1) if len(ratio) > 1 else float("nan"),
                             events, per_event,
                             ", ".join(f"{res[s]['peak'] / prism[s]['peak']:.3f}" if s in done else "failed"
                                       for s in args.seeds)))
            ok = [p for p in prism.values() if "failed" not in p]
            rows.append((failure, dim, "prism (frictionless)", np.mean([p["peak"] for p in ok]) / 1e6,
                         1.0, 0.0, np.mean([p["events"] for p in ok]),
                         np.mean([p["loop"] / max(p["events"], 1) for p in ok]), ""))
    lo, hi = CUBE_TO_CYLINDER
    lines = ["| criterion | dim | platens | cube strength (MPa) | cube / prism (mean) | sd | per seed | "
             "events | s / event |", "|---|---|---|---|---|---|---|---|---|"]
    for failure, dim, name, mpa, ratio, sd, events, per, each in rows:
        sd_txt = f"{sd:.3f}" if np.isfinite(sd) else "- (one seed)"
        lines.append(f"| {failure} | {dim}D | {name} | {mpa:.1f} | {ratio:.3f} | {sd_txt} | {each} | "
                     f"{events:.0f} | {per * 1e3:.2f} ms |")
    verdict = []
    for failure in args.failure:
        for dim in args.dims:
            got = [r for r in rows if r[0] == failure and r[1] == dim and r[2].startswith("friction ")]
            inside = [f"{r[2]}: {r[4]:.3f} ({'inside' if 1.1 <= r[4] <= 1.35 else 'outside'})" for r in got]
            verdict.append(f"- {failure}, {dim}D: " + "; ".join(inside) + ".")
    plane = []
    if 2 in args.dims:
        # what plane stress allows: Kupfer's envelope at the most confinement Coulomb platens give
        est = {mu: kupfer_biaxial(mu) for _, mu in CASES if mu is not None}
        share = {}
        for failure in args.failure:
            got = {r[2]: r[4] for r in rows if r[0] == failure and r[1] == 2}
            share[failure] = [(got[f"friction {mu:g}"] / got["frictionless"] - 1) / (e - 1)
                              for mu, e in est.items()]
            plane.append(f"{failure}: " + "; ".join(
                f"friction {mu:g}: {got[f'friction {mu:g}'] / got['frictionless']:.3f} against "
                f"Kupfer {e:.3f} (over the prism: {got[f'friction {mu:g}']:.3f} against "
                f"{got['frictionless'] * e:.3f})" for mu, e in est.items())
                + f"; fixed: {got['fixed'] / got['frictionless']:.3f}")
        plane = ["", "A 2D lattice is a plate in plane stress: its cube has no third direction to "
                 "confine, so its gain is governed by the biaxial envelope. Friction mu on the two "
                 "platens balances the lateral force across the cube's mid-line, so the lateral "
                 "compression there averages at most mu times the axial; Kupfer and Gerstle's "
                 "envelope (1973; tdem.references.kupfer_biaxial: (1 + 3.65 a) / (1 + a)^2 at a lateral "
                 "stress a times the axial) at a = mu estimates what such a cube gains over the "
                 "same cube unconfined (an estimate, not a bound: the confinement is not uniform, "
                 "larger at the platens, smaller at mid-height). The 2D cube with friction over the "
                 "frictionless cube, against it (and over the prism, against the estimate times the "
                 "frictionless cube's ratio): " + "; ".join(plane) + ". Of the gain the envelope "
                 "gives at a = mu, the 2D cube takes " + "; ".join(
                     f"{' and '.join(f'{100 * x:.0f} %' for x in v)} ({f}, friction "
                     f"{', '.join(f'{mu:g}' for mu in est)})" for f, v in share.items())
                 + ". The band [1.1, 1.35] is a 3D cube's, confined on four faces."]
    flags = ("" if conc == "c30" else
             f" --concrete {conc}" + ("" if args.failure == have else " --failure " + " ".join(args.failure)))
    strain = (f"scenes/concrete/{conc}_2d.toml and {conc}_3d.toml (the paper's criterion, "
              "`failure = \"strain\"`) and of " if "strain" in args.failure else "")
    trac = (f"{conc}_2d_traction.toml and {conc}_3d_traction.toml (the facet-traction criterion, "
            "its cap fitted to MC2010's equibiaxial strength)")
    concrete = (f"The concrete of {strain}" + (trac if strain else "scenes/concrete/" + trac)
                + ("" if conc == "c30" else f", the {CONCRETES[conc]} concrete"))
    body = "\n".join([
        f"Regenerate: `{TOOL}{flags}`. {concrete}, seeds {', '.join(map(str, args.seeds))} "
        "(not used by the fits). The cube is 150 mm "
        f"({', '.join(f'{CUBE_CELLS[d]}^{d} cells in {d}D' for d in args.dims)}); the prism is the "
        "calibration prism (2n x n [x n] cells at the calibration cell size, frictionless platens); "
        "each ratio is the cube's peak stress over the prism's of the same seed. EC2 Table 3.1 "
        f"puts a normal concrete's cube strength (C20/25 to C50/60) at {lo:.2f}-{hi:.2f} times its cylinder "
        "strength; the target band of a platen with friction 0.1-0.2 is [1.1, 1.35]. s / event: "
        "the event loop's wall time over its events (AMD EPYC, 2 cores shared).",
        "", *lines, "",
        *([f"Runs that failed (left out of the means): {'; '.join(failed)}.", ""] if failed else []),
        "Against the band [1.1, 1.35], the platens with friction:", "", *verdict, *plane,
        *(["", "Under the paper's criterion (beam stretch and rotation, no shear-compression branch) a "
        "confined lattice stays far stronger than concrete, whatever restrains the faces. Under "
        "the facet-traction criterion the cohesive-frictional branch gains strength with the "
        "confinement the platens' friction gives, up to the compressive cap: the cube gains "
        "over the prism, and the fixed platens' full restraint adds little more than friction "
        "0.2."] if conc == "c30" else [])])
    replace_titled_section(DOC, TITLE if conc == "c30" else f"{TITLE}, {CONCRETES[conc]} concrete", body)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
