#!/usr/bin/env python
"""Structural validation of tdem: the Mivelaz tie and the Pera three-point bending beam.

Runs the full scenes (``tdem run``, in parallel, niced; tdem.studies.batch), measures them against
engineering references (tdem.studies.structural: transformed section, Eurocode 2, beam theory, code_aster
SSNL119), draws the figures into ``docs/figures/`` (tdem.studies.structural_figures) and rewrites the
marked "structural" sections of ``docs/validation.md`` and ``docs/performance.md`` from
tools/templates/structural*.md.

    .venv/bin/python tools/validate/run_structural.py            # full scenes (tens of minutes on 2 cores)
    .venv/bin/python tools/validate/run_structural.py --quick    # reduced scenes, out/structural-quick only

Finished runs in ``out/structural/<scene>/`` are reused when their checkpoint belongs to the same
scene file (``--rerun`` forces fresh runs); an interrupted run is continued with ``--resume``
(identical to an uninterrupted one, docs/user-guide.md). ``--tie-max-events``/``--beam-max-events``
cap the runs (the caps used are written into the docs).
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

from tdem import references  # noqa: E402
from tdem.studies import report, structural, structural_figures as sf  # noqa: E402
from tdem.studies.batch import ensure_runs  # noqa: E402
from tdem.metrics import THROUGH_FRACTION  # noqa: E402
from tdem.scene import load_scene  # noqa: E402
from tdem.studies.variants import bar_variant_file  # noqa: E402

TEMPLATES = ROOT / "tools" / "templates"
TIE_SCENE, TIE_SMALL = ROOT / "scenes/mivelaz_tie.toml", ROOT / "scenes/mivelaz_tie_small.toml"
TIE_PARALLEL = ROOT / "scenes/mivelaz_tie_parallel.toml"     # link = "parallel" on every bar
BEAM_SCENE, BEAM_SMALL = ROOT / "scenes/pera_3pb.toml", ROOT / "scenes/pera_3pb_small.toml"


def init_taichi() -> None:
    from tdem.backend import init_taichi
    init_taichi("cpu")


def jobs_of(args, base: Path) -> list[tuple]:
    """(name, scene, out, cap) of the three runs: tie, tie with link = "parallel", beam."""
    tie, beam = (TIE_SMALL, BEAM_SMALL) if args.quick else (TIE_SCENE, BEAM_SCENE)
    tiep = bar_variant_file(TIE_SMALL, base / "mivelaz_tie_parallel_small.toml", "parallel",
                            'link = "parallel"') if args.quick else TIE_PARALLEL
    return [(name, scene, base / load_scene(scene).name, cap) for name, scene, cap in
            (("tie", tie, args.tie_max_events), ("tie_parallel", tiep, args.tie_max_events),
             ("beam", beam, args.beam_max_events))]


def analyses(jobs: list[tuple], work: Path) -> dict:
    """{name: results} of tdem.studies.structural for the three runs."""
    out = {}
    for name, scene, run, _ in jobs:
        print(f"{name}: analysis", flush=True)
        fn = structural.beam_analysis if name == "beam" else structural.tie_analysis
        out[name] = fn(run, scene, work) | {"scene": str(scene.relative_to(ROOT))}
    return out


def figures(jobs: list[tuple], res: dict, figdir: Path) -> dict:
    """Every figure of the section: {figure key of the template: file name}."""
    from tdem.render import render_run
    runs = {name: run for name, _, run, _ in jobs}
    figdir.mkdir(parents=True, exist_ok=True)
    tie = sf.tie_figures(runs["tie"], res["tie"], figdir, "tie", "Mivelaz tie")
    tiep = sf.tie_figures(runs["tie_parallel"], res["tie_parallel"], figdir, "tie_parallel",
                          'Mivelaz tie, link = "parallel"')
    figs = {"tie_curve": tie["curve"], "tie_stages": tie["stages"], "tiep_curve": tiep["curve"],
            "tiep_stages": tiep["stages"]}
    figs["tie_renders"] = [render_run(runs["tie"], event=e, png=figdir / f"tie_cracks_stage{k + 1}.png")[0].name
                           for k, e in enumerate(res["tie"]["stages"])]
    figs["tie_openings"] = sf.fig_tie_openings(runs["tie"], res["tie"], figdir / "tie_crack_openings.png").name
    return figs | sf.beam_figures(runs["beam"], res["beam"], figdir)


def texts(res: dict, runs: dict, figs: dict, meta: dict) -> tuple[str, str]:
    """The validation and the performance sections, rendered from the templates."""
    values = dict(T=res["tie"], P=res["tie_parallel"], B=res["beam"], runs=runs, figs=figs, meta=meta,
                  S=structural.cracked_section(res["beam"]), F_T=structural.F_T,
                  EC2_K1=references.EC2_K1, EC2_K2=references.EC2_K2, EC2_KT=references.EC2_KT,
                  SSNL119=references.SSNL119, THROUGH_FRACTION=THROUGH_FRACTION)
    return (report.render(TEMPLATES / "structural.md", **values),
            report.render(TEMPLATES / "structural_performance.md", meta=meta))


def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="reduced scenes; writes out/structural-quick only")
    ap.add_argument("--rerun", action="store_true", help="run again even if a finished run exists")
    ap.add_argument("--tie-max-events", type=int)
    ap.add_argument("--beam-max-events", type=int)
    ap.add_argument("--run-notes", default="", help="text added to both docs sections (how the runs "
                    "were actually made: caps, interruptions, wall times measured outside)")
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stdout)
    logging.getLogger("tdem").setLevel(logging.WARNING)
    logging.getLogger("tdem.studies.batch").setLevel(logging.INFO)
    t_start = time.perf_counter()
    os.nice(10)
    base = ROOT / ("out/structural-quick" if args.quick else "out/structural")
    figdir = base / "figures" if args.quick else ROOT / "docs/figures"
    base.mkdir(parents=True, exist_ok=True)
    jobs = jobs_of(args, base)
    runs = ensure_runs(jobs, args.rerun, ROOT)
    t_analysis = time.perf_counter()
    init_taichi()
    res = analyses(jobs, base / "work")
    print("figures", flush=True)
    figs = figures(jobs, res, figdir)
    meta = {"command": ".venv/bin/python tools/validate/run_structural.py" + (" --quick" if args.quick else ""),
            "machine": report.cpu_line(report.machine()), "runs": runs, "notes": args.run_notes,
            "summaries": {n: json.loads((o / "summary.json").read_text()) for n, _, o, _ in jobs},
            "wall": time.perf_counter() - t_analysis, "load": " ".join(f"{x:.1f}" for x in os.getloadavg())}
    val, perf = texts(res, runs, figs, meta)
    (base / "results.json").write_text(json.dumps(res, indent=1, default=_json))
    if args.quick:
        (base / "validation_section.md").write_text(val.strip("\n") + "\n")
        (base / "performance_section.md").write_text(perf.strip("\n") + "\n")
        print(f"wrote {base.relative_to(ROOT)}/validation_section.md (docs untouched)")
    else:
        report.replace_section(ROOT / "docs/validation.md", val, "structural")
        report.replace_section(ROOT / "docs/performance.md", perf, "structural")
        print("wrote docs/validation.md and docs/performance.md (structural sections)")
    print(f"total wall time {time.perf_counter() - t_start:.0f} s")
    return 0


def _json(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


if __name__ == "__main__":
    sys.exit(main())
