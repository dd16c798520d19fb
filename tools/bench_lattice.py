#!/usr/bin/env python
"""Benchmark of the 3D lattice build: tdem.lattice.tessellate against scipy's Delaunay.

Writes the "## Lattice" section of docs/performance.md (only that section is replaced).

    .venv/bin/python tools/bench_lattice.py            # 20^3 and 47^3 (~104,000 particles)
    .venv/bin/python tools/bench_lattice.py --quick    # smoke run (8^3, 12^3) into out/bench/

Per size, repeated (median of --reps), interleaved so that machine noise hits every variant
alike: tessellate (mirroring, Qhull Voronoi, facet geometry, beams, volumes);
scipy.spatial.Delaunay on the points tessellate gives Qhull (nuclei + mirror images) and on the
nuclei alone; a phase split of tessellate. At the largest size a cProfile of tessellate. (The
prototype of a faster _facet_geometry this tool once timed is tdem.lattice's own since issue 10.)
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

ROOT = Path(__file__).resolve().parents[1]
TOOLS = Path(__file__).resolve().parent
for _p in (ROOT, TOOLS):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

from bench_events import machine, machine_line, write_section  # noqa: E402

T = time.perf_counter
QHULL_OPTIONS = "Qbb Qc Qz"          # as tdem.lattice.tessellate passes to scipy's Voronoi




# --------------------------------------------------------------------------- measurement
def case(n: int, seed: int = 1):
    from tdem.geometry import Solid
    from tdem.lattice import seed_nuclei
    solid = Solid(3, np.zeros(3), np.ones(3))
    cells = (n, n, n)
    points, _ = seed_nuclei(solid.lo, solid.size, cells, 1.0, np.random.default_rng(seed))
    h = solid.size / np.asarray(cells)
    return points, solid, h


def qhull_points(points, solid, h):
    """The points tessellate hands to Qhull: the nuclei, then their mirror images."""
    images, _ = solid.mirror(points, reach=2.0 * float(np.max(h)) * (1 + 1e-9))
    return np.vstack([points, images])


def timed_tessellate(points, solid, h, facet_geometry=None) -> tuple[object, dict]:
    """tessellate(points, solid, h), timed as a whole and per stage in the same call.

    Solid.mirror, the module's Voronoi and _facet_geometry are wrapped by timers for the call
    (facet_geometry, if given, replaces _facet_geometry). The ridge flattening that
    _facet_geometry starts with is timed afterwards on the same Voronoi object.
    """
    import tdem.lattice as L
    from tdem.geometry import Solid
    ph = {}
    saved = (Solid.mirror, L.Voronoi, L._facet_geometry)
    inner_facet = facet_geometry or saved[2]
    keep = {}

    def mirror(self, *a, **k):
        t = T()
        out = saved[0](self, *a, **k)
        ph["mirror"] = T() - t
        return out

    def voronoi(*a, **k):
        t = T()
        out = saved[1](*a, **k)
        ph["voronoi"] = T() - t
        keep["vor"] = out
        return out

    def facet(vor, ridges, dim):
        t = T()
        out = inner_facet(vor, ridges, dim)
        ph["facet"] = T() - t
        keep["ridges"] = ridges
        return out

    Solid.mirror, L.Voronoi, L._facet_geometry = mirror, voronoi, facet
    try:
        t = T()
        lat = L.tessellate(points, solid, h)
        ph["total"] = T() - t
    finally:
        Solid.mirror, L.Voronoi, L._facet_geometry = saved
    ph["rest"] = ph["total"] - ph["mirror"] - ph["voronoi"] - ph["facet"]
    vor, ridges = keep["vor"], keep["ridges"]
    t = T()                                   # the ridge flattening of _facet_geometry
    _, counts, _ = L._ridge_vertices(vor, ridges)
    ph["flatten"] = T() - t
    ph.update(ridges_total=len(vor.ridge_points), ridges_used=len(ridges),
              polygon_vertices=int(counts.sum()), voronoi_vertices=len(vor.vertices))
    del vor, keep
    return lat, ph


def measure(n: int, reps: int, log) -> dict:
    from scipy.spatial import Delaunay
    points, solid, h = case(n)
    allp = qhull_points(points, solid, h)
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
    from tdem.lattice import tessellate
    points, solid, h = case(n)
    prof = cProfile.Profile()
    t = T()
    prof.enable()
    tessellate(points, solid, h)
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


def report(results, prof, info, args, wall) -> str:
    cmd = ".venv/bin/python tools/bench_lattice.py" + (" --quick" if args.quick else "")
    big = results[-1]
    lines = [
        f"Written by `{cmd}` ({time.strftime('%Y-%m-%d %H:%M')}, {wall / 60:.1f} min).",
        "",
        machine_line(info),
        "",
        f"3D unit cube, `randomness = 1`, seed 1, n^3 grid cells (one nucleus each). Median of "
        f"{args.reps} repetitions [min - max], in seconds, interleaved in one process. "
        "`tessellate` is `tdem.lattice.tessellate(points, solid, h)`: mirroring, Qhull Voronoi "
        f"(scipy `Voronoi`, options `{QHULL_OPTIONS}`), ridge flattening, facet geometry, beam "
        "numbering, cell volumes. `Delaunay` is `scipy.spatial.Delaunay` (default options "
        "`Qbb Qc Qz Q12 Qt`) on (a) the very points tessellate gives Qhull, the nuclei plus their "
        "mirror images, and (b) the nuclei alone. Target (issue 2, scope 3): at 100,000 "
        "particles, tessellate <= 3 x Delaunay on the same points.",
        "",
        "| cells | particles | Qhull points (nuclei + images) | beams | tessellate | Delaunay "
        "(nuclei + images) | Delaunay (nuclei) | **tessellate / Delaunay (nuclei + images)** | "
        "**tessellate / Delaunay (nuclei)** |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results:
        lines.append(
            f"| {r['cells']}^3 | {r['particles']} | {r['qhull_points']} | {r['beams']} | "
            f"{spread(r['tessellate'])} | {spread(r['delaunay_all'])} | "
            f"{spread(r['delaunay_nuclei'])} | **{r['ratio_all']:.2f}** | "
            f"**{r['ratio_nuclei']:.2f}** |")
    ok_all = big["ratio_all"] <= 3.0
    ok_nuc = big["ratio_nuclei"] <= 3.0
    lines += [
        "",
        f"At {big['particles']} particles: against Delaunay on the same Qhull input the target "
        f"is {'met' if ok_all else 'missed'} ({big['ratio_all']:.2f}x); against Delaunay on "
        f"the nuclei alone it is {'met' if ok_nuc else 'missed'} ({big['ratio_nuclei']:.2f}x"
        + ("" if ok_nuc else f", {big['ratio_nuclei'] / 3:.2f}x over the 3x budget") + ").",
        "",
        f"### Where the time goes ({big['cells']}^3)",
        "",
        "Stages timed inside the same tessellate calls (wrappers around `Solid.mirror`, the "
        "module's `Voronoi` and `_facet_geometry`; the repetition with the median total); the ridge "
        "flattening that `_facet_geometry` starts with was re-timed on the same Voronoi object "
        "right after each call:",
        "",
        "| stage | seconds | share of tessellate |",
        "|---|---:|---:|",
    ]
    ph = big["phase_median"]
    tess = ph["total"]
    for name, key in (("mirroring (`Solid.mirror`)", "mirror"),
                      ("Qhull Voronoi incl. scipy's ridge lists (`scipy.spatial.Voronoi`)", "voronoi"),
                      ("facet geometry (`_facet_geometry`)", "facet"),
                      ("&nbsp;&nbsp;of which ridge flattening (`_ridge_vertices`)", "flatten"),
                      ("rest of tessellate (ridge selection, beam numbering, volumes, ragged "
                       "arrays)", "rest"),
                      ("**tessellate**", "total")):
        lines.append(f"| {name} | {ph[key]:.2f} | {100 * ph[key] / tess:.0f}% |")
    lines += [
        "",
        f"Qhull's Voronoi alone (inside tessellate, median {big['voronoi_median']:.2f} s) costs "
        f"{big['voronoi_ratio_all']:.2f}x Delaunay on the same input and "
        f"{big['voronoi_ratio_nuclei']:.2f}x Delaunay on the nuclei: that part is scipy/Qhull "
        "(the Voronoi centres and scipy's per-ridge Python lists), not tdem code. The mirror "
        "images make exactly cospherical point sets, which Qhull merges: Delaunay on the same "
        f"points with the images moved by 1e-9 h takes {big['median']['delaunay_jitter']:.2f} s "
        f"against {big['median']['delaunay_all']:.2f} s (a diagnostic only: moved images no "
        "longer clip the cells exactly). Per point, Delaunay on nuclei + images costs "
        f"{big['median']['delaunay_all'] / big['qhull_points'] / (big['median']['delaunay_nuclei'] / big['particles']):.2f}x "
        "Delaunay on the nuclei.",
        "",
        f"Qhull output: {ph['ridges_total']:.0f} ridges, {ph['ridges_used']:.0f} with a "
        f"nucleus (used), {ph['polygon_vertices']:.0f} polygon vertex entries, "
        f"{ph['voronoi_vertices']:.0f} Voronoi vertices.",
        "",
        f"cProfile of one tessellate call ({prof[0]:.1f} s under the profiler; the Qhull call is a "
        "C extension type's constructor, so it is counted in `tessellate`'s own time):",
        "",
        "| own time (s) | cumulative (s) | calls | function |",
        "|---:|---:|---:|---|",
    ]
    for tt, ct, nc, where in prof[1]:
        lines.append(f"| {tt:.2f} | {ct:.2f} | {nc} | `{where}` |")
    lines += [
        "",
    ]
    lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="8^3 and 12^3, into out/bench/")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--doc", type=Path)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    import taichi as ti
    ti.init(arch=ti.cpu, default_fp=ti.f64, log_level=ti.ERROR)
    sizes = [8, 12] if args.quick else [20, 47]
    doc = args.doc or (ROOT / ("out/bench/performance_quick.md" if args.quick else "docs/performance.md"))
    js = args.json or ROOT / ("out/bench/bench_lattice_quick.json" if args.quick
                              else "out/bench/bench_lattice.json")
    t0 = T()
    info = machine()

    def log(msg):
        print(f"[{T() - t0:6.0f} s] {msg}", flush=True)

    log(machine_line(info))
    results = [measure(n, args.reps, log) for n in sizes]
    for r in results:
        log(f"{r['cells']}^3: tessellate/Delaunay(all) {r['ratio_all']:.2f}, "
            f"/Delaunay(nuclei) {r['ratio_nuclei']:.2f}")
    prof = profile(sizes[-1], 12)
    wall = T() - t0
    body = report(results, prof, info, args, wall)
    write_section(doc, "Lattice", body)
    js.parent.mkdir(parents=True, exist_ok=True)
    js.write_text(json.dumps({"machine": info, "results": results,
                              "profile": {"wall": prof[0], "top": prof[1]}, "wall": wall},
                             indent=1, default=float))
    log(f"wrote {doc}, {js}")
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
