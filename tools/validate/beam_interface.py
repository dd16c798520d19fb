#!/usr/bin/env python
"""Effect of the bars' interface rotation threshold on the full Pera beam (docs/model.md, section 8:
"Interface theta_cr for the rebars is not given in the paper: expose it, default to theta_cr,
and report its effect").

Runs ``scenes/pera_3pb.toml`` with ``theta_cr_interface`` = factor x theta_cr on every bar (the
factor-1 run is the scene itself, shared with tools/validate/run_structural.py), and writes the peak, the
deflection at the peak, how the run ended and how much of the breaking happened in interface
beams into the marked "interface" section of ``docs/validation.md``, with a figure.

    .venv/bin/python tools/validate/beam_interface.py                 # factors 1, 2, 10 (about 15 min each)
    .venv/bin/python tools/validate/beam_interface.py --factors 1 4

Finished runs in ``out/structural/`` are reused when their checkpoint belongs to the same scene
file; variant scene files are written next to them.
"""
from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

from tdem.studies import report  # noqa: E402
from tdem.studies.batch import ensure_runs  # noqa: E402
from tdem.scene import load_scene  # noqa: E402
from tdem.studies.structural import interface_breaks  # noqa: E402
from tdem.studies.structural_figures import fig_interface  # noqa: E402
from tdem.studies.variants import bar_variant_file  # noqa: E402

BASE = ROOT / "out/structural"
BEAM_SCENE = ROOT / "scenes/pera_3pb.toml"


def variant_file(factor: float) -> Path:
    """The beam scene with theta_cr_interface = factor x theta_cr on every bar (factor 1: the
    scene file itself)."""
    if factor == 1:
        return BEAM_SCENE
    theta = load_scene(BEAM_SCENE).concrete.theta_cr
    tag = f"{factor:g}".replace(".", "p")
    return bar_variant_file(BEAM_SCENE, BASE / f"pera_3pb_interface_x{tag}.toml", f"interface-x{tag}",
                            f"theta_cr_interface = {factor * theta:.6g}")


def text(rows: list[dict], runs: dict, png: str, command: str, seconds: float) -> str:
    spread = max((abs(r["F_peak"] / rows[0]["F_peak"] - 1) for r in rows[1:]), default=0) * 100
    return report.render(ROOT / "tools/templates/interface.md", rows=rows, runs=runs, png=png,
                         command=command, seconds=seconds, spread=spread,
                         machine=report.cpu_line(report.machine()))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--factors", type=float, nargs="+", default=[1.0, 2.0, 10.0])
    ap.add_argument("--rerun", action="store_true")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stdout)
    factors = sorted(set(args.factors) | {1.0})
    paths = {f: variant_file(f) for f in factors}
    outs = {f: BASE / load_scene(p).name for f, p in paths.items()}
    info = ensure_runs([(f"x{f:g}", paths[f], outs[f], None) for f in factors], args.rerun, ROOT)
    t = time.perf_counter()
    from tdem.backend import init_taichi
    init_taichi("cpu")
    rows = [{"factor": f} | interface_breaks(outs[f], paths[f]) | {"scene": str(paths[f].relative_to(ROOT))}
            for f in factors]
    png = fig_interface(outs, rows, ROOT / "docs/figures/beam_interface.png").name
    cmd = ".venv/bin/python tools/validate/beam_interface.py" + (
        "" if factors == [1.0, 2.0, 10.0] else " --factors " + " ".join(f"{f:g}" for f in factors))
    runs = {f: info[f"x{f:g}"] for f in factors}
    report.replace_section(ROOT / "docs/validation.md", text(rows, runs, png, cmd, time.perf_counter() - t),
                           "interface")
    (BASE / "interface.json").write_text(json.dumps(rows, indent=1))
    print("wrote docs/validation.md (interface section)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
