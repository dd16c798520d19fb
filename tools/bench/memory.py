#!/usr/bin/env python
"""Peak memory of a run against its size: the table of peak RSS against particles in 2D and 3D,
and the fit that tells how large a lattice a machine of a given memory holds.

    .venv/bin/python tools/bench/memory.py [--cells2 64 128 256 512] [--cells3 10 16 22 28]
        [--events 3] [--limit-gib 18]

Each size runs in a fresh process: a 2D n x n plate (1 x 1 m) or a 3D n^3 cube (1 m), one nucleus
a cell, randomness 1, seed 1, pulled along x (tdem.studies.variants' plate and bar3d), run with
``tdem.run.run_scene`` as `tdem run` (no VTU, no pictures) for ``--events`` events: the set-up (lattice,
model, factorization) and a few events are where the peak is, and a longer run adds only its
records. The process reports its peak RSS (``getrusage`` ru_maxrss), the RSS after importing and
starting Taichi (the floor every run pays), the entries of the factor L, the scene parser's
estimate (``tdem.scene.memory_estimate``, which refuses a run that would not fit) and the wall
times. A size is skipped when its estimate is above ``--limit-gib`` (the machine is shared).

The fit, per dimension over the sizes of at least 1/16 of the largest: peak RSS - floor =
a N^b (least squares in log-log), extrapolated to N at 128 GB (and at this machine's memory).
Writes the "Memory: peak RSS against particles" section of docs/performance.md; the rows go to
out/bench/memory.json (``--rows`` fits those again without running anything).
"""
from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
TITLE = "Memory: peak RSS against particles"
GB = 1e9
TARGETS_GB = (128.0,)


def scene(dim: int, n: int, events: int) -> dict:
    from tdem.studies.variants import bar3d, plate
    d = plate(cells=(n, n), seed=1) if dim == 2 else bar3d(cells=(n, n, n))
    d["seed"] = 1
    d["geometry"]["box"] = [1.0] * dim
    d["analysis"] = {"max_events": events}
    d["output"] = {"every": 10 ** 6, "vtu": False, "render": False}
    return d


def peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def one(dim: int, n: int, events: int) -> dict:
    """Measure one size in this process (a fresh one: ru_maxrss is the process's peak)."""
    t0 = time.perf_counter()
    import tdem.platens  # noqa: F401 - the module whose predictor() the run calls, wrapped below
    import tdem.run  # noqa: F401
    from tdem.backend import init_taichi
    init_taichi("cpu")
    floor = peak_mib()
    run_module, platens_module = sys.modules["tdem.run"], sys.modules["tdem.platens"]
    from tdem.scene import memory_estimate
    from tdem.studies.variants import parse
    held = {}
    make = platens_module.predictor

    def keep(*args, **kwargs):                 # the run's predictor, to read its factor's size
        held["pred"] = make(*args, **kwargs)
        held["info"] = held["pred"].factor.info()
        return held["pred"]

    platens_module.predictor = keep
    with tempfile.TemporaryDirectory() as tmp:
        data = scene(dim, n, events)
        t = time.perf_counter()
        summary = run_module.run_scene(parse(data, Path(tmp) / "scene.toml", digest="memory"),
                                       Path(tmp) / "run")
        t_run = time.perf_counter() - t
    return {"dim": dim, "cells": n, "particles": int(summary["particles"]),
            "beams": int(summary["beams"]), "events": int(summary["events"]),
            "dofs": int(held["info"]["n"]), "l_entries": int(held["info"]["l_entries"]),
            "floor_MiB": floor, "peak_MiB": peak_mib(), "t_run": t_run,
            "t_process": time.perf_counter() - t0,
            "estimate_MiB": memory_estimate(dim, n ** dim) / 2 ** 20}


def measure(dim: int, n: int, events: int) -> dict:
    out = subprocess.run([sys.executable, __file__, "--one", str(dim), str(n), "--events", str(events)],
                         capture_output=True, text=True, cwd=ROOT)
    if out.returncode:
        raise SystemExit(f"{dim}D {n}: {out.stderr.strip()[-2000:]}")
    row = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"{dim}D n={n}: {row['particles']} particles, peak {row['peak_MiB']:.0f} MiB, "
          f"{row['t_process']:.1f} s", flush=True)
    return row


