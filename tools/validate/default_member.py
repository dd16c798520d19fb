"""The default scene as a member: its peak against the hand value of its section, the moment
partition at the peak, and what the supports and the load do to it (two variants of the scene);
writes the "default" section of docs/validation.md (tools/templates/default_member.md) and the
README picture docs/default_cracks.png.

    .venv/bin/python tools/validate/default_member.py            # about 1.5 min on 2 shared cores

The variants change one thing each: "clamped" holds uy on the whole bottom layer of each support
plate (a plate that cannot rotate), "flat load" drives the whole top layer of the load plate.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

from tdem import io, references  # noqa: E402
from tdem.studies import members  # noqa: E402
from tdem.backend import init_taichi  # noqa: E402
from tdem.studies.report import render, replace_section  # noqa: E402
from tdem.results import read_curve, read_lattice, snapshot_files  # noqa: E402
from tdem.run import prepare, run_scene  # noqa: E402
from tdem.scene import bar_area, parse_scene  # noqa: E402

SCENE = ROOT / "tdem" / "scenes" / "default.toml"
B, D, SPAN, PLATE, F_C, F_Y = 0.1, 0.17, 0.96, 0.10, 39e6, 500e6   # the scene's header
A_S = bar_area(0.010)
CUTS = (0.445, 0.5)                                      # just outside the load plate; mid-span


def variant(name: str) -> dict:
    """The shipped scene, or a variant run to 12 mm without the force-drop stop (a transient
    drop of a clamped beam would end it): "pins" (the scene's own supports and load),
    "clamped", "flat load"."""
    d = tomllib.loads(SCENE.read_text())
    if name != "default":
        d["analysis"].pop("stop_force_drop")
        d["analysis"]["stop_displacement"] = 0.012
    if name == "clamped":
        d["support"] = [{"region": {"box": [[0.0, 0.0], [0.04, 0.01]]}, "fix": ["ux", "uy"]},
                        {"region": {"box": [[0.96, 0.0], [1.0, 0.01]]}, "fix": ["uy"]}]
    elif name == "flat load":
        d["load"] = [{"region": {"box": [[0.45, 0.19], [0.55, 0.2]]}, "displacement": {"uy": -1e-4}}]
    return d


def run(name: str, tmp: Path) -> dict:
    sc = parse_scene(variant(name), SCENE)
    t = time.perf_counter()
    s = run_scene(sc, tmp / name.replace(" ", "-"))
    return {**s, "wall": time.perf_counter() - t}


def main() -> int:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()   # no options: --help
    init_taichi("cpu")
    t0 = time.perf_counter()
    hand = references.flexural_load(A_S, F_Y, D, B, F_C, SPAN)
    hand_plate = references.flexural_load(A_S, F_Y, D, B, F_C, SPAN - PLATE)
    with tempfile.TemporaryDirectory() as tmp:
        rows = [(n, run(n, Path(tmp))) for n in ("default", "pins", "clamped", "flat load")]
        out = Path(tmp) / "default"
        last = io.read_npz(snapshot_files(out)[max(snapshot_files(out))])
        first, _ = members.first_yields(read_curve(out), read_lattice(out), last["broken_event"], 0.2)
        shutil.copyfile(Path(tmp) / "default" / "renders" / "cracks_final.png", ROOT / "docs" / "default_cracks.png")
    sc = parse_scene(variant("default"), SCENE)
    p = prepare(sc)
    pk = members.peak_state(p, sc.analysis.max_events, sc.analysis.stop_force_drop)
    parts = [members.moment_partition(p.lattice, p.model.ei, pk["peak"], x) for x in CUTS]
    text = render(ROOT / "tools" / "templates" / "default_member.md", rows=rows, parts=parts, hand=hand,
                  hand_plate=hand_plate, first_yield=first["bottom bar"], A_S=A_S, F_Y=F_Y, F_C=F_C, B=B, D=D,
                  cmd=".venv/bin/python tools/validate/default_member.py", wall=time.perf_counter() - t0)
    replace_section(ROOT / "docs" / "validation.md", text, "default")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
