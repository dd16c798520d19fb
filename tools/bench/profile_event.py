#!/usr/bin/env python
"""Where a small 2D event's time goes: each piece of `Predictor.step()` timed inside the event
loop, and the same calls repeated hot on the state the loop left.

    .venv/bin/python tools/bench/profile_event.py [--cells 64] [--events 60]

A 2D plate in tension (the lattice of tools/bench/bench_events.py) takes 3 events, then ``--events``
more with its methods wrapped in timers (a wrapper costs about 1 us a call; the pieces nest:
the removal holds the downdate and the break's term). Then each
piece runs 2,000 times in a row on the last state: *hot*, with its code and data in the
caches. The ratio is what the event's other work (mostly the back solve, which streams all of
L through the caches) costs each piece. Writes the "event-pieces" section of
docs/performance.md.
"""
from __future__ import annotations

import argparse
import functools
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

T = time.perf_counter
PIECES = [  # (label, owner path, attribute)
    ("back solve into u (`Factor.solution_into`)", "solver.Factor", "solution_into"),
    ("event kernel (`BeamKernels.evaluate`)", "kernels.BeamKernels", "evaluate"),
    ("downdate (`Factor.downdate`)", "solver.Factor", "downdate"),
    ("the break's rank-3 term (`Predictor.beam_term`)", "prediction.Predictor", "beam_term"),
    ("connectivity (`Predictor.side`)", "prediction.Predictor", "side"),
    ("drift residual (`Predictor.residual`)", "prediction.Predictor", "residual"),
]


def owner(path: str):
    import importlib
    mod, _, cls = path.partition(".")
    m = importlib.import_module(f"tdem.{mod}")
    return getattr(m, cls) if cls else m


def wrap(obj, name: str, acc: dict, label: str) -> None:
    f = getattr(obj, name)

    @functools.wraps(f)
    def timed(*a, **k):
        t = T()
        try:
            return f(*a, **k)
        finally:
            acc[label] = acc.get(label, 0.0) + T() - t
    setattr(obj, name, timed)


def hot(f, repeat: int = 2000) -> float:
    f()
    s = []
    for _ in range(repeat):
        t = T()
        f()
        s.append(T() - t)
    return float(np.median(s))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--events", type=int, default=60)
    args = ap.parse_args()
    from tdem.backend import init_taichi
    init_taichi("cpu")
    from bench_events import Bench, plate_spec
    from tdem import prediction
    from tdem.studies.report import machine, machine_line, replace_section
    originals = {(p, a): getattr(owner(p), a) for _, p, a in PIECES}
    pred = Bench(plate_spec(args.cells)).pred
    for _ in range(3):
        pred.step()
    acc: dict = {}
    for label, p, a in PIECES:
        wrap(owner(p), a, acc, label)
    t = T()
    for _ in range(args.events):
        ev = pred.step()
    per_event = (T() - t) / args.events
    for (p, a), f in originals.items():
        setattr(owner(p), a, f)
    # the same calls, hot, on the state the loop left (an intact beam for the break's pieces)
    e = int(np.flatnonzero(pred.state.beam_state == 0)[len(pred.state.beam_state) // 2])
    i, j = (int(x) for x in pred.model.lattice.beam_nodes[e])
    u = pred.dofmap.pattern.copy()
    pred.factor.solution_into(u, pred._free32)
    u = u.reshape(-1, pred.dofmap.nd)
    k = pred.kernels
    ev = k.evaluate(u, pred.state.beam_state, pred.inverse_p, prediction.TIE_TOL)
    rows, c, delta = pred.beam_term(e)
    by = {a: label for label, _, a in PIECES}
    calls = {
        by["solution_into"]: lambda: pred.factor.solution_into(pred.dofmap.pattern.copy(),
                                                               pred._free32),
        by["evaluate"]: lambda: k.evaluate(u, pred.state.beam_state, pred.inverse_p, prediction.TIE_TOL),
        # a downdate and the update that undoes it: half of the pair is one downdate
        by["downdate"]: lambda: (pred.factor.downdate(rows, c), pred.factor.update(rows, c)),
        by["beam_term"]: lambda: pred.beam_term(e),
        by["side"]: lambda: pred.side(i, j),
        by["residual"]: lambda: pred.residual(ev.forces, u),
    }
    rows_out = []
    for label, *_ in PIECES:
        t_hot = hot(calls[label]) / (2 if label == by["downdate"] else 1)
        t_in = acc.get(label, 0.0) / args.events
        rows_out.append((label, 1e3 * t_in, 1e3 * t_hot))
        print(f"{label}: in the event {1e3 * t_in:.3f} ms, hot {1e3 * t_hot:.3f} ms", flush=True)
    info = machine(ROOT)
    text = "\n".join([
        "## Where a small 2D event's time goes", "",
        f"`.venv/bin/python tools/bench/profile_event.py --cells {args.cells} --events {args.events}` "
        f"({info['date']}). {machine_line(info)}", "",
        f"2D {args.cells} x {args.cells} plate in tension ({pred.model.lattice.particle_count} "
        f"particles), events 4-{3 + args.events}: {1e3 * per_event:.3f} ms an event with the "
        "timers on. Each piece per event inside the loop, and the same call repeated hot on "
        "the loop's last state (median of 2,000; the downdate hot: half of a downdate and the "
        "update that undoes it).", "",
        "| piece | in the event (ms) | hot (ms) | in the event / hot |", "|---|---:|---:|---:|",
        *[f"| {lab} | {a:.3f} | {b:.3f} | {a / b:.1f} |" for lab, a, b in rows_out], "",
        f"The three small pieces (the break's term, connectivity, residual) take "
        f"{sum(a for _, a, _ in rows_out[3:]):.3f} ms in the event against "
        f"{sum(b for _, _, b in rows_out[3:]):.3f} ms hot: in the event each "
        "numpy call finds its code and data out of the caches (the back solve and the downdate "
        "stream megabytes of L between two calls), and costs 10 to 40 us whatever its size. "
        f"The back solve streams all of L: {rows_out[0][1] / rows_out[0][2]:.1f} x its hot time "
        "in the event (hot, what the cache holds of L stays there from one solve to the next; "
        "in the event the kernel's arrays and the downdate's columns come between). What is "
        "left above "
        "the fused floor at this size is the kernel's loop and these calls; none of them is a "
        "large share, so no single change takes the event to 1.15 x the floor."])
    replace_section(ROOT / "docs/performance.md", text, "event-pieces")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
