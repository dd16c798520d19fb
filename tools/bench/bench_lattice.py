#!/usr/bin/env python
"""Benchmark of the 3D lattice build: tdem.lattice.tessellate against scipy's Delaunay.

Writes the "## Lattice" section of docs/performance.md (only that section is replaced).

    .venv/bin/python tools/bench/bench_lattice.py            # 20^3 and 47^3 (~104,000 particles)
    .venv/bin/python tools/bench/bench_lattice.py --quick    # smoke run (8^3, 12^3) into out/bench/

Per size, repeated (median of --reps), interleaved so that machine noise hits every variant
alike: tessellate (mirroring, Qhull Voronoi, facet geometry, beams, volumes);
scipy.spatial.Delaunay on the points tessellate gives Qhull (nuclei + mirror images) and on the
nuclei alone; a phase split of tessellate. At the largest size a cProfile of tessellate.
"""
from __future__ import annotations

import argparse
import cProfile
import gc
import io
import json
import pstats
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

from tdem import lattice as L  # noqa: E402
from tdem.studies import report  # noqa: E402
from tdem.geometry import Solid  # noqa: E402

T = time.perf_counter


def case(n: int, seed: int = 1):
    """Nuclei of the unit cube with n^3 cells (randomness 1), the solid, the cell size."""
    solid = Solid(3, np.zeros(3), np.ones(3))
    points, _ = L.seed_nuclei(solid.lo, solid.size, (n, n, n), 1.0, np.random.default_rng(seed))
    return points, solid, solid.size / n


def _timed(ph: dict, key: str, fn, *args):
    t = T()
    out = fn(*args)
    ph[key] = T() - t
    return out


def timed_tessellate(points, solid, h) -> tuple[object, dict]:
    """tessellate(points, solid, h) stage by stage (the stages it is made of), each timed; the
    ridge flattening that _facet_geometry starts with is re-timed on the same Voronoi object."""
    ph = {}
    allp = _timed(ph, "mirror", L.qhull_points, points, solid, h)
    vor = _timed(ph, "voronoi", L.voronoi, allp)
    t = T()
    inner, border, ridges = L.used_ridges(vor, len(points))
    geo = _timed(ph, "facet", L._facet_geometry, vor, ridges, 3)
    lat = L.lattice_of(points, vor, geo, inner, border, h)
    ph["total"] = ph["mirror"] + ph["voronoi"] + T() - t
    ph["rest"] = ph["total"] - ph["mirror"] - ph["voronoi"] - ph["facet"]
    _, counts, _ = _timed(ph, "flatten", L._ridge_vertices, vor, ridges)
    ph.update(ridges_total=len(vor.ridge_points), ridges_used=len(ridges),
              polygon_vertices=int(counts.sum()), voronoi_vertices=len(vor.vertices))
    return lat, ph


