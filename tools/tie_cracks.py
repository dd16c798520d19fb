"""The Mivelaz tie member's cracks over seeds against Eurocode 2 and Model Code 2010: runs
scenes/mivelaz_tie_member.toml once per seed with `tdem sweep` (snapshots every 50 events, no
VTU or pictures: the physics and the curves are the scene's, byte for byte), then writes the
"tie-cracks" section of docs/validation.md and docs/figures/tie_spacing_hist.png.

    nice .venv/bin/python tools/tie_cracks.py --seeds 1-5 --workers 2   # about 40 min, 2 shared cores

A rerun skips the finished seeds (the sweep's own rule). The analysis is tdem.members.
"""
from __future__ import annotations

import argparse
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tdem import io, members, metrics  # noqa: E402
from tdem.backend import init_taichi  # noqa: E402
from tdem.results import read_summary  # noqa: E402
from tdem.scene import load_scene  # noqa: E402
from tdem.sweep import parse_seeds, run_sweep  # noqa: E402

SCENE, FIG = ROOT / "scenes" / "mivelaz_tie_member.toml", ROOT / "docs" / "figures" / "tie_spacing_hist.png"
E_C, F_T = 32e9, 2.6e6          # scenes/concrete/mivelaz_3d.toml, as measured by tdem calibrate


def sweep_scene(path: Path) -> Path:
    """The tie member with snapshots every 50 events and no VTU or renders (same physics)."""
    d = tomllib.loads(SCENE.read_text())
    d["output"] = {"every": 50, "vtu": False, "render": False}
    path.parent.mkdir(parents=True, exist_ok=True)
    text = io.scene_toml(d)
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)
    return path


def ms(seeds, i, key, scale=1.0, fmt=".3f") -> str:          # mean ± sd over the seeds
    m, s = members.over_seeds(seeds, i, key)
    return f"{m * scale:{fmt}} ± {s * scale:{fmt}}"


def stage_rows(seeds) -> list[list[str]]:
    return [[ms(seeds, i, "strain", 1e3, ".2f"), ms(seeds, i, "envelope", 1e-3, ".0f"),
             ms(seeds, i, "n", 1, ".1f"), ms(seeds, i, "s_mean"), ms(seeds, i, "s_max"),
             ms(seeds, i, "w_mean", 1e3), ms(seeds, i, "w_max", 1e3), ms(seeds, i, "w_k", 1e3),
             ms(seeds, i, "w_d", 1e3), ms(seeds, i, "off_axis", 100, ".0f")]
            for i in range(len(seeds[0]["stages"]))]


def seed_rows(seeds, numbers, ref) -> list[list[str]]:
    return [[str(n), f"{s['F_cr'] / 1e3:.0f}", f"{100 * (s['F_cr'] / ref['F_tr'] - 1):+.1f} %",
             f"{m['n']}", f"{m['s_mean']:.3f}", f"{m['s_max']:.3f}", f"{1e3 * m['w_max']:.3f}",
             f"{100 * (m['w_max'] / m['w_k'] - 1):+.0f} %"]
            for n, s, m in ((n, s, s["stages"][1]) for n, s in zip(numbers, seeds))]


def mechanisms(seeds, ref, plain) -> str:
    """What the numbers say about first cracking and the largest width (1.0 per mille)."""
    pm = [metrics.mean_sd([p[k] for p in plain])[0] for k in ("plain", "remeshed")]
    fcr = metrics.mean_sd([s["F_cr"] for s in seeds])[0]
    early, share = (metrics.mean_sd([s["bar_share"][i] for s in seeds])[0] for i in (0, 1))
    kt, sm = members.over_seeds(seeds, 1, "k_t")[0], members.over_seeds(seeds, 1, "s_mean")[0]
    ratio, wk, de = (metrics.mean_sd([f(s["stages"][1]) for s in seeds])[0] for f in (
        lambda m: m["w_max"] / m["w_mean"], lambda m: m["w_max"] / m["w_k"], lambda m: m["strain"] / m["deps_ec2"]))
    return f"""**First cracking.** The tie's concrete alone, with the same supports and load (seeds
{', '.join(str(p['seed']) for p in plain)}, `tdem.members.plain_cracking`): the plain lattice cracks at {pm[0] / 1e3:.0f} kN
({100 * (pm[0] / (ref['f_t'] * ref['A_c']) - 1):+.1f} % from f_t A_c), the lattice with its nuclei moved onto
the bars but no steel at {pm[1] / 1e3:.0f} kN ({100 * (pm[1] / pm[0] - 1):+.1f} % from plain). With the composite bars the
concrete cracks at a mean stress F_cr / A_tr = {fcr / (ref['F_tr'] / ref['f_t']) / 1e6:.2f} MPa, {100 * (fcr / (ref['F_tr'] / ref['f_t']) / (pm[1] / ref['A_c']) - 1):+.1f} % from the remeshed
lattice's: the bars lower it. The cracking starts at the bars: the beams that touch a bar particle
are {100 * share:.0f} % of all beams and {100 * early:.0f} % of those broken before the first jump.

**Largest width at 1.0 per mille** (w_max / w_k = {wk:.2f} over the seeds, target 1 ± 0.3):
w_k = 1.7 s_rm (eps_sm - eps_cm) is a characteristic width; w_max / w_k is about the product of
(a) the mean spacing over EC2's mean: {sm:.3f} / {ref['s_rm']:.3f} m = {sm / ref['s_rm']:.2f} (fewer cracks), (b) the strain
the cracks take over EC2's eps_sm - eps_cm at the same steel stress: {de:.2f} (tension stiffening
measured as EC2's k_t, (F / A_s - E_s eps_m) / (f_ct / rho_eff (1 + alpha_e rho_eff)) = {kt:.2f}
against the short-term 0.6: about half of the beams are broken at this strain, most off the
macro-cracks), and (c) w_max / w_mean over 1.7: {ratio / 1.7:.2f}; together {sm / ref["s_rm"] * de * ratio / 1.7:.2f} (measured {wk:.2f}).
"""


