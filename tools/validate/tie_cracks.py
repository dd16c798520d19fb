"""The Mivelaz tie member's cracks over seeds against Eurocode 2 and Model Code 2010: runs
scenes/mivelaz_tie_member.toml once per seed with `tdem sweep` (snapshots every 50 events, no
VTU or pictures: the physics and the curves are the scene's, byte for byte), then writes the
"tie-cracks" section of docs/validation.md (tools/templates/tie_cracks.md) and
docs/figures/tie_spacing_hist.png.

    nice .venv/bin/python tools/validate/tie_cracks.py --seeds 1-5 --workers 2   # about 40 min, 2 shared cores

A rerun skips the finished seeds (the sweep's own rule). The analysis is tdem.studies.members.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

from tdem.studies import members  # noqa: E402
from tdem.backend import init_taichi  # noqa: E402
from tdem.studies.report import render, replace_section  # noqa: E402
from tdem.results import read_summary  # noqa: E402
from tdem.scene import load_scene  # noqa: E402
from tdem.sweep import parse_seeds, run_sweep  # noqa: E402
from tdem.studies.variants import snapshot_variant  # noqa: E402

SCENE, FIG = ROOT / "scenes" / "mivelaz_tie_member.toml", ROOT / "docs" / "figures" / "tie_spacing_hist.png"
E_C, F_T = 32e9, 2.6e6          # scenes/concrete/mivelaz_3d.toml, as measured by tdem calibrate


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="1-5")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default=str(ROOT / "out" / "tie-sweep"))
    args, t0 = p.parse_args(), time.perf_counter()
    numbers = parse_seeds(args.seeds)
    scene_path = snapshot_variant(SCENE, ROOT / "out" / "tie_member_cracks.toml", 50)
    res = run_sweep(scene_path, numbers, args.out, workers=args.workers)
    if res.failed:
        return print(f"error: seeds failed: {res.failed}", file=sys.stderr) or 1
    ref = members.tie_references(load_scene(scene_path), E_C, F_T)
    dirs = [Path(args.out) / f"seed-{n}" for n in numbers]
    seeds = [members.tie_seed(d, ref, scene=load_scene(scene_path)) for d in dirs]
    members.spacing_histogram(seeds, ref, 2, FIG, ref["L"] / 60)
    summaries = [read_summary(d) for d in dirs]
    init_taichi("cpu")
    plain = [{"seed": n, **members.plain_cracking(scene_path, n, Path(args.out).parent / "tie-plain")}
             for n in numbers[:2]]
    cmd = f"nice .venv/bin/python tools/validate/tie_cracks.py --seeds {args.seeds} --workers {args.workers}"
    out = render(ROOT / "tools" / "templates" / "tie_cracks.md", ref=ref, numbers=numbers, seeds=seeds,
                 stages=members.stage_stats(seeds), k=members.tie_mechanisms(seeds, plain), plain=plain,
                 runs=members.run_stats(summaries), fig=FIG.name, cmd=cmd, wall=time.perf_counter() - t0)
    replace_section(ROOT / "docs" / "validation.md", out, "tie-cracks")
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