def measure(n: int, reps: int, log) -> dict:
    from scipy.spatial import Delaunay
    points, solid, h = case(n)
    allp = L.qhull_points(points, solid, h)
    # the same points with the images moved by 1e-9 h: no exactly cospherical mirror sets
    jitter = allp.copy()
    jitter[len(points):] += 1e-9 * float(np.min(h)) * \
        np.random.default_rng(7).standard_normal((len(allp) - len(points), 3))
    res = {"cells": n, "particles": len(points), "qhull_points": len(allp),
           "tessellate": [], "delaunay_all": [], "delaunay_nuclei": [], "phases": [],
           "delaunay_jitter": []}

    def run_current():
        lat, ph = timed_tessellate(points, solid, h)
        res["tessellate"].append(ph["total"])
        res["phases"].append(ph)
        res["beams"] = lat.beam_count

    def run_delaunay_all():
        t = T()
        Delaunay(allp)
        res["delaunay_all"].append(T() - t)

    def run_delaunay_nuclei():
        t = T()
        Delaunay(points)
        res["delaunay_nuclei"].append(T() - t)

    def run_delaunay_jitter():
        t = T()
        Delaunay(jitter)
        res["delaunay_jitter"].append(T() - t)

    variants = [run_current, run_delaunay_all, run_delaunay_nuclei, run_delaunay_jitter]
    for r in range(reps):
        for k in range(len(variants)):       # rotate the order between repetitions
            gc.collect()
            variants[(k + r) % len(variants)]()
        log(f"  {n}^3 rep {r + 1}/{reps}: tessellate {res['tessellate'][-1]:.2f} s, "
            f"Delaunay(nuclei+images) {res['delaunay_all'][-1]:.2f} s, "
            f"Delaunay(nuclei) {res['delaunay_nuclei'][-1]:.2f} s")
    med = {k: float(np.median(res[k])) for k in ("tessellate", "delaunay_all",
                                                 "delaunay_nuclei", "delaunay_jitter")}
    res["median"] = med
    # stages of the repetition whose total is the median (so that they add up)
    for key, src in (("phase_median", "phases"),):
        totals = [p["total"] for p in res[src]]
        res[key] = res[src][int(np.argsort(totals)[len(totals) // 2])]
    res["ratio_all"] = med["tessellate"] / med["delaunay_all"]
    res["ratio_nuclei"] = med["tessellate"] / med["delaunay_nuclei"]
    vor = float(np.median([p["voronoi"] for p in res["phases"]]))
    res["voronoi_median"] = vor
    res["voronoi_ratio_all"] = vor / med["delaunay_all"]
    res["voronoi_ratio_nuclei"] = vor / med["delaunay_nuclei"]
    return res


def profile(n: int, top: int) -> tuple[str, float, list]:
    points, solid, h = case(n)
    prof = cProfile.Profile()
    t = T()
    prof.enable()
    L.tessellate(points, solid, h)
    prof.disable()
    wall = T() - t
    st = pstats.Stats(prof, stream=io.StringIO())
    rows = []
    for (file, line, func), (cc, nc, tt, ct, _) in st.stats.items():
        where = f"{Path(file).name}:{line}({func})" if line else func
        rows.append((tt, ct, nc, where))
    rows.sort(reverse=True)
    return wall, rows[:top]


def spread(xs) -> str:
    return f"{np.median(xs):.2f} [{min(xs):.2f} - {max(xs):.2f}]"


def text(results, prof, info, args, wall) -> str:
    """The "Lattice" section of docs/performance.md."""
    return report.render(ROOT / "tools/templates/lattice.md", results=results, big=results[-1], prof=prof,
                         machine=report.machine_line(info), reps=args.reps, wall=wall,
                         date=time.strftime("%Y-%m-%d %H:%M"), qhull=L.QHULL_OPTIONS, spread=spread,
                         command=".venv/bin/python tools/bench/bench_lattice.py" + (" --quick" if args.quick else ""))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="8^3 and 12^3, into out/bench/")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--doc", type=Path)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    from tdem.backend import init_taichi
    init_taichi("cpu")
    sizes = [8, 12] if args.quick else [20, 47]
    doc = args.doc or (ROOT / ("out/bench/performance_quick.md" if args.quick else "docs/performance.md"))
    js = args.json or ROOT / ("out/bench/bench_lattice_quick.json" if args.quick
                              else "out/bench/bench_lattice.json")
    t0 = T()
    info = report.machine()

    def log(msg):
        print(f"[{T() - t0:6.0f} s] {msg}", flush=True)

    log(report.machine_line(info))
    results = [measure(n, args.reps, log) for n in sizes]
    for r in results:
        log(f"{r['cells']}^3: tessellate/Delaunay(all) {r['ratio_all']:.2f}, "
            f"/Delaunay(nuclei) {r['ratio_nuclei']:.2f}")
    prof = profile(sizes[-1], 12)
    wall = T() - t0
    body = text(results, prof, info, args, wall)
    report.replace_titled_section(doc, "Lattice", body)
    js.parent.mkdir(parents=True, exist_ok=True)
    js.write_text(json.dumps({"machine": info, "results": results,
                              "profile": {"wall": prof[0], "top": prof[1]}, "wall": wall},
                             indent=1, default=float))
    log(f"wrote {doc}, {js}")
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
