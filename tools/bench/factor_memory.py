"""Memory and time of the CHOLMOD factor L of K_ff for 3D lattices of growing size.

    .venv/bin/python tools/bench/factor_memory.py [--cells 14 20 26]

For each n, a fresh process builds a plain concrete cube of n x n x n cells (one nucleus a cell,
randomness 1, clamped at x_min, pulled at x_max), assembles K_ff, factorizes it with CHOLMOD as
tdem.solver does, and reports: particles, free dofs, nnz(K_ff), nnz(L) (the values CHOLMOD
stores: for a supernodal factor its xsize, explicit zeros of the supernodes included), the bytes of L stored as
CSC (8 bytes a value, 4 an index, plus column pointers), the factorization and solve times (one
core's worth: OPENBLAS_NUM_THREADS=1), the peak RSS before and after the factorization, then the
time an event takes over the first 20 events of `tdem run` on the same cube (factor freed and built
again by the run; its summary's seconds_per_event) and the process's peak RSS after them. Then a
power-law fit nnz(L) = a N^b over the sizes and the particle count at which one 24 GiB machine
runs out. Writes the "factor-memory" section of docs/scale-out.md (tools/templates/factor_memory.md);
the measurements go to stderr as JSON lines, which ``--rows FILE`` fits again without measuring.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

from tdem.studies.report import machine, machine_line, render, replace_section  # noqa: E402

GIB = 1024 ** 3
EVENTS = 20          # events timed at each size (after the first factorization)
TIE_PARTICLES = 3541  # the full Mivelaz tie (scenes/mivelaz_tie.toml, seed 1)
BIG = 8000            # the time laws are fitted on the sizes from here up (below, fixed costs weigh)


def cube(n: int) -> dict:
    """Scene dict: a plain 3D cube of n^3 cells, size 0.1 m a cell."""
    return {"name": f"cube{n}", "dim": 3, "seed": 1,
            "geometry": {"box": [0.1 * n] * 3}, "lattice": {"cells": [n, n, n]},
            "concrete": {"E_b": 40e9, "alpha": 0.85, "eps_cr": 1.2e-4, "theta_cr": 8.0e-4},
            "support": [{"region": "x_min", "fix": ["ux", "uy", "uz", "rx", "ry", "rz"]}],
            "load": [{"region": "x_max", "displacement": {"ux": 1e-5}}],
            "analysis": {"max_events": 1}, "output": {"every": 1, "vtu": False, "render": False}}


def rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def current_mib() -> float:
    import psutil
    return psutil.Process().memory_info().rss / 2 ** 20


def one(n: int) -> dict:
    """Measure one size in this process."""
    from tdem.backend import init_taichi
    init_taichi("cpu")
    from tdem.assembly import assemble
    from tdem.run import prepare
    from tdem.scene import parse_scene
    from tdem.solver import Factor
    pipe = prepare(parse_scene(cube(n), Path(f"cube{n}.toml"), "cube"))
    free = pipe.dofmap.free
    k_ff = assemble(pipe.model)[free][:, free].tocsc()
    rss0, cur0 = rss_mib(), current_mib()
    t = time.perf_counter()
    f = Factor(k_ff)
    t_fact = time.perf_counter() - t
    rss1, cur1 = rss_mib(), current_mib()
    b = np.random.default_rng(0).standard_normal(k_ff.shape[0])
    t = time.perf_counter()
    for _ in range(5):
        f.solve(b)
    t_solve = (time.perf_counter() - t) / 5
    nnz_l = f.info()["l_entries"]     # the values CHOLMOD stores for L (supernodal: xsize)
    sizes = {"cells": n, "particles": pipe.lattice.particle_count, "beams": pipe.lattice.beam_count,
             "dofs": int(len(free)), "nnz_K": int(k_ff.nnz), "nnz_L": int(nnz_l)}
    scene = pipe.scene
    del f, pipe, k_ff                 # the run builds its own
    run = events(scene, EVENTS)
    return {**sizes, "events": EVENTS, "t_event": run["seconds_per_event"], "t_run": run["wall_seconds"],
            "rss_run_MiB": rss_mib(),
            "L_MiB": (12 * nnz_l + 8 * (len(free) + 1)) / 2 ** 20, "t_factor": t_fact,
            "t_solve": t_solve, "rss_before_MiB": rss0, "rss_peak_MiB": rss1,
            "factor_rss_MiB": cur1 - cur0}


def events(scene, n_events: int) -> dict:
    """The summary of ``n_events`` events of ``scene`` run the way ``tdem run`` runs them (the
    fused update and solve where the shim is built), in a temporary folder."""
    import tempfile
    from dataclasses import replace

    from tdem.run import run_scene
    scene = replace(scene, analysis=replace(scene.analysis, max_events=n_events),
                    output=replace(scene.output, every=10 ** 6))       # no snapshot but the last
    with tempfile.TemporaryDirectory() as tmp:
        return run_scene(scene, Path(tmp) / "run")


def fit(x, y) -> tuple[float, float]:
    """(a, b) of y = a x^b, least squares in log-log."""
    b, loga = np.polyfit(np.log(x), np.log(y), 1)
    return float(np.exp(loga)), float(b)


def extrapolate(rows: list[dict], budget_gib: float = 24.0) -> dict:
    """Where one machine ends: the process without its factor grows linearly in N (lattice,
    model, Taichi arrays: peak RSS after the factorization less the RSS the factor added), L as
    the power law of nnz(L) at 12 bytes an entry; their sum meets the budget at N*."""
    n = np.array([r["particles"] for r in rows], float)
    a, b = fit(n, [r["nnz_L"] for r in rows])
    rest = np.polyfit(n, [r["rss_peak_MiB"] - r["factor_rss_MiB"] for r in rows], 1)
    big = n >= BIG if np.sum(n >= BIG) >= 2 else np.ones(len(n), bool)     # where the factor dominates
    timing = lambda key: fit(n[big], [r[key] for r, b in zip(rows, big) if b])  # noqa: E731
    (af, bf), (as_, bs) = timing("t_factor"), timing("t_solve")
    ae, be = timing("t_event") if all("t_event" in r for r in rows) else (np.nan, np.nan)
    total = lambda x: np.polyval(rest, x) + 12 * a * x ** b / 2 ** 20   # MiB  # noqa: E731
    lo, hi = n[-1], 1e9
    while hi / lo > 1.001:                                   # bisection on a monotone total
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if total(mid) < budget_gib * 1024 else (lo, mid)
    return dict(a=a, b=b, rest=rest, af=af, bf=bf, as_=as_, bs=bs, ae=ae, be=be, n=lo, budget=budget_gib)


def text(rows: list[dict], cmd: str, load) -> str:
    """The table of the measurements and the fits, from tools/templates/factor_memory.md."""
    return render(ROOT / "tools/templates/factor_memory.md", rows=rows, x=extrapolate(rows), GIB=GIB, cmd=cmd,
                  load=load, machine=machine_line(machine(ROOT)), TIE=TIE_PARTICLES, BIG=BIG).strip()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cells", type=int, nargs="+", default=[14, 20, 26])
    p.add_argument("--rows", help="JSON lines of earlier measurements: only fit and print")
    p.add_argument("--one", type=int, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.one:
        print(json.dumps(one(args.one)))
        return
    cmd = ".venv/bin/python tools/bench/factor_memory.py --cells " + " ".join(map(str, args.cells))
    if args.rows:
        rows = [json.loads(x) for x in open(args.rows) if x.startswith("{")]
        cmd = cmd.split(" --cells")[0] + " --cells " + " ".join(str(r["cells"]) for r in rows)
    else:
        rows = [measure(n) for n in args.cells]
    load = [r["loadavg"] for r in rows if "loadavg" in r]
    out = text(rows, cmd, (load[0], load[-1]) if load else None)
    replace_section(ROOT / "docs" / "scale-out.md", out, "factor-memory")
    print(out)


def measure(n: int) -> dict:
    """One size in a fresh process (one BLAS thread), with the load average after it."""
    env = os.environ | {"OPENBLAS_NUM_THREADS": "1", "CI": "1"}
    out = subprocess.run([sys.executable, __file__, "--one", str(n)], check=True,
                         capture_output=True, text=True, env=env).stdout
    row = json.loads(out.strip().splitlines()[-1]) | {"loadavg": os.getloadavg()[0]}
    print(json.dumps(row), file=sys.stderr)
    return row


if __name__ == "__main__":
    main()
