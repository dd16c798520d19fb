"""The connectivity check after a break (`Predictor._side`, a bidirectional breadth-first search
over intact beams) against a per-edge form of the same search, side by side on the same states.

    .venv/bin/python tools/bench/bench_connectivity.py [--cells 64] [--events 220]

A 2D plate in tension (tdem.studies.variants.plate) runs ``--events`` events; after each one, both
searches run on the pair of particles of the beam it broke (the state the event left), timed,
and must agree. Prints medians and means over the events after the first 20, where cracks
have formed and the searches go far, and writes the "connectivity" section of
docs/performance.md.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def per_edge(pred, a: int, b: int):
    """The per-edge form: one numpy scalar test per incident beam, against the enum (the same
    search driver, tdem.prediction.split_side)."""
    from tdem.prediction import BROKEN, split_side
    ptr, inc, nodes, state = pred.kernels.ptr, pred.kernels.incident, \
        pred.model.lattice.beam_nodes, pred.state.beam_state

    def neighbours(p):
        for e in inc[ptr[p]:ptr[p + 1]]:
            if state[e] == BROKEN:
                continue
            yield int(nodes[e, 0] + nodes[e, 1] - p)
    return split_side(a, b, neighbours)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--events", type=int, default=220)
    args = ap.parse_args()
    from tdem.backend import init_taichi
    init_taichi("cpu")
    from tdem.prediction import Predictor
    from tdem.run import prepare
    from tdem.studies.variants import parse, plate
    pipe = prepare(parse(plate((args.cells, args.cells), max_events=10 ** 6),
                         ROOT / "out/bench/connectivity.toml"))
    pred = Predictor(pipe.model, pipe.dofmap)
    nodes = pipe.lattice.beam_nodes
    new, old, event = [], [], []
    for k in range(args.events):
        t = time.perf_counter()
        try:
            ev = pred.step()
        except StopIteration:
            break
        event.append(time.perf_counter() - t)
        a, b = (int(x) for x in nodes[ev.beam])
        t = time.perf_counter()
        r_new = pred.side(a, b)
        new.append(time.perf_counter() - t)
        t = time.perf_counter()
        r_old = per_edge(pred, a, b)
        old.append(time.perf_counter() - t)
        if (r_new is None) != (r_old is None) or (r_new is not None and not np.array_equal(r_new, r_old)):
            raise SystemExit(f"the two searches disagree after event {k + 1}")
    skip = min(20, len(event) // 2)
    new, old, event = new[skip:], old[skip:], event[skip:]
    ms = lambda xs, f: 1e3 * f(xs)  # noqa: E731
    line = (f"2D {args.cells} x {args.cells} plate, events {skip + 1}-{skip + len(event)}: search "
            f"median {ms(new, statistics.median):.3f} ms (per-edge {ms(old, statistics.median):.3f}), "
            f"mean {ms(new, statistics.mean):.3f} ms (per-edge {ms(old, statistics.mean):.3f}); "
            f"event (with the search) median {ms(event, statistics.median):.3f} ms, mean "
            f"{ms(event, statistics.mean):.3f} ms; same results")
    print(line)
    from tdem.studies.report import machine, machine_line, replace_section
    text = "\n".join([
        "## The connectivity check after a break", "",
        f"`.venv/bin/python tools/bench/bench_connectivity.py --cells {args.cells} --events {args.events}` "
        f"({time.strftime('%Y-%m-%d %H:%M')}). {machine_line(machine(ROOT))}", "",
        "After each break `Predictor._side` searches, from both ends of the broken beam, whether "
        "they are still linked, growing the smaller side. A loop over a particle's beams with one "
        "numpy scalar test per beam, against an IntEnum (the *per-edge* form), makes numpy ask "
        "the enum for its array protocol on every test: a profile of a cracked 2D plate counted "
        "1.7 million enum attribute lookups in 200 events (cProfile inflates such calls; the "
        "times below are without it). `Predictor._side` filters a particle's beams in one array "
        "operation and compares with a plain int, in the same order (the same searches, the same "
        "results: the tool checks every event, and the shipped scenes are bitwise identical "
        "either way), and takes the particle at the other end of each of its beams from a table "
        "made once (`BeamKernels.other`): one slice and one mask a particle. Both forms timed on "
        "the same states after each event:", "",
        f"- {line}."])
    replace_section(ROOT / "docs/performance.md", text, "connectivity")
    return 0


if __name__ == "__main__":
    sys.exit(main())
