"""Threads, side by side: numpy's and scipy's BLAS pools against CHOLMOD's (the Predictor's set-up
and the events to the peak, with the wheels' OpenBLAS limited to one thread, as
`tdem.backend.init_taichi` does, and with every pool at its default); and the solver's own
second thread (the back solve and the long columns of the one-pass update, one thread against
two on the same downdates).

    .venv/bin/python tools/bench/bench_threads.py [--repeat 5] [--cases 2D-57 2D-113 3D-10]
        [--solver-cases 2D-113 3D-10 3D-20]

The cases are tools/bench/bench_peer.py's lattices (rotation never breaking, to the peak: the peer's
"tdem in process"). Each measurement is a fresh child process; the two settings alternate,
``--repeat`` children each. A child builds the scene, compiles the kernels with a first
Predictor step (not timed), then times three Predictor runs from their set-up to the peak
event and reports their median. Writes the "thread-pools" section of docs/performance.md.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SETTINGS = ("limited", "default")


def child(case: str, setting: str) -> None:
    """One measurement (run in a fresh process): prints a JSON line."""
    import dataclasses
    import numpy as np
    if setting == "limited":
        from tdem.backend import init_taichi
        init_taichi("cpu")
    else:
        import taichi as ti
        ti.init(arch=ti.cpu, default_fp=ti.f64, log_level=ti.ERROR)
    import bench_peer as peer
    from tdem.prediction import Predictor
    from tdem.run import prepare
    from tdem.studies.variants import parse
    kind, n = peer.CASES[case]
    pipe = prepare(parse(peer.scene(kind, n), ROOT / "out/bench/threads.toml", digest="peer"))
    model = dataclasses.replace(pipe.model, inv_theta_cr=np.zeros_like(pipe.model.inv_theta_cr))
    Predictor(model, pipe.dofmap).step()                     # compiles the kernels
    runs = [peer.tdem_loop(pipe, model, 0.0, None) for _ in range(3)]
    mid = sorted(runs, key=lambda r: r["peak"][2])[1]
    print(json.dumps({"setup": mid["t_setup"], "peak": mid["peak"][2], "events": mid["peak"][3],
                      "particles": pipe.lattice.particle_count, "force": mid["peak"][1]}))


def solver_child(case: str) -> None:
    """Two factors of the same K_ff, one kept on one thread (Factor.back_threads(1)); the same
    40 beam downdates on both, in alternating order, each timed, then 21 back solves of each:
    prints a JSON line with the medians and whether the results are bitwise equal."""
    import numpy as np
    from tdem.backend import init_taichi
    init_taichi("cpu")
    import bench_peer as peer
    from tdem.prediction import BROKEN, Predictor
    from tdem.run import prepare
    from tdem.solver import Factor
    from tdem.studies.variants import parse
    kind, n = peer.CASES[case]
    pipe = prepare(parse(peer.scene(kind, n), ROOT / "out/bench/threads.toml", digest="peer"))
    pred = Predictor(pipe.model, pipe.dofmap)
    k = pred.current_k_ff()
    f = {1: Factor(k, rhs=pred.state.rhs.copy()), 2: Factor(k, rhs=pred.state.rhs.copy())}
    f[1].back_threads(1)
    f[2].back_threads(2, any_load=True)
    for x in f.values():
        x.solution()                                   # the split, and the second thread
    down = {1: [], 2: []}
    beams = np.linspace(0, pipe.lattice.beam_count - 1, 40).astype(int)
    for i, e in enumerate(beams):
        pred.state.beam_state[e] = BROKEN
        rows, c, delta = pred.beam_term(int(e))
        for t in ((1, 2) if i % 2 else (2, 1)):
            t0 = time.perf_counter()
            f[t].downdate(rows, c, delta)
            down[t].append(time.perf_counter() - t0)
    back = {1: [], 2: []}
    for i in range(21):
        for t in ((1, 2) if i % 2 else (2, 1)):
            t0 = time.perf_counter()
            f[t].solution()
            back[t].append(time.perf_counter() - t0)
    info = f[2].info()
    print(json.dumps({"particles": pipe.lattice.particle_count, "l_entries": info["l_entries"],
                      "threads": info["back_threads"], "shared": info["split_paths"],
                      "down1": statistics.median(down[1]), "down2": statistics.median(down[2]),
                      "back1": statistics.median(back[1]), "back2": statistics.median(back[2]),
                      "bitwise": bool(np.array_equal(f[1].forward(), f[2].forward()) and
                                      np.array_equal(f[1].solution(), f[2].solution()))}))


def measure(case: str, setting: str) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child", case, setting], check=True,
                         capture_output=True, text=True).stdout.strip().splitlines()[-1]
    return json.loads(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--cases", nargs="+", default=["2D-57", "2D-113", "3D-10"])
    ap.add_argument("--solver-cases", nargs="+", default=["2D-113", "3D-10", "3D-20"])
    ap.add_argument("--child", nargs=2, metavar=("CASE", "SETTING"), help=argparse.SUPPRESS)
    ap.add_argument("--solver-child", metavar="CASE", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(*args.child)
        return 0
    if args.solver_child:
        solver_child(args.solver_child)
        return 0
    (ROOT / "out/bench").mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()
    rows = []
    for case in args.cases:
        res = {s: [] for s in SETTINGS}
        for _ in range(args.repeat):
            for s in SETTINGS:
                res[s].append(measure(case, s))
        forces = {r["force"] for s in SETTINGS for r in res[s]}
        row = {"case": case, "particles": res["limited"][0]["particles"],
               "events": res["limited"][0]["events"], "same_peak": len(forces) == 1}
        for s in SETTINGS:
            row[s] = {k: statistics.median(r[k] for r in res[s]) for k in ("setup", "peak")}
        rows.append(row)
        print(f"{case}: set-up {row['limited']['setup']:.3f} s limited, {row['default']['setup']:.3f} s "
              f"default; to the peak {row['limited']['peak']:.3f} s / {row['default']['peak']:.3f} s; "
              f"same peak {row['same_peak']}", flush=True)
    solver = []
    for case in args.solver_cases:
        out = subprocess.run([sys.executable, __file__, "--solver-child", case], check=True,
                             capture_output=True, text=True).stdout.strip().splitlines()[-1]
        solver.append({"case": case, **json.loads(out)})
        r = solver[-1]
        print(f"{case}: downdate {1e3 * r['down1']:.2f} / {1e3 * r['down2']:.2f} ms, back solve "
              f"{1e3 * r['back1']:.2f} / {1e3 * r['back2']:.2f} ms (1 / 2 threads), bitwise "
              f"{r['bitwise']}", flush=True)
    write_doc(rows, args.repeat, load0, solver)
    return 0


def write_doc(rows: list[dict], repeat: int, load0, solver: list[dict]) -> None:
    from tdem.studies.report import machine, machine_line, replace_section
    table = ["| lattice | particles | events to the peak | set-up, limited (s) | set-up, default (s) | "
             "to the peak, limited (s) | to the peak, default (s) | default / limited | same peak |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        lim, dft = r["limited"], r["default"]
        table.append(f"| {r['case']} | {r['particles']} | {r['events']} | {lim['setup']:.3f} | "
                     f"{dft['setup']:.3f} | {lim['peak']:.3f} | {dft['peak']:.3f} | "
                     f"{dft['peak'] / lim['peak']:.2f} | {'yes' if r['same_peak'] else '**no**'} |")
    text = "\n".join([
        "## Threads: numpy's and scipy's BLAS, CHOLMOD's, the solver's own",
        "",
        f"Written by `.venv/bin/python tools/bench/bench_threads.py` ({time.strftime('%Y-%m-%d %H:%M')}; "
        f"load average at start {load0[0]:.1f}, {load0[1]:.1f}, {load0[2]:.1f}). "
        f"{machine_line(machine(ROOT))}",
        "",
        "A tdem process holds three OpenBLAS builds, each with its own thread pool: numpy's and "
        "scipy's wheels bundle one each, and CHOLMOD links the system's. An idle OpenBLAS thread "
        "spins for a while after each call. The Predictor's numpy work (element matrices, "
        "eigenproblems) wakes numpy's pool, whose threads then spin beside CHOLMOD's through "
        "the first factorization: on 2 cores that factorization does several times its work. "
        "`tdem.backend.init_taichi` therefore limits the wheels' two pools to one thread "
        "(threadpoolctl) and leaves CHOLMOD's at its default.",
        "",
        f"The lattices of tools/bench/bench_peer.py (theta_cr -> infinity), from the Predictor's set-up "
        f"(the first factorization) to the peak event; each cell is the median over {repeat} "
        "fresh processes (the two settings alternating) of each process's median of 3 runs. "
        "*limited*: what `tdem` does; *default*: every pool at its default.",
        "", *table, "",
        "**The solver's second thread.** The back solve (D L') z = x is the shim's own, in "
        "CHOLMOD's arithmetic (its runs of up to three columns of one pattern), so it is bitwise "
        "`cholmod_solve2`'s; from 2e6 entries of L a second thread takes whole subtrees of the "
        "elimination tree that hang off its heavy path, chosen by a simulated schedule (each "
        "subtree starts once the first thread has done its parent), where that saves 10 % or "
        "more. The one-pass update splits each path of 1e6 entries or more by rows in levels "
        "(one row's arithmetic is the same on either thread; section \"The solver's second "
        "thread on busy cores\"). Two factors of the same K_ff, one held to one thread "
        "(`Factor.back_threads(1)`), the other given its second thread whatever the load, take "
        "the same 40 beam downdates in alternating order, then 21 back solves each (medians, ms; "
        "one process a lattice):", "",
        "| lattice | particles | entries of L | back solve threads | paths split | "
        "downdate: 1 thread | 2 threads | back solve: 1 thread | 2 threads | bitwise |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
        *[f"| {r['case']} | {r['particles']} | {r['l_entries']:.3g} | {r['threads']} | "
          f"{r['shared']} | {1e3 * r['down1']:.2f} | {1e3 * r['down2']:.2f} | "
          f"{1e3 * r['back1']:.2f} | {1e3 * r['back2']:.2f} | "
          f"{'yes' if r['bitwise'] else '**no**'} |" for r in solver]])
    replace_section(ROOT / "docs/performance.md", text, "thread-pools")


if __name__ == "__main__":
    sys.exit(main())
