#!/usr/bin/env python
"""Speed against error: every knob that buys speed, measured against the error it costs.

    .venv/bin/python tools/bench/speed_vs_error.py            # the full study (11.5 min on 2 idle cores)
    .venv/bin/python tools/bench/speed_vs_error.py --quick    # a smoke run (~1 min)
    .venv/bin/python tools/bench/speed_vs_error.py --report-only   # rewrite the report from results.json

The full study writes docs/speed-vs-error.md and docs/figures/speed/*.png; the run folders and
every number (results.json) go to out/speed_vs_error/. --quick writes its report, figures and
runs under out/speed_vs_error_quick/ (it never overwrites the docs).

Knobs: lattice density (against a fine reference, several seeds), criterion (exact against
inverse-P), refactorization policy (residual_tol, refactor_every; against refactor_every = 1),
batched breaking (batch_tolerance). Every ratio of wall times is measured in the same process,
runs interleaved, the minimum over repeats kept (the machine is shared).

The study is tdem.studies.knobs, its error metrics tdem.metrics (tests/test_knobs.py uses the same
definitions), its figures tdem.studies.knob_figures; the report is tools/templates/speed_vs_error.md.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

from tdem.studies import knob_figures, knobs, report as reports  # noqa: E402
from tdem.metrics import GRID  # noqa: E402


def machine() -> dict:
    """The machine, versions and commit in the keys of results.json."""
    m = reports.machine(ROOT)
    v = m["versions"]
    return {"cpu": m["model"], "cores": m["cpus"], "load_start": m["loadavg_start"][0],
            "python": v["python"], "numpy": v["numpy"], "scipy": v["scipy"], "commit": m["commit"],
            "tdem_dirty": m["tdem_dirty"], "date": m["date"]}


def report(R: dict, files: dict, doc: Path, quick: bool) -> str:
    """docs/speed-vs-error.md from the study ``R`` and its figures ``files``."""
    fig = {k: os.path.relpath(v, doc.parent) for k, v in files.items()}
    return reports.render(ROOT / "tools/templates/speed_vs_error.md", R=R, C=R["conclusions"], m=R["machine"],
                          F=knobs.report_facts(R), fig=fig, pc=knobs.percent, fs=knobs.seconds,
                          ok=knobs.within, DELTAS=knobs.DELTAS, GRID=GRID, TEST_CELLS=knobs.TEST_CELLS,
                          quick=quick)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a smoke run: small sizes, out/ only")
    ap.add_argument("--out", type=Path, default=None, help="run folders and results.json")
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite the report and figures from the results.json of a previous run")
    args = ap.parse_args(argv)
    quick = args.quick
    base = args.out or (ROOT / "out" / ("speed_vs_error_quick" if quick else "speed_vs_error"))
    doc = base / "speed-vs-error.md" if quick else ROOT / "docs" / "speed-vs-error.md"
    figdir = base / "figures" if quick else ROOT / "docs" / "figures" / "speed"
    base.mkdir(parents=True, exist_ok=True)
    if args.report_only:
        R = json.loads((base / "results.json").read_text())
        R["conclusions"] = knobs.conclusions(R)
        doc.write_text(report(R, knob_figures.figures(R, figdir), doc, quick))
        print(f"rewrote {doc} from {base / 'results.json'}")
        return 0
    from tdem.backend import init_taichi
    init_taichi("cpu")
    # import every module used now: others edit tdem/ while the study runs, and a module
    # imported late could come from another version than those already loaded
    import tdem.cracks, tdem.homogenize, tdem.io, tdem.run, tdem.scene  # noqa: F401,E401
    import logging
    logging.getLogger("tdem").setLevel(logging.ERROR)
    t0 = time.perf_counter()

    def log(msg):
        print(f"[{time.perf_counter() - t0:7.1f} s] {msg}", flush=True)

    R = {"machine": machine(), "quick": quick}
    cases = knobs.scene_cases(quick, ROOT / "scenes")
    log("warm-up")
    knobs.warm_up(base / "warmup", log)
    log("batching and criterion")
    exact_runs: dict = {}
    R["batch"] = knobs.batch_and_criterion(base / "batch", cases, quick, log, exact_runs)
    log("seed scatter and a 1 % perturbation")
    R["seeds"] = knobs.seed_scatter(base / "seeds", cases, (1, 2, 3), log, exact_runs)
    exact_runs.clear()
    log("inverse-P scaling")
    R["scaling"] = knobs.inverse_p_scaling(base, cases, log)
    log("refactorization")
    R["refactor"] = knobs.refactor_study(base / "refactor", cases, quick, log)
    log("density")
    if quick:
        R["density"] = knobs.density_study(base / "density", (10, 20), 40, (1, 2), (1, 2), log)
    else:
        R["density"] = knobs.density_study(base / "density", (10, 15, 20, 30, 40, 60, 80, 120), 160,
                                     (1, 2, 3, 4, 5, 6), (1, 2, 3, 4), log)
    R["max_residual_all"] = max(
        [r["exact"]["max_residual"] for r in R["batch"].values()] +
        [c["max_residual"] for r in R["batch"].values() for c in r["variants"].values()] +
        [d["max_residual"] for r in R["refactor"].values() for d in r["variants"].values()] +
        [r["max_residual"] for r in R["density"]["rows"]])
    R["conclusions"] = knobs.conclusions(R)
    R["machine"]["load_end"] = os.getloadavg()[0]
    end = machine()
    R["machine"]["commit_end"], R["machine"]["tdem_dirty_end"] = end["commit"], end["tdem_dirty"]
    R["total_s"] = time.perf_counter() - t0
    files = knob_figures.figures(R, figdir)
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(report(R, files, doc, quick))
    with open(base / "results.json", "w") as fh:
        json.dump(R, fh, indent=1, default=_json)
    log(f"wrote {doc} and {base / 'results.json'}")
    return 0


def _json(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, tuple):
        return list(o)
    return str(o)


if __name__ == "__main__":
    sys.exit(main())
