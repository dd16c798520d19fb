"""The solver's second thread on busy cores: 3D events with the default thread setting against
one solver thread (and against the second thread used whatever the load), side by side in one
process, on an idle machine and with busy processes beside it.

    .venv/bin/python tools/bench/bench_contention.py [--cells 20] [--events 12] [--loads 0 2 4 8]

One child process builds the 3D box of tools/bench/bench_peer.py (``--cells``^3 cells, tension along
x, theta_cr -> infinity), compiles the kernels with a first event, then for each load starts
that many busy processes (a pure-Python loop each), lets them settle, and times ``--events``
events per setting, the settings alternating event by event: *one* (`TDEM_SOLVER_THREADS=1`),
*default* (unset: the second thread where a core is free for it), *any load*
(`TDEM_SOLVER_THREADS=2`: the second thread whatever the load). Each event is what `tdem run`
does for one event (`Predictor.step()`: kernels, one-pass downdate, back solve); the setting is
applied to the event's factor as the environment variable would be at its creation. Writes the
"contention" section of docs/performance.md.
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
SETTINGS = {"one": "1", "default": None, "any load": "2"}
BUSY = "while True: pass"


def child(cells: int, events: int, loads: list[int]) -> None:
    """The measurement (in a fresh process): prints one JSON line per load."""
    import dataclasses
    import numpy as np
    from tdem.backend import init_taichi
    init_taichi("cpu")
    import bench_peer as peer
    from tdem.prediction import Predictor
    from tdem.run import prepare
    from tdem.solver import SOLVER_THREADS_VAR
    from tdem.studies.variants import parse
    pipe = prepare(parse(peer.scene("box", cells), ROOT / "out/bench/contention.toml",
                         digest="peer"))
    model = dataclasses.replace(pipe.model, inv_theta_cr=np.zeros_like(pipe.model.inv_theta_cr))
    pred = Predictor(model, pipe.dofmap)
    pred.step()                                              # compiles the kernels
    names = list(SETTINGS)
    for load in loads:
        busy = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(load)]
        try:
            time.sleep(1.0 if load else 0.0)
            runnable = []
            times = {k: [] for k in names}
            cpu = {k: [] for k in names}
            for i in range(events * len(names)):
                name = names[(i + i // len(names)) % len(names)]   # rotated: no order bias
                value = SETTINGS[name]
                if value is None:
                    os.environ.pop(SOLVER_THREADS_VAR, None)
                else:
                    os.environ[SOLVER_THREADS_VAR] = value
                pred.factor.back_threads(1 if value == "1" else 2, any_load=value == "2")
                runnable.append(int(Path("/proc/loadavg").read_text().split()[3].split("/")[0]))
                t, c = time.perf_counter(), time.process_time()
                pred.step()
                times[name].append(time.perf_counter() - t)
                cpu[name].append(time.process_time() - c)
        finally:
            for p in busy:
                p.kill()
                p.wait()
        info = pred.factor.info()
        print(json.dumps({"load": load, "runnable": statistics.median(runnable), "dofs": pred.factor.n,
                          "particles": pipe.lattice.particle_count,
                          "l_entries": info["l_entries"],
                          "median": {k: statistics.median(v) for k, v in times.items()},
                          "quartiles": {k: statistics.quantiles(v, n=4)[::2] for k, v in times.items()},
                          "cpu": {k: statistics.median(v) for k, v in cpu.items()}}), flush=True)


def write_doc(rows: list[dict], args) -> None:
    from tdem.studies.report import machine, machine_line, replace_section
    r0 = rows[0]
    table = ["| busy processes | runnable threads | one thread (ms) | default (ms) | any load (ms) | "
             "**default / one** | any load / one | CPU a default event (ms) |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        m, q = r["median"], r["quartiles"]
        cell = lambda k: f"{1e3 * m[k]:.0f} ({1e3 * q[k][0]:.0f}-{1e3 * q[k][1]:.0f})"  # noqa: E731
        table.append(f"| {r['load']} | {r['runnable']:g} | {cell('one')} | {cell('default')} | "
                     f"{cell('any load')} | **{m['default'] / m['one']:.2f}** | "
                     f"{m['any load'] / m['one']:.2f} | {1e3 * r['cpu']['default']:.0f} |")
    text = "\n".join([
        "## The solver's second thread on busy cores",
        "",
        f"Written by `.venv/bin/python tools/bench/bench_contention.py --cells {args.cells} --events "
        f"{args.events} --loads {' '.join(map(str, args.loads))}` "
        f"({time.strftime('%Y-%m-%d %H:%M')}). {machine_line(machine(ROOT))}",
        "",
        f"One process, the 3D box of {args.cells}^3 cells ({r0['particles']} particles, "
        f"{r0['dofs']} free dofs, {r0['l_entries']:.3g} entries of L), {args.events} events per "
        "setting and load, the three settings alternating event by event, so that each load hits "
        "them alike. *Busy processes*: pure-Python loops started beside it (on 2 cores, 4 is two "
        "per core); *runnable threads*: the machine's, before each event (/proc/loadavg), median. "
        "*one*: `TDEM_SOLVER_THREADS=1`; *default*: the variable unset; *any load*: "
        "`TDEM_SOLVER_THREADS=2`. Median ms an event (quartiles in brackets).",
        "", *table, "",
        "How the second thread is used: the back solve's second thread takes whole subtrees of "
        "the elimination tree, and the one-pass update splits each long path (1e6 entries of L "
        "or more) in levels: below a split row R the second thread does the rows >= R of each "
        "column while the first does the pivots and the rows < R, then the first goes on with "
        "the columns from R, split again. The first thread never waits for the second except "
        "for one unit of work that the second has claimed and is doing: whatever it has not "
        "claimed when the first gets there (compare-and-swap on a counter), the first does "
        "itself; the second gives up once the first has made no progress for 5 ms. And the "
        "second thread is given work only where a core is free for it: fewer runnable threads "
        "of other processes (the kernel's count in /proc/loadavg less this process's own) than "
        "cores the process may use. Every row gets "
        "the same arithmetic in the same order on either thread, so all three settings give "
        "bitwise the same results (tests/test_solver.py)."])
    replace_section(ROOT / "docs/performance.md", text, "contention")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cells", type=int, default=20, help="cells per axis of the 3D box")
    ap.add_argument("--events", type=int, default=12, help="events per setting and load")
    ap.add_argument("--loads", type=int, nargs="+", default=[0, 2, 4, 8],
                    help="numbers of busy processes beside the measurement")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(args.cells, args.events, args.loads)
        return 0
    cmd = [sys.executable, __file__, "--child", "--cells", str(args.cells), "--events",
           str(args.events), "--loads", *map(str, args.loads)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    rows = []
    for line in proc.stdout:
        rows.append(json.loads(line))
        r = rows[-1]
        print(f"{r['load']} busy ({r['runnable']:g} runnable): " + ", ".join(
            f"{k} {1e3 * v:.0f} ms" for k, v in r["median"].items()) +
            f"; default / one {r['median']['default'] / r['median']['one']:.2f}", flush=True)
    if proc.wait() != 0:
        return 1
    write_doc(rows, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