def fit(rows: list[dict], dim: int) -> dict | None:
    """peak - floor = a N^b over the sizes of at least 1/16 of the largest (the floor: the median
    of the runs' RSS after the imports and ti.init)."""
    rows = [r for r in rows if r["dim"] == dim]
    if len(rows) < 2:
        return None
    floor = float(np.median([r["floor_MiB"] for r in rows]))
    n_max = max(r["particles"] for r in rows)
    use = [r for r in rows if r["particles"] >= n_max / 16 and r["peak_MiB"] > floor]
    if len(use) < 2:
        use = sorted(rows, key=lambda r: r["particles"])[-2:]
    x = np.log([r["particles"] for r in use])
    y = np.log([r["peak_MiB"] - floor for r in use])
    b, loga = np.polyfit(x, y, 1)
    a = float(np.exp(loga))
    resid = y - (loga + b * x)

    def particles_at(gb: float) -> float:
        return float(((gb * GB / 2 ** 20 - floor) / a) ** (1 / b))

    return {"dim": dim, "a": a, "b": float(b), "floor": floor, "sizes": len(use),
            "max_resid": float(np.max(np.abs(resid))) if len(use) > 2 else 0.0,
            "at": {gb: particles_at(gb) for gb in TARGETS_GB},
            "bytes_per_particle_largest": max(use, key=lambda r: r["particles"])["peak_MiB"] * 2 ** 20
            / max(r["particles"] for r in use)}


def machine_memory_gb() -> float:
    kib = Path("/proc/meminfo").read_text().split("\n")[0].split()[1]
    return int(kib) * 1024 / GB


