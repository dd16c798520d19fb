#!/usr/bin/env python
"""The event kernel's two loop modes side by side, and what a Taichi launch costs.

    .venv/bin/python tools/bench/bench_kernel.py

Per lattice (the targets' lattices of tools/bench/bench_events.py and a few smaller ones), a
Predictor takes two events; then the event kernel (tdem.kernels.event_kernel, one launch:
per-beam factors, chunk minima, per-particle forces; the host finishes the minimum) runs with
serial and with parallel loops, alternately: *hot*, launch after launch on the same u, and
*after a back solve*, each launch after the factor's back solve, as in an event (the solve
streams L through the caches). Also timed, once: a launch of an empty kernel, of one with 20
array arguments, and of a trivial loop over 12,000 entries parallel and serialized (Taichi's
per-launch, per-argument and per-parallel-loop costs). Medians in ms; ratios in one run.
Writes the "event-kernel" section of docs/performance.md (tools/templates/bench_kernel.md).
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

from bench_events import Bench, box_spec, plate_spec  # noqa: E402
from tdem.studies.report import machine, machine_line, render, replace_section  # noqa: E402

T = time.perf_counter
REPEAT = 30
LATTICES = [("2D 32 x 32", plate_spec, (32,)), ("2D 64 x 64", plate_spec, (64,)),
            ("2D 128 x 128", plate_spec, (128,)), ("2D 192 x 192", plate_spec, (192,)),
            ("3D 10^3", box_spec, ((10, 10, 10), (1, 1, 1))),
            ("3D 20^3", box_spec, ((20, 20, 20), (1, 1, 1))),
            ("3D 150 x 15 x 6", box_spec, ((150, 15, 6), (5, 0.5, 0.2)))]


def ms(samples: list[float]) -> float:
    return float(np.median(samples)) * 1e3


def launch_costs() -> dict:
    """Taichi's fixed costs: an empty launch, 20 array arguments, a parallel loop."""
    import taichi as ti
    a1 = ti.types.ndarray(dtype=ti.f64, ndim=1)   # (no postponed annotations in this file: Taichi reads them)

    @ti.kernel
    def empty():
        pass

    @ti.kernel
    def args20(a: a1, b: a1, c: a1, d: a1, e: a1, f: a1, g: a1, h: a1, i: a1, j: a1,
               k: a1, l: a1, m: a1, n: a1, o: a1, p: a1, q: a1, r: a1, s: a1, t: a1):
        pass

    @ti.kernel
    def loop_par(x: a1):
        for e in range(x.shape[0]):
            x[e] = x[e] * 1.0

    @ti.kernel
    def loop_ser(x: a1):
        ti.loop_config(serialize=True)
        for e in range(x.shape[0]):
            x[e] = x[e] * 1.0

    from tdem.kernels import launch
    x = np.zeros(12_000)
    calls = {"empty launch": lambda: empty(), "20 array arguments": lambda: args20(*[x] * 20),
             "20 array arguments through tdem.kernels.launch": lambda: launch(args20, (x,) * 20),
             "loop over 12,000, parallel": lambda: loop_par(x),
             "loop over 12,000, serialized": lambda: loop_ser(x)}
    out = {}
    for name, f in calls.items():
        f()
        out[name] = ms([_time(f) for _ in range(200)])
    return out


def _time(f) -> float:
    t = T()
    f()
    return T() - t


def lattice_row(label: str, make, args) -> dict:
    b = Bench(make(*args))
    pred = b.pred
    for _ in range(2):
        pred.step()
    k = pred.kernels
    u = np.ascontiguousarray(pred.dofmap.scatter(pred.factor.solution()))
    row = {"lattice": label, "particles": b.info["particles"], "beams": b.info["beams"],
           "chosen": {True: "serial", False: "parallel", None: "timed"}[k.serial]}
    hot, cold = {True: [], False: []}, {True: [], False: []}
    results = {}
    for rep in range(REPEAT):
        for serial in (True, False):
            k.serial = serial
            hot[serial].append(_time(lambda: k.evaluate(u, pred.state.beam_state, pred.inverse_p)))
            pred.factor.solution()
            cold[serial].append(_time(lambda: k.evaluate(u, pred.state.beam_state, pred.inverse_p)))
            if rep == 0:
                ev = k.evaluate(u, pred.state.beam_state, pred.inverse_p)
                results[serial] = ([a.copy() for a in ev[:4]], ev.minimum)
    same = all(np.array_equal(a, c) for a, c in zip(results[True][0], results[False][0]))
    row |= {"hot_serial": ms(hot[True]), "hot_parallel": ms(hot[False]),
            "cold_serial": ms(cold[True]), "cold_parallel": ms(cold[False]),
            "bitwise": same and results[True][1] == results[False][1]}
    print(f"{label}: {row}", flush=True)
    return row


def main() -> int:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()   # no options: --help
    from tdem.backend import init_taichi
    init_taichi("cpu")
    from tdem.kernels import SERIAL_BELOW, TUNE_LAUNCHES
    info = machine(ROOT)
    costs = launch_costs()
    rows = [lattice_row(*lat) for lat in LATTICES]
    text = render(ROOT / "tools/templates/bench_kernel.md", rows=rows, costs=costs,
                  machine=machine_line(info), date=info["date"], REPEAT=REPEAT,
                  SERIAL_BELOW=SERIAL_BELOW, TUNE=TUNE_LAUNCHES,
                  cmd=".venv/bin/python tools/bench/bench_kernel.py")
    replace_section(ROOT / "docs/performance.md", text, "event-kernel")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
