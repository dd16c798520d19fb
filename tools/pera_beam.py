"""The Pera beam as built (scenes/pera_beam.toml: SSNL119's materials, stirrups, yielding steel,
bearing plates) along the whole code_aster SSNL119 curve, and its no-stirrup variant
(scenes/pera_beam_no_stirrups.toml) against EC2's V_Rc, and the beam with stirrups designed for
SSNL119's load (scenes/pera_beam_designed_stirrups.toml); writes the "pera-beam" section of
docs/validation.md (tools/templates/pera_beam.md) and docs/figures/pera_beam_*.png.

    nice .venv/bin/python tools/pera_beam.py     # runs the three scenes where not done: about 2 h
    nice .venv/bin/python tools/pera_beam.py --seeds 2,3   # also the designed-stirrup beam at
        # these seeds (tdem sweep into out/members/pera-designed-sweep, two at a time): +40 min

Finished runs in out/members/ are reused (their scene digest is checked); the analysis is
tdem.studies.members.beam_member, the figures tdem.studies.structural_figures.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from tdem import references  # noqa: E402
from tdem.studies import members  # noqa: E402
from tdem.studies.batch import ensure_runs  # noqa: E402
from tdem.studies.report import machine, machine_line, render, replace_section  # noqa: E402
from tdem.results import read_curve, read_lattice, snapshot_files  # noqa: E402
from tdem.scene import load_scene  # noqa: E402
from tdem.studies.structural_figures import fig_crack_views, fig_member_curves  # noqa: E402
from tdem.sweep import parse_seeds, run_sweep  # noqa: E402
from tdem.studies.variants import support_span  # noqa: E402

E_C, NU_C, F_C = 37.272e9, 0.2, 40.963e6        # SSNL119's concrete (astest/ssnl119a.comm)
F_T = 3.06e6                                     # its tensile strength (the same file)
RUNS = {"minimum stirrups": ("pera_beam", "pera-beam"), "no stirrups": ("pera_beam_no_stirrups", "pera-beam-no-stirrups"),
        "designed stirrups": ("pera_beam_designed_stirrups", "pera-beam-designed-stirrups")}
FIGS = ROOT / "docs" / "figures"


def stages(out: Path, curve_u, events, targets) -> list[int]:
    """For each target deflection (m), the last snapshot at or before the first event past it
    (the run's last event where none is): a state on the way up, not after a tooth's drop."""
    snaps = sorted(snapshot_files(out))
    picked = []
    for t in targets:
        past = [e for e, u in zip(events, curve_u) if u >= t]
        ev = past[0] if past else events[-1]
        picked.append(max([s for s in snaps if s <= ev] or snaps[:1]))
    return picked


def over_seeds(numbers: list[int], first: dict) -> list[dict]:
    """The designed-stirrup beam at more seeds (a tdem sweep, finished seeds reused): per seed,
    tdem.studies.members.beam_member; seed 1 is the main run's ``first``."""
    if not numbers:
        return []
    scene_path = ROOT / "scenes" / "pera_beam_designed_stirrups.toml"
    sweep = ROOT / "out" / "members" / "pera-designed-sweep"
    res = run_sweep(scene_path, numbers, sweep, workers=2)
    if res.failed:
        raise SystemExit(f"error: seeds failed: {res.failed}")
    scene = load_scene(scene_path)
    return [{"seed": 1, **first}] + [{"seed": k, **members.beam_member(sweep / f"seed-{k}", scene)} for k in numbers]


def deflection_parts(scene_path: Path, out: Path, span: float) -> list[dict]:
    """tdem.studies.members.deflection_parts of a run at 6, 10 and 14 mm, with EC2's bending (7.4.3,
    with and without tension stiffening) and the elastic shear term at each snapshot's force."""
    from tdem.studies.variants import beam_section
    scene = load_scene(scene_path)
    sec = beam_section(scene, E_C, NU_C)
    rows = members.deflection_parts(out, scene, (6e-3, 10e-3, 14e-3))
    for r in rows:
        r["shear"] = r["force"] * sec.flexibility(span)[1]
        r["ec2"] = sec.ec2_deflection(span, r["force"], F_T, 1.0) - r["shear"]
        r["bare"] = sec.ec2_deflection(span, r["force"], F_T, 0.0) - r["shear"]
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="", help="more seeds of the designed-stirrup beam, e.g. 2,3")
    args = p.parse_args()
    t0 = time.perf_counter()
    jobs = [(name, ROOT / "scenes" / f"{stem}.toml", ROOT / "out" / "members" / folder, None)
            for name, (stem, folder) in RUNS.items()]
    info = ensure_runs(jobs, rerun=False, root=ROOT)
    res, hands = {}, {}
    for name, scene_path, out, _ in jobs:
        scene = load_scene(scene_path)
        hands[name] = members.beam_hand_values(scene, support_span(scene, read_lattice(out)), E_C, NU_C, F_C,
                                               F_T)
        res[name] = members.beam_member(out, scene)
    targets = {"minimum stirrups": (5e-3, 14e-3, 1.0), "no stirrups": (4e-3, res["no stirrups"]["u_peak"]),
               "designed stirrups": (5e-3, 14e-3, 1.0)}
    figs = {"curve": fig_member_curves({n: j[2] for n, j in zip(RUNS, jobs)}, hands["minimum stirrups"],
                                       FIGS / "pera_beam_curve.png", "Pera beam as built against code_aster SSNL119")}
    for (name, _, out, _), (stem, _) in zip(jobs, RUNS.values()):
        c = read_curve(out)
        t = targets[name]
        labels = [f"{1e3 * x:.0f} mm: " for x in t[:-1]] + (["end: "] if t[-1] == 1.0 else ["before the peak: "])
        figs[name] = fig_crack_views(out, stages(out, c[:, 2], c[:, 0].astype(int), t), FIGS / f"{stem}_cracks.png",
                                     labels=labels, title=f"Pera beam, {name}: broken facets seen along z", faint=0.05)
    seeds = over_seeds(parse_seeds(args.seeds) if args.seeds else [], res["designed stirrups"])
    parts = deflection_parts(jobs[2][1], jobs[2][2], hands["designed stirrups"]["span"])
    test_14 = float(np.interp(14e-3, *zip(*references.PERA_TEST)))     # the test, interpolated
    # SSNL119's load at 1 mm on the transformed section of the as-built beam: its bottom fibre
    from tdem.studies.variants import beam_section
    p_1mm = references.ssnl119_load(1e-3)
    sec = beam_section(load_scene(jobs[0][1]), E_C, NU_C)
    fibre_1mm = p_1mm * hands["minimum stirrups"]["span"] / 4 * sec.centroid / sec.inertia
    text = render(ROOT / "tools" / "templates" / "pera_beam.md", res=res, hand=hands, info=info, zip=zip, ref_test_14=test_14, seeds=seeds,
                  figs={k: v.relative_to(ROOT / "docs") for k, v in figs.items()}, E_C=E_C, F_C=F_C, F_T=F_T,
                  ssnl119_14=references.ssnl119_load(14e-3), parts=parts, p_1mm=p_1mm, fibre_1mm=fibre_1mm,
                  machine=machine_line(machine(ROOT)), cmd="nice .venv/bin/python tools/pera_beam.py",
                  wall=time.perf_counter() - t0)
    replace_section(ROOT / "docs" / "validation.md", text, "pera-beam")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
