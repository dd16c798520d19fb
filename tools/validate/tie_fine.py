"""The Mivelaz tie member on a finer mesh: scenes/mivelaz_tie_fine.toml (75 x 15 x 6 cells, the
paper's 15 particles per metre) beside the member scene's 60 x 12 x 5 at the same seed, against
Eurocode 2 and Model Code 2010, then both meshes over more seeds to 1 per mille; writes the
"tie-fine" section of docs/validation.md (tools/templates/tie_fine.md).

    nice .venv/bin/python tools/validate/tie_fine.py --seeds 2-7   # runs what is not done: about 1 h

The coarse run is scenes/mivelaz_tie_member.toml with snapshots every 100 events and no VTU or
pictures (the same physics, byte for byte); finished runs in out/members/ are reused. The other
seeds of the fine mesh run with `tdem sweep` of the scene stopped at 5.2 mm (1.04 per mille: the
same events as the full scene up to there), into out/members/tie-fine-sweep/; the coarse mesh's
seeds are tools/validate/tie_cracks.py's (out/tie-sweep/, run that first). The crack measures are
tdem.studies.members.tie_seed, as for the tie over seeds.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

from tdem import metrics  # noqa: E402
from tdem.studies import members  # noqa: E402
from tdem.studies.batch import ensure_runs  # noqa: E402
from tdem.studies.report import machine, machine_line, render, replace_section  # noqa: E402
from tdem.results import read_summary  # noqa: E402
from tdem.scene import load_scene  # noqa: E402
from tdem.sweep import parse_seeds, run_sweep  # noqa: E402
from tdem.studies.variants import snapshot_variant  # noqa: E402

E_C, F_T = 32e9, 2.6e6          # scenes/concrete/mivelaz_3d.toml, as measured by tdem calibrate
OUT = ROOT / "out" / "members"
FINE = ROOT / "scenes" / "mivelaz_tie_fine.toml"
STOP, STOP_TO_1 = "stop_displacement = 0.0075\n", "stop_displacement = 0.0052\n"
STRAINS = (0.5e-3, 1.0e-3)


def fine_to_one_per_mille() -> Path:
    """The fine scene stopped at 5.2 mm (its other lines unchanged, so its events are the full
    scene's up to there)."""
    text = FINE.read_text()
    assert text.count(STOP) == 1, "scenes/mivelaz_tie_fine.toml: its stop_displacement moved"
    dst = OUT / "tie_fine_to1.toml"
    if not dst.is_file() or dst.read_text() != text.replace(STOP, STOP_TO_1):
        dst.write_text(text.replace(STOP, STOP_TO_1))
    return dst


def over_seeds(numbers: list[int], seed1: Path) -> dict:
    """Both meshes over the seeds: {"fine": [...], "coarse": [...]} of tie_seed at STRAINS."""
    res = run_sweep(fine_to_one_per_mille(), numbers, OUT / "tie-fine-sweep", workers=2)
    if res.failed:
        raise SystemExit(f"error: seeds failed: {res.failed}")
    fine_ref = members.tie_references(load_scene(FINE), E_C, F_T)
    coarse_dirs = [ROOT / "out" / "tie-sweep" / f"seed-{n}" for n in [1] + numbers]
    missing = [str(d) for d in coarse_dirs if not (d / "summary.json").is_file()]
    if missing:
        raise SystemExit(f"error: run tools/validate/tie_cracks.py first (missing {missing})")
    coarse_ref = members.tie_references(load_scene(ROOT / "scenes" / "mivelaz_tie_member.toml"), E_C, F_T)
    fine_dirs = [seed1] + [OUT / "tie-fine-sweep" / f"seed-{n}" for n in numbers]
    return {"seeds": [1] + numbers, "ref": fine_ref,
            "fine": [members.tie_seed(d, fine_ref, STRAINS) for d in fine_dirs],
            "coarse": [members.tie_seed(d, coarse_ref, STRAINS) for d in coarse_dirs],
            "fine_runs": [read_summary(d) for d in fine_dirs[1:]]}


def seed_stats(seeds: dict) -> dict:
    """Per mesh, the (mean, sd) over the seeds of first cracking (N) and, per stage, of the
    crack count, spacings (m), largest width (m) and largest width over EC2's w_k."""
    def of(runs):
        stages = [{k: metrics.mean_sd([r["stages"][i][k] for r in runs])
                   for k in ("strain", "n", "s_mean", "s_max", "w_max", "w_k")}
                  | {"ratio": metrics.mean_sd([r["stages"][i]["w_max"] / r["stages"][i]["w_k"] for r in runs])}
                  for i in range(len(STRAINS))]
        return {"F_cr": metrics.mean_sd([r["F_cr"] for r in runs]), "stages": stages}
    runs = seeds["fine_runs"]
    return {"fine": of(seeds["fine"]), "coarse": of(seeds["coarse"]),
            "events": metrics.mean_sd([r["events"] for r in runs]),
            "per_event": metrics.mean_sd([r["seconds_per_event"] for r in runs])}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="2-7", help="fine-mesh seeds besides 1 (tdem sweep)")
    args = p.parse_args()
    t0 = time.perf_counter()
    coarse = snapshot_variant(ROOT / "scenes" / "mivelaz_tie_member.toml", OUT / "tie_member_every100.toml", 100)
    jobs = [("60 x 12 x 5", coarse, OUT / "tie-member", None),
            ("75 x 15 x 6", FINE, OUT / "tie-fine", None)]
    info = ensure_runs(jobs, rerun=False, root=ROOT)
    rows = []
    for name, scene_path, out, _ in jobs:
        scene = load_scene(scene_path)
        ref = members.tie_references(scene, E_C, F_T)
        cells = scene.lattice.cells
        rows.append({"name": name, "cells": cells, "per_m": cells[0] / scene.geometry.box[0], "ref": ref,
                     "seed": members.tie_seed(out, ref), "summary": read_summary(out), "cmd": info[name][0]})
    seeds = over_seeds(parse_seeds(args.seeds), OUT / "tie-fine")
    text = render(ROOT / "tools" / "templates" / "tie_fine.md", rows=rows, machine=machine_line(machine(ROOT)),
                  cmd=f"nice .venv/bin/python tools/validate/tie_fine.py --seeds {args.seeds}",
                  wall=time.perf_counter() - t0, seeds=seeds, stats=seed_stats(seeds))
    replace_section(ROOT / "docs" / "validation.md", text, "tie-fine")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
