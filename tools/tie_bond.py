"""Why the Mivelaz tie member's cracks are too wide: its bars have no slip. Reads the seeds of
tools/tie_cracks.py (out/tie-sweep/, run that first) at 1 per mille and, layer by layer through
the thickness, how far every cell's concrete is stretched (tdem.members.tie_bond), then runs the
scene with contact on closed cracks (`analysis.contact = "axial"`) on a few seeds to 1.04 per
mille with `tdem sweep` (out/tie-contact/) beside the same seeds without; writes the "tie-bond"
section of docs/validation.md (tools/templates/tie_bond.md).

    nice .venv/bin/python tools/tie_bond.py --seeds 1-10 --contact-seeds 1-4   # about 15 min

A rerun skips the finished seeds (the sweep's own rule).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tdem import members, metrics  # noqa: E402
from tdem.report import machine, machine_line, render, replace_section  # noqa: E402
from tdem.results import read_summary  # noqa: E402
from tdem.scene import load_scene  # noqa: E402
from tdem.sweep import parse_seeds, run_sweep  # noqa: E402

E_C, F_T = 32e9, 2.6e6          # scenes/concrete/mivelaz_3d.toml, as measured by tdem calibrate
SCENE = ROOT / "out" / "tie_member_cracks.toml"      # tools/tie_cracks.py's variant (every 50 events)
STOP, STOP_TO_1 = "stop_displacement = 0.0075\n", "stop_displacement = 0.0052\ncontact = \"axial\"\n"


def contact_variant() -> Path:
    """tools/tie_cracks.py's scene with contact on closed cracks, stopped at 5.2 mm."""
    text = SCENE.read_text()
    assert text.count(STOP) == 1 and text.count('name = "mivelaz-tie-member"') == 1, f"{SCENE}: changed"
    text = text.replace(STOP, STOP_TO_1).replace('name = "mivelaz-tie-member"', 'name = "tie-contact"')
    dst = ROOT / "out" / "tie_contact.toml"
    if not dst.is_file() or dst.read_text() != text:
        dst.write_text(text)
    return dst


def per_seed(dirs: list[Path], ref: dict) -> list[dict]:
    """tie_seed at 1 per mille (first cracking, cracks, spacing, widths, k_t) per run folder."""
    return [members.tie_seed(d, ref, (1.0e-3,)) for d in dirs]


def summary(runs: list[dict]) -> dict:
    """(mean, sd) over the seeds of first cracking (N), cracks, mean spacing (m), w_max / w_k, k_t."""
    at = [r["stages"][0] for r in runs]
    return {"F_cr": metrics.mean_sd([r["F_cr"] for r in runs]), "n": metrics.mean_sd([m["n"] for m in at]),
            "s_mean": metrics.mean_sd([m["s_mean"] for m in at]),
            "ratio": metrics.mean_sd([m["w_max"] / m["w_k"] for m in at]),
            "k_t": metrics.mean_sd([m["k_t"] for m in at])}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="1-10", help="seeds of out/tie-sweep/ to read")
    p.add_argument("--contact-seeds", default="1-4", help="seeds to run with contact")
    args, t0 = p.parse_args(), time.perf_counter()
    numbers, with_contact = parse_seeds(args.seeds), parse_seeds(args.contact_seeds)
    dirs = [ROOT / "out" / "tie-sweep" / f"seed-{n}" for n in numbers]
    missing = [str(d) for d in dirs if not (d / "summary.json").is_file()]
    if missing:
        return print(f"error: run tools/tie_cracks.py first (missing {missing})", file=sys.stderr) or 1
    scene = load_scene(SCENE)
    ref = members.tie_references(scene, E_C, F_T)
    eps_cr = scene.concrete.eps_cr
    bond = [members.tie_bond(d, ref, eps_cr) for d in dirs]
    layers = [{k: metrics.mean_sd([b["layers"][i][k] for b in bond]) for k in ("bar", "min", "median", "intact", "jump")}
              | {"min_low": min(b["layers"][i]["min"] for b in bond)} for i in range(len(bond[0]["layers"]))]
    angles = [{"from": math.degrees(math.acos(a["hi"])), "to": math.degrees(math.acos(a["lo"])), "beams": metrics.mean_sd([b["angles"][i]["beams"] for b in bond]),
               "broken": metrics.mean_sd([b["angles"][i]["broken"] for b in bond])}
              for i, a in enumerate(bond[0]["angles"])]
    res = run_sweep(contact_variant(), with_contact, ROOT / "out" / "tie-contact", workers=2)
    if res.failed:
        return print(f"error: seeds failed: {res.failed}", file=sys.stderr) or 1
    on_dirs = [ROOT / "out" / "tie-contact" / f"seed-{n}" for n in with_contact]
    off = summary(per_seed([ROOT / "out" / "tie-sweep" / f"seed-{n}" for n in with_contact], ref))
    on = summary(per_seed(on_dirs, ref))
    every = summary(per_seed(dirs, ref))
    on_runs = [read_summary(d) for d in on_dirs]
    text = render(ROOT / "tools" / "templates" / "tie_bond.md", ref=ref, eps_cr=eps_cr, numbers=numbers,
                  bond=bond, layers=layers, angles=angles, broken=metrics.mean_sd([b["broken"] for b in bond]),
                  contact_seeds=with_contact, off=off, on=on, every=every, runs=members.run_stats(on_runs),
                  per_event=metrics.mean_sd([r["seconds_per_event"] for r in on_runs]),
                  machine=machine_line(machine(ROOT)), wall=time.perf_counter() - t0,
                  cmd=f"nice .venv/bin/python tools/tie_bond.py --seeds {args.seeds} --contact-seeds {args.contact_seeds}")
    replace_section(ROOT / "docs" / "validation.md", text, "tie-bond")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
