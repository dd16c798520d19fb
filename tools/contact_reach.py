#!/usr/bin/env python
"""Compression across closed cracks: what contact = "axial" adds to f_c, and what it costs.

    nice -n 10 .venv/bin/python tools/contact_reach.py [--quick]

Strength tests (tdem.material.run_strength, frictionless platens along x) of the paper's printed
parameters and of the calibrated tables of scenes/concrete/, with contact off and on, on seeds not
used to fit (2D: 40 x 20 cells of 10 mm, seeds 4-6; 3D: 16 x 8 x 8 cells of 33 mm, seed 4). The
two runs of a test follow each other, so their per-event times share the machine's state. Writes
the section between ``<!-- contact:begin -->`` and ``<!-- contact:end -->`` of docs/validation.md
from tools/templates/contact.md; results are cached in out/contact_reach/results.json.
"""
from __future__ import annotations

import argparse
import json
import platform
import string
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
from validate_material import CELL, DROP, HELD_OUT, PRISM, Cache, concrete_of  # noqa: E402

TOOL = "nice -n 10 .venv/bin/python tools/contact_reach.py"
CONCRETES = ("paper", "mivelaz", "c30")


def test(concrete, dim: int, seed: int, mode: str, contact: str) -> dict:
    from tdem.calibrate import prism_sample
    from tdem.material import run_strength
    from tdem.model import build_model
    solid, lat = prism_sample(dim, PRISM[dim], CELL[dim], seed)
    r = run_strength(build_model(lat, concrete), solid, 0, mode, "frictionless", 20000, DROP[mode],
                     contact=contact)
    t = r["timers"]
    return {"peak_stress": r["peak_stress"], "events": r["events"], "stop_reason": r["stop_reason"],
            "seconds": r["seconds"], "floor": t.get("downdate", 0.0) + t.get("solve", 0.0),
            "settle": t.get("contact", 0.0)}


def row(cache: Cache, name: str, dim: int, quick: bool) -> dict:
    c = concrete_of(name, dim, quick)
    seeds = HELD_OUT[:1] if quick or dim == 3 else HELD_OUT
    runs = {(mode, contact): [cache.get(f"{name}|{dim}|{s}|{mode}|{contact}",
                                        lambda s=s, m=mode, k=contact: test(c, dim, s, m, k)) for s in seeds]
            for mode, contact in (("tension", "none"), ("compression", "none"), ("compression", "axial"))}
    mean = {key: float(np.mean([r["peak_stress"] for r in rs])) for key, rs in runs.items()}
    per_event = {key: sum(r["seconds"] for r in rs) / sum(r["events"] for r in rs) for key, rs in runs.items()}
    off, on = runs[("compression", "none")], runs[("compression", "axial")]
    floor = sum(r["floor"] for r in off) / sum(r["events"] for r in off)
    ft, fc0, fc1 = mean[("tension", "none")], mean[("compression", "none")], mean[("compression", "axial")]
    return {"name": name, "dim": dim, "seeds": len(seeds), "ft": ft / 1e6, "fc_off": fc0 / 1e6,
            "fc_on": fc1 / 1e6, "gain": 100 * (fc1 / fc0 - 1), "ratio_off": fc0 / ft, "ratio_on": fc1 / ft,
            "events_off": sum(r["events"] for r in off) // len(off),
            "events_on": sum(r["events"] for r in on) // len(on),
            "event_ratio": per_event[("compression", "axial")] / per_event[("compression", "none")],
            "cost_floor": 100 * (per_event[("compression", "axial")] - per_event[("compression", "none")]) / floor}


def render(rows: list, seconds: float) -> str:
    line = ("| {name} | {dim}D | {seeds} | {ft:.2f} | {fc_off:.1f} | {fc_on:.1f} | {gain:+.1f} % | "
            "{ratio_off:.1f} | {ratio_on:.1f} | {events_off} / {events_on} | {event_ratio:.2f} | {cost_floor:+.0f} % |")
    text = string.Template((ROOT / "tools/templates/contact.md").read_text())
    return text.substitute(command=TOOL, rows="\n".join(line.format(**r) for r in rows),
                           machine=f"{platform.processor() or platform.machine()}, {platform.node()}",
                           minutes=f"{seconds / 60:.1f}")


def replace_section(path: Path, body: str) -> None:
    begin, end = "<!-- contact:begin -->", "<!-- contact:end -->"
    doc = path.read_text()
    if begin in doc:
        doc = doc[:doc.index(begin)] + begin + "\n" + body + doc[doc.index(end):]
    else:
        doc = doc.rstrip() + "\n\n" + begin + "\n" + body + end + "\n"
    path.write_text(doc)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one seed, 2D only, no document")
    args = ap.parse_args()
    from tdem.backend import init_taichi
    init_taichi("cpu")
    t0 = time.perf_counter()
    cache = Cache(ROOT / "out/contact_reach" / ("quick.json" if args.quick else "results.json"))
    rows = [row(cache, name, dim, args.quick) for dim in ((2,) if args.quick else (2, 3)) for name in CONCRETES]
    print(json.dumps(rows, indent=1))
    if not args.quick:
        replace_section(ROOT / "docs/validation.md", render(rows, time.perf_counter() - t0))


if __name__ == "__main__":
    main()
