#!/usr/bin/env python
"""The paper's Tables 1 and 2 (remeshing around rebars) and the E/nu calibration, over seeds.

    nice -n 10 .venv/bin/python tools/validate/validate_tables.py [--seeds N] [--quick]

Writes the section between ``<!-- tables:begin -->`` and ``<!-- tables:end -->`` of
docs/validation.md (only that section; the rest of the file is left as it is).

1. Tables 1 (2D, 128^2, E_b = 40 GPa, alpha = 0.85) and 2 (3D, 20^3, E_b = 48 GPa, alpha = 0.77):
   every variant scene (reference and rebar meshes, ``steel = false``: only the mesh changes) is
   homogenized for seeds 1..N; mean and sd per variant, and the change of each variant against the
   reference mesh of the same seed (paired difference, in %), beside the paper's figures.
2. ``tdem.calibrate.calibrate`` for the paper's E and nu (2D on 128^2, 3D on 15^3), then the
   reference rows recomputed with the calibrated E_b and alpha over the same seeds.

Each column is one ``tdem sweep`` (tdem.sweep.run_sweep, 2 workers) of a variant scene written to
out/validate_tables/variants/, whose folder in out/validate_tables/sweeps/ holds the per-seed runs:
an interrupted run resumes where it stopped (``--fresh`` starts over); the calibrations are
cached in out/validate_tables/results.json. ``--quick`` is a smoke test on small
lattices with 2 seeds; it writes out/validate_tables/quick.md unless ``--doc`` is given.
"""
from __future__ import annotations

import argparse
import datetime as dt
import logging
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

from tdem.studies import report, tables  # noqa: E402
from tdem.studies.tables import PAPER, TARGET  # noqa: E402

TOOL = "nice -n 10 .venv/bin/python tools/validate/validate_tables.py"
log = logging.getLogger("tdem.studies.tables").info


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5, help="seeds 1..N (default 5, at least 2)")
    ap.add_argument("--quick", action="store_true", help="smoke test: small lattices, 2 seeds")
    ap.add_argument("--doc", type=Path, help="document to write (default docs/validation.md; "
                                             "--quick: out/validate_tables/quick.md)")
    ap.add_argument("--cal-cells-3d", type=int, default=15, help="3D calibration sample (default 15)")
    ap.add_argument("--fresh", action="store_true", help="ignore the cache of earlier runs")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="[%(asctime)s] %(message)s",
                        datefmt="%H:%M:%S")
    logging.getLogger("tdem").setLevel(logging.WARNING)
    logging.getLogger("tdem.studies.tables").setLevel(logging.INFO)
    if args.seeds < 2:
        ap.error("--seeds must be at least 2 (an sd is reported)")
    t_start = time.perf_counter()
    os.chdir(ROOT)
    from tdem.backend import init_taichi
    init_taichi("cpu")

    if args.quick:
        seeds = [1, 2] if args.seeds == 5 else list(range(1, args.seeds + 1))
        cells = {2: 32, 3: 8}
        cal_cells = {2: 32, 3: 6}
        doc = args.doc or ROOT / "out/validate_tables/quick.md"
    else:
        seeds = list(range(1, args.seeds + 1))
        cells = {2: PAPER[2]["cells"], 3: PAPER[3]["cells"]}
        cal_cells = {2: 128, 3: args.cal_cells_3d}
        doc = args.doc or ROOT / "docs/validation.md"
    extra = "".join([f" --seeds {args.seeds}" if args.seeds != 5 else "",
                     " --quick" if args.quick else "",
                     f" --cal-cells-3d {args.cal_cells_3d}" if args.cal_cells_3d != 15 else ""])
    runner = tables.Runner(ROOT / "out/validate_tables" / ("quick.json" if args.quick else "results.json"),
                    args.fresh)

    res = {}
    for dim in (2, 3):
        p = PAPER[dim]
        res[dim] = {}
        for s in p["scenes"]:
            log(f"{p['title']}: {s}, {cells[dim]}^{dim}, seeds {seeds}")
            res[dim][s] = runner.homogenize(ROOT / f"scenes/table{dim - 1}_{s}.toml", seeds, cells[dim],
                                            p["E_b"], p["alpha"])
    cal, res_cal = {}, {}
    for dim in (2, 3):
        e, nu = TARGET[dim]
        log(f"calibrate {dim}D: E = {e:.4g}, nu = {nu}, {cal_cells[dim]}^{dim}, seed 1")
        cal[dim] = runner.calibrate(dim, e, nu, cal_cells[dim], 1)
        if "error" not in cal[dim]:
            log(f"{PAPER[dim]['title']} reference with the calibrated parameters")
            res_cal[dim] = runner.homogenize(ROOT / f"scenes/table{dim - 1}_reference.toml", seeds,
                                             cells[dim], cal[dim]["E_b"], cal[dim]["alpha"])

    wall = time.perf_counter() - t_start
    compute = sum(v["seconds"] for v in runner.used.values())
    cpu = [v["cpu_seconds"] for v in runner.used.values() if "cpu_seconds" in v]
    loads = [v["loadavg"] for v in runner.used.values() if "loadavg" in v]
    n_used = len(runner.used)
    timing = f"computing the {n_used} results took {compute / 60:.1f} min (sum of the per-result wall times"
    if cpu:
        timing += (f"; {sum(cpu) / 60:.1f} min of CPU over the {len(cpu)} results where recorded, "
                   f"load average {min(loads):.1f}-{max(loads):.1f} from other jobs on the shared cores")
    timing += f"); this invocation took {wall / 60:.1f} min"
    if runner.computed < n_used:
        timing += (f" and read {n_used - runner.computed} of the {n_used} results from the cache "
                   f"out/validate_tables/ (`--fresh` recomputes them)")
    nums = {dim: tables.table_numbers(dim, res[dim], seeds) for dim in (2, 3)}
    calnums = tables.calibration_numbers(cal, res_cal, seeds)
    info = report.machine()
    body = report.render(ROOT / "tools/templates/tables.md", PAPER=PAPER, TARGET=tables.TARGET, nums=nums,
                         cal=calnums, raw_cal=cal, I=tables.interpretation_facts(nums, calnums), cells=cells,
                         cal_cells=cal_cells, seeds=seeds, tool=TOOL, extra=extra, quick=args.quick,
                         machine=f"{info['model']}, {info['cpus']} cores", python=info["versions"]["python"],
                         date=dt.date.today().isoformat(), timing=timing, cache_name=runner.cache_path.name)
    report.replace_section(doc, body.rstrip(), "tables")
    log(f"wrote {doc.relative_to(ROOT) if doc.is_relative_to(ROOT) else doc}; wall {wall / 60:.1f} min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