def text(seeds, numbers, ref, cmd, wall, summaries, plain) -> str:
    head = ["strain (‰)", "envelope force (kN)", "cracks", "mean spacing (m)", "largest spacing (m)",
            "mean width (mm)", "largest width (mm)", "EC2 w_k (mm)", "MC2010 w_d (mm)", "broken beams > 45° off axis (%)"]
    fcr = [s["F_cr"] for s in seeds]
    m, sd = metrics.mean_sd(fcr)
    ev, wall_s = metrics.mean_sd([s["events"] for s in summaries]), metrics.mean_sd([s["wall_seconds"] for s in summaries])
    return f"""## Tie cracks over seeds: the Mivelaz tie member against EC2 and MC2010 (issue 14)

`scenes/mivelaz_tie_member.toml` (composite bars, calibrated 3D concrete: E_c 32 GPa, f_t 2.6 MPa),
seeds {', '.join(map(str, numbers))}, snapshots every 50 events. Cracks: `tdem.metrics.axial_cracks` on the
mean axial displacement of each grid layer, `merge_gaps = 2`: one crack per local maximum of
the excess opening; cracks two cells apart count as two when the gap between them opens less
than half the smaller, three cells or more apart always), at the snapshot nearest to each strain. Forces from the
envelope only; the code widths at the steel stress of the snapshot's own state (F / A_s).
Eurocode 2 (7.3.4, k1 0.8, k2 1.0, k_t 0.6): c = {1e3 * ref['cover']:.0f} mm, rho_eff = {ref['rho_eff']:.4f},
s_r,max = {ref['s_rmax']:.3f} m, mean s_r,max / 1.7 = {ref['s_rm']:.3f} m ({ref['L'] / ref['s_rm']:.0f} cracks over {ref['L']:.0f} m);
MC2010: l_s,max = {ref['l_smax']:.3f} m, spacing from l_s,max to 2 l_s,max = {ref['mc_smax']:.3f} m.
Mean ± sample sd over {len(seeds)} seeds:

{members.markdown_table(head, stage_rows(seeds))}

First cracking (envelope before the first 20 % drop): {m / 1e3:.0f} ± {sd / 1e3:.0f} kN against
f_t (A_c + (n - 1) A_s) = {ref['F_tr'] / 1e3:.0f} kN ({100 * (m / ref['F_tr'] - 1):+.1f} %; target 10 %). Per seed, at 1.0 per mille:

{members.markdown_table(["seed", "F_cr (kN)", "vs f_t A_tr", "cracks", "mean spacing (m)", "largest spacing (m)", "w_max (mm)", "w_max vs w_k"], seed_rows(seeds, numbers, ref))}

{mechanisms(seeds, ref, plain)}
![Crack spacings over seeds at 1.5 per mille](figures/{FIG.name})

Runs: {ev[0]:.0f} ± {ev[1]:.0f} events, {wall_s[0]:.0f} ± {wall_s[1]:.0f} s each, {sum(s["wall_seconds"] for s in summaries) / 60:.0f} min in all (2 cores shared
with other jobs, two seeds at once). Reproduce: `{cmd}` (finished seeds are skipped: this
invocation took {wall:.0f} s).
"""


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="1-5")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default=str(ROOT / "out" / "tie-sweep"))
    args, t0 = p.parse_args(), time.perf_counter()
    numbers = parse_seeds(args.seeds)
    scene_path = sweep_scene(ROOT / "out" / "tie_member_cracks.toml")
    res = run_sweep(scene_path, numbers, args.out, workers=args.workers)
    if res.failed:
        return print(f"error: seeds failed: {res.failed}", file=sys.stderr) or 1
    ref = members.tie_references(load_scene(scene_path), E_C, F_T)
    dirs = [Path(args.out) / f"seed-{n}" for n in numbers]
    seeds = [members.tie_seed(d, ref) for d in dirs]
    members.spacing_histogram(seeds, ref, 2, FIG, ref["L"] / 60)
    summaries = [read_summary(d) for d in dirs]
    init_taichi("cpu")
    plain = [{"seed": n, **members.plain_cracking(scene_path, n, Path(args.out).parent / "tie-plain")}
             for n in numbers[:2]]
    cmd = f"nice .venv/bin/python tools/tie_cracks.py --seeds {args.seeds} --workers {args.workers}"
    out = text(seeds, numbers, ref, cmd, time.perf_counter() - t0, summaries, plain)
    members.replace_section(ROOT / "docs" / "validation.md", out, "tie-cracks")
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