def text(rows: list[dict], cmd: str) -> str:
    from tdem.studies.report import machine, machine_line
    here = machine_memory_gb()
    seconds = sum(r["t_process"] for r in rows)        # the runs' own time, rerun or not
    lines = [f"Written by `{cmd}` ({time.strftime('%Y-%m-%d %H:%M')}; the runs took "
             f"{seconds / 60:.1f} min of wall time, each in a process of its own). "
             f"{machine_line(machine(ROOT))}", "",
             "Each size in a fresh process: a 2D n x n plate or a 3D n^3 cube (1 m, one nucleus a "
             "cell, randomness 1, seed 1) pulled along x, run through `tdem.run` as `tdem run` "
             f"runs it (no VTU, no pictures) for {rows[0]['events'] if rows else '?'} events: the "
             "peak is in the set-up (lattice, model, factorization of K) and the first events. "
             "*Peak RSS*: the process's `ru_maxrss`; *floor*: its RSS after the imports and "
             "`ti.init` (what every run pays); *estimate*: what the scene parser assumes "
             "(`tdem.scene.memory_estimate`, a run above the memory available is refused).", "",
             "| dim | cells | particles | beams | free dofs | entries of L | peak RSS (MiB) | "
             "floor (MiB) | peak / particle (kB) | estimate (MiB) | peak / estimate | run (s) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    from tdem.scene import memory_estimate
    for r in rows:          # the estimate of the code as it is (a stored row may predate it)
        r["estimate_MiB"] = memory_estimate(r["dim"], r["cells"] ** r["dim"]) / 2 ** 20
    for r in sorted(rows, key=lambda r: (r["dim"], r["particles"])):
        cells = f"{r['cells']}^{r['dim']}"
        lines.append(f"| {r['dim']}D | {cells} | {r['particles']} | {r['beams']} | {r['dofs']} | "
                     f"{r['l_entries']:.3g} | {r['peak_MiB']:.0f} | {r['floor_MiB']:.0f} | "
                     f"{r['peak_MiB'] * 2 ** 20 / r['particles'] / 1e3:.1f} | "
                     f"{r['estimate_MiB']:.0f} | {r['peak_MiB'] / r['estimate_MiB']:.2f} | "
                     f"{r['t_run']:.1f} |")
    lines.append("")
    for dim in (2, 3):
        over = [r for r in rows if r["dim"] == dim and r["peak_MiB"] > r["estimate_MiB"]]
        if over:
            r = min(over, key=lambda r: r["particles"])
            lines.append(f"- {dim}D: the scene parser's estimate is below the measured peak from "
                         f"{r['cells']}^{dim} ({r['particles']} particles) on: from there the check "
                         "that refuses a run too large for the memory available lets through "
                         "some that need more than it assumes.")
    for dim in (2, 3):
        f = fit(rows, dim)
        if f is None:
            continue
        at = "; ".join(f"**{gb:g} GB: N = {n:.3g} particles** (a {n ** (1 / dim):.0f}^{dim} "
                       "lattice)" for gb, n in f["at"].items())
        here_n = ((here * GB / 2 ** 20 - f["floor"]) / f["a"]) ** (1 / f["b"])
        lines.append(f"- {dim}D: peak RSS = {f['floor']:.0f} MiB + {f['a']:.3g} N^{f['b']:.3f} "
                     f"MiB (fitted on the {f['sizes']} largest sizes"
                     + (f", largest log residual {f['max_resid']:.3f}" if f["sizes"] > 2 else "")
                     + f"). {at}; this machine's {here:.1f} GB ({here * GB / 2 ** 30:.1f} GiB): "
                     f"N = {here_n:.3g}. At the 128 GB size the scene parser estimates "
                     + "; ".join(f"{memory_estimate(dim, round(n)) / GB:.0f} GB" for n in f["at"].values())
                     + " (the fit's peak over the estimate: "
                     + "; ".join(f"{gb * GB / memory_estimate(dim, round(n)):.2f}" for gb, n in f["at"].items())
                     + ").")
    lines += ["", "The fit is the range's own exponent: in 3D the factor's fill (nested dissection, "
              "nnz(L) ~ N^(4/3) asymptotically, more on the way there) dominates from a few "
              "thousand particles on, in 2D the lattice's arrays and the factor (nnz(L) ~ N log N) "
              "share it, so an extrapolation far beyond the largest size measured is a rough "
              "guide, not a promise."]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells2", type=int, nargs="*", default=[64, 128, 256, 512])
    ap.add_argument("--cells3", type=int, nargs="*", default=[10, 16, 22, 28])
    ap.add_argument("--events", type=int, default=3)
    ap.add_argument("--limit-gib", type=float, default=18.0,
                    help="skip a size whose scene-parser estimate is above this")
    ap.add_argument("--rows", type=Path, help="fit and write the rows of an earlier run")
    ap.add_argument("--doc", type=Path, default=ROOT / "docs/performance.md")
    ap.add_argument("--one", type=int, nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one(*args.one, args.events)))
        return 0
    from tdem.scene import memory_estimate
    from tdem.studies.report import replace_titled_section
    cmd = (".venv/bin/python tools/bench/memory.py --cells2 " + " ".join(map(str, args.cells2)) +
           " --cells3 " + " ".join(map(str, args.cells3)) + f" --events {args.events}")
    store = ROOT / "out/bench/memory.json"
    if args.rows:
        rows = json.loads(args.rows.read_text())
        sizes = sorted({(r["dim"], r["cells"]) for r in rows})
        cmd = (".venv/bin/python tools/bench/memory.py --cells2 " +
               " ".join(str(n) for d, n in sizes if d == 2) + " --cells3 " +
               " ".join(str(n) for d, n in sizes if d == 3) + f" --events {rows[0]['events']}")
    else:
        rows = []
        store.parent.mkdir(parents=True, exist_ok=True)
        for dim, sizes in ((2, args.cells2), (3, args.cells3)):
            for n in sizes:
                if memory_estimate(dim, n ** dim) > args.limit_gib * 2 ** 30:
                    print(f"{dim}D n={n}: skipped (estimate above {args.limit_gib:g} GiB)")
                    continue
                rows.append(measure(dim, n, args.events))
                store.write_text(json.dumps(rows, indent=1))      # kept as they come
    body = text(rows, cmd)
    replace_titled_section(args.doc, TITLE, body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
