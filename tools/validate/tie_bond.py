"""Why the Mivelaz tie member's cracks are too wide: its bars have no slip. Reads the seeds of
tools/validate/tie_cracks.py (out/tie-sweep/, run that first) at 1 per mille and, layer by layer through
the thickness, how far every cell's concrete is stretched (tdem.studies.members.tie_bond), then runs the
scene with contact on closed cracks (`analysis.contact = "axial"`, out/tie-contact/) and with
smaller interface rotation thresholds (out/tie-interface-<factor>/) on a few seeds to 1.04 per
mille with `tdem sweep`, beside the same seeds without; writes the "tie-bond"
section of docs/validation.md (tools/templates/tie_bond.md).

    nice .venv/bin/python tools/validate/tie_bond.py --seeds 1-10 --contact-seeds 1-4   # about 30 min

A rerun skips the finished seeds (the sweep's own rule).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

from tdem import metrics  # noqa: E402
from tdem.studies import members  # noqa: E402
from tdem.studies.report import machine, machine_line, render, replace_section  # noqa: E402
from tdem.results import read_summary  # noqa: E402
from tdem.scene import load_scene  # noqa: E402
from tdem.sweep import parse_seeds, run_sweep  # noqa: E402

E_C, F_T = 32e9, 2.6e6          # scenes/concrete/mivelaz_3d.toml, as measured by tdem calibrate
SCENE = ROOT / "out" / "tie_member_cracks.toml"      # tools/validate/tie_cracks.py's variant (every 50 events)
STOP, STOP_TO_1 = "stop_displacement = 0.0075\n", "stop_displacement = 0.0052\n"
NAME = 'name = "mivelaz-tie-member"'
LINK = 'link = "composite"\n'


def variant(tag: str, analysis: str = "", rebar: str = "") -> Path:
    """tools/validate/tie_cracks.py's scene stopped at 5.2 mm (its events up to there unchanged), with
    ``analysis`` lines added to [analysis] and ``rebar`` lines to every [[rebar]]: out/tie_<tag>.toml."""
    text = SCENE.read_text()
    assert text.count(STOP) == 1 and text.count(NAME) == 1 and text.count(LINK) == 24, f"{SCENE}: changed"
    text = text.replace(STOP, STOP_TO_1 + analysis).replace(NAME, f'name = "tie-{tag}"')
    text = text.replace(LINK, LINK + rebar)
    dst = ROOT / "out" / f"tie_{tag}.toml"
    if not dst.is_file() or dst.read_text() != text:
        dst.write_text(text)
    return dst


def variants(theta_cr: float, contact_seeds: list[int], interface_seeds: list[int], factors: list[float]):
    """(label, scene, seeds, out folder) of each variant run."""
    rows = [("contact on closed cracks (`analysis.contact = \"axial\"`)",
             variant("contact", analysis='contact = "axial"\n'), contact_seeds, ROOT / "out" / "tie-contact")]
    for f in factors:
        rows.append((f"theta_cr_interface = {f:g} theta_cr",
                     variant(f"interface-{f:g}", rebar=f"theta_cr_interface = {f * theta_cr!r}\n"),
                     interface_seeds, ROOT / "out" / f"tie-interface-{f:g}"))
    return rows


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
    p.add_argument("--interface-seeds", default="1-2", help="seeds to run with each interface threshold")
    p.add_argument("--interface-factors", default="0.3,0.1",
                   help="theta_cr_interface / theta_cr of the interface runs (comma-separated)")
    args, t0 = p.parse_args(), time.perf_counter()
    numbers, with_contact = parse_seeds(args.seeds), parse_seeds(args.contact_seeds)
    dirs = [ROOT / "out" / "tie-sweep" / f"seed-{n}" for n in numbers]
    missing = [str(d) for d in dirs if not (d / "summary.json").is_file()]
    if missing:
        return print(f"error: run tools/validate/tie_cracks.py first (missing {missing})", file=sys.stderr) or 1
    scene = load_scene(SCENE)
    ref = members.tie_references(scene, E_C, F_T)
    eps_cr = scene.concrete.eps_cr
    bond = [members.tie_bond(d, ref, eps_cr) for d in dirs]
    layers = [{k: metrics.mean_sd([b["layers"][i][k] for b in bond]) for k in ("bar", "min", "median", "intact", "jump")}
              | {"min_low": min(b["layers"][i]["min"] for b in bond)} for i in range(len(bond[0]["layers"]))]
    angles = [{"from": math.degrees(math.acos(a["hi"])), "to": math.degrees(math.acos(a["lo"])), "beams": metrics.mean_sd([b["angles"][i]["beams"] for b in bond]),
               "broken": metrics.mean_sd([b["angles"][i]["broken"] for b in bond])}
              for i, a in enumerate(bond[0]["angles"])]
    rows, runs = [], []
    for label, path, seeds, out in variants(scene.concrete.theta_cr, with_contact, parse_seeds(args.interface_seeds),
                                            [float(f) for f in args.interface_factors.split(",") if f]):
        res = run_sweep(path, seeds, out, workers=2)
        if res.failed:
            return print(f"error: {path.name}: seeds failed: {res.failed}", file=sys.stderr) or 1
        done = [out / f"seed-{n}" for n in seeds]
        rows.append({"label": label, "seeds": seeds, "on": summary(per_seed(done, ref)),
                     "off": summary(per_seed([ROOT / "out" / "tie-sweep" / f"seed-{n}" for n in seeds], ref))})
        runs += [read_summary(d) for d in done]
    every = summary(per_seed(dirs, ref))
    cmd = (f"nice .venv/bin/python tools/validate/tie_bond.py --seeds {args.seeds} --contact-seeds {args.contact_seeds} "
           f"--interface-seeds {args.interface_seeds} --interface-factors {args.interface_factors}")
    text = render(ROOT / "tools" / "templates" / "tie_bond.md", ref=ref, eps_cr=eps_cr, numbers=numbers,
                  bond=bond, layers=layers, angles=angles, broken=metrics.mean_sd([b["broken"] for b in bond]),
                  rows=rows, every=every, runs=members.run_stats(runs),
                  per_event=metrics.mean_sd([r["seconds_per_event"] for r in runs]),
                  machine=machine_line(machine(ROOT)), wall=time.perf_counter() - t0, cmd=cmd)
    replace_section(ROOT / "docs" / "validation.md", text, "tie-bond")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
