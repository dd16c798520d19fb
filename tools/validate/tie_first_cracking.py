"""Where the tie member's first cracking force goes: the Mivelaz tie member
(scenes/mivelaz_tie_member.toml) to its first macroscopic crack, with its bars drawn five ways,
at a few seeds.

    nice .venv/bin/python tools/validate/tie_first_cracking.py [--seeds 1 2 3] [--workers 2] [--render]

Variants (the scene's concrete, supports and load in every one):
- plain: no bars, the lattice as drawn;
- remeshed: the bar nuclei moved onto the bars (docs/model.md, section 6), no steel;
- composite, steel E -> 0: the member rule's chain links (beta and A_s taken out), steel of 1 MPa;
- parallel: the steel beam beside an uncorrected chain link;
- composite: the member rule, as the scene runs.

Each run stops at a 30 % force drop; first cracking is the envelope before the first 20 % drop
(tdem.studies.members.first_cracking), k0 the first event's F / u. Writes the "tie-first-cracking"
section of docs/validation.md; the runs' numbers are kept in out/tie-first-cracking/results.json,
from which ``--render`` writes the section again.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "scenes/mivelaz_tie_member.toml"
OUT = ROOT / "out/tie-first-cracking"
VARIANTS = ("plain", "remeshed", "composite-soft", "parallel", "composite")
LABELS = {"plain": "plain (no bars)", "remeshed": "remeshed, no steel",
          "composite-soft": "composite, steel E -> 0", "parallel": "parallel",
          "composite": "composite (the member rule)"}
EARLY = 60                      # the first broken beams whose kind is counted


def _init() -> None:
    from tdem.backend import init_taichi
    init_taichi("cpu")


def one(variant: str, seed: int) -> dict:
    """Run one variant to its first macroscopic crack; its numbers."""
    from tdem.io import read_curve
    from tdem.studies.members import first_cracking
    from tdem.metrics import first_jump
    from tdem.model import composite_chain_links
    from tdem.results import read_lattice
    from tdem.run import run_scene
    from tdem.studies.variants import parse, scene_data
    d = scene_data(SCENE)
    d["seed"] = seed
    if variant == "plain":
        d.pop("rebar")
    for bar in d.get("rebar", []):
        if variant == "remeshed":
            bar["steel"] = False
            bar.pop("link", None)
        elif variant == "parallel":
            bar["link"] = "parallel"
        elif variant == "composite-soft":
            bar["E"] = 1e6
    d["analysis"] = {"max_events": 4000, "stop_force_drop": 0.3}
    d["output"] = {"every": 100000, "vtu": False, "render": False}
    out = OUT / f"{variant}-{seed}"
    t = time.perf_counter()
    run_scene(parse(d, SCENE), out, overwrite=True)
    wall = time.perf_counter() - t
    curve, lat = read_curve(out / "curve.csv"), read_lattice(out)
    beams = curve[:EARLY, 4].astype(int)
    bars = range(len(d.get("rebar", [])))
    chain = (np.any([composite_chain_links(lat, b) for b in bars], axis=0) if variant != "remeshed"
             else (lat.particle_bar[lat.beam_nodes] >= 0).all(axis=1)
             & (np.abs(lat.beam_normal[:, 0]) > 0.999)) if len(bars) else np.zeros(lat.beam_count, bool)
    k0 = float(curve[0, 3] / curve[0, 2])
    f_cr = first_cracking(curve)
    return {"variant": variant, "seed": seed, "F_cr": f_cr, "k0": k0, "u_first": float(curve[0, 2]),
            "u_cr": f_cr / k0, "events": int(first_jump(curve[:, 3])), "wall": wall,
            "chain_share": float(chain[beams].mean()), "chain_all": float(chain.mean()),
            "chain_peak_strain": chain_peak_strain(d, chain)}


def chain_peak_strain(d: dict, chain: np.ndarray) -> float:
    """The largest axial strain of a chain link in the intact tie's elastic solution, over the
    mean strain (imposed displacement / length); nan without chain links."""
    if not chain.any():
        return float("nan")
    from tdem.prediction import Predictor
    from tdem.run import prepare
    from tdem.studies.variants import parse
    pipe = prepare(parse(d, SCENE))
    pred = Predictor(pipe.model, pipe.dofmap, pipe.scene.analysis)
    u, ev = pred.solve_drift()
    mean = pipe.dofmap.pattern.max() / pipe.scene.geometry.box[0]
    return float(np.max(np.asarray(ev.eps)[chain]) / mean)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--render", action="store_true", help="write the section from the kept results")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    kept = OUT / "results.json"
    if args.render:
        data = json.loads(kept.read_text())
        args.seeds, args.workers = data["seeds"], data["workers"]
        write_doc(data["runs"], args, data["wall"], data["date"])
        return 0
    jobs = [(v, s) for s in args.seeds for v in VARIANTS]
    t = time.perf_counter()
    with ProcessPoolExecutor(args.workers, initializer=_init) as pool:
        res = list(pool.map(one, *zip(*jobs)))
    date = time.strftime("%Y-%m-%d %H:%M")
    kept.write_text(json.dumps({"seeds": args.seeds, "workers": args.workers, "date": date,
                                "wall": time.perf_counter() - t, "runs": res}, indent=1))
    for r in res:
        print(f"{r['variant']} seed {r['seed']}: F_cr {r['F_cr'] / 1e3:.0f} kN, k0 {r['k0'] / 1e9:.3f} GN/m, "
              f"u_first {r['u_first'] * 1e3:.4f} mm, u_cr {r['u_cr'] * 1e3:.4f} mm", flush=True)
    write_doc(res, args, time.perf_counter() - t, date)
    return 0


def write_doc(res: list[dict], args, wall: float, date: str) -> None:
    from tdem.studies.members import tie_references
    from tdem.studies.report import machine, machine_line, replace_section
    from tdem.scene import load_scene
    scene = load_scene(SCENE)
    ref = tie_references(scene, 32e9, 2.6e6)
    f_tr, length = ref["F_tr"], scene.geometry.box[0]
    f_c = 2.6e6 * scene.geometry.box[1] * scene.geometry.box[2]
    f_net = f_c - 2.6e6 * ref["A_s"]              # the concrete alone, the bars' area taken out
    refs = {"plain": f_c, "remeshed": f_c, "composite-soft": f_net, "parallel": f_tr, "composite": f_tr}
    rows = ["| bars | F_cr (kN) | vs its reference | k0 (GN/m) | first break: mean strain (1e-6) | "
            "first cracking: F_cr / k0 / L (1e-6) | reserve from first break to cracking | "
            f"chain links among the first {EARLY} broken (all beams) |",
            "|---|---:|---:|---:|---:|---:|---:|---:|"]
    peaks = [r["chain_peak_strain"] for r in res if r["variant"] == "composite"]
    peak_txt = f"{min(peaks):.2f} to {max(peaks):.2f}" if len(peaks) > 1 else f"{peaks[0]:.2f}"
    reserve_of, off = {}, {}
    for v in VARIANTS:
        rs = [r for r in res if r["variant"] == v]
        m = {k: float(np.mean([r[k] for r in rs])) for k in rs[0] if k not in ("variant", "seed")}
        sd = {k: float(np.std([r[k] for r in rs], ddof=1)) if len(rs) > 1 else 0.0 for k in m}
        ref_f = refs[v]
        reserve = reserve_of[v] = float(np.mean([r["u_cr"] / r["u_first"] - 1 for r in rs]))
        off[v] = m["F_cr"] / ref_f - 1
        rows.append(f"| {LABELS[v]} | {m['F_cr'] / 1e3:.0f} ± {sd['F_cr'] / 1e3:.0f} | "
                    f"{100 * (m['F_cr'] / ref_f - 1):+.1f} % | {m['k0'] / 1e9:.3f} | "
                    f"{m['u_first'] / length * 1e6:.1f} | {m['u_cr'] / length * 1e6:.1f} ± "
                    f"{sd['u_cr'] / length * 1e6:.1f} | {100 * reserve:+.0f} % | "
                    f"{100 * m['chain_share']:.0f} % ({100 * m['chain_all']:.0f} %) |")
    seeds = ", ".join(str(s) for s in args.seeds)
    text = "\n".join([
        "## Where the tie's first cracking force goes",
        "",
        f"`nice .venv/bin/python tools/validate/tie_first_cracking.py --seeds {' '.join(map(str, args.seeds))}` "
        f"({date}, {wall:.0f} s with {args.workers} workers). "
        f"{machine_line(machine(ROOT))}",
        "",
        f"The tie member (`scenes/mivelaz_tie_member.toml`, 60 x 12 x 5 cells, 24 bars phi 16 in the "
        f"outer two of five layers) to its first macroscopic crack, its bars drawn five ways, seeds "
        f"{seeds} (mean ± sd). References: f_t A = {f_c / 1e3:.0f} kN for the concrete alone "
        f"(plain, remeshed), f_t (A - A_s) = {f_net / 1e3:.0f} kN without the steel's stiffness, "
        f"f_t A_tr = f_t (A_c + (n - 1) A_s) = {f_tr / 1e3:.0f} kN with it (parallel, composite) "
        "(E_c 32 GPa, f_t 2.6 MPa: the calibrated concrete; beam threshold eps_cr = 89.5e-6). "
        "*Reserve*: how much further the mean strain goes from the first beam's break to the "
        "first macroscopic crack. *Chain links*: the concrete links between consecutive particles "
        "of a bar (along x).",
        "", *rows, "",
        "**What it says.** The first beam breaks at about the same mean strain whatever the bars "
        "(the first-break column). What the bars change is the reserve after it. In the plain "
        "lattice the first broken beams are scattered and randomly surrounded, and the mean strain "
        f"still grows by {100 * reserve_of['plain']:.0f} % before a crack crosses the section; with "
        f"the bars drawn, by {100 * min(reserve_of[v] for v in VARIANTS[1:]):.0f} to "
        f"{100 * max(reserve_of[v] for v in VARIANTS[1:]):.0f} %. With the bars, 2 of the "
        "5 layers are rows of bar cells whose nuclei sit on the bars: their chain links are all "
        "aligned with the load, so they carry the axial strain in full: in the intact tie's elastic "
        f"solution the most strained of them is at {peak_txt} times the mean strain. They are most of the first "
        "broken beams, and a break in one chain loads the parallel chains beside it at the same "
        "section: the crack runs across the bar layers soon after the first break. So the "
        "remeshing that the model prescribes (docs/model.md, section 6) lowers the cracking strain, and the "
        "composite rule, which restores the stiffness (the k0 column), turns that into a lower "
        "force: it does not restore the reserve. "
        "Making every chain link of a bar the same section (its series mean, tried by hand on seed "
        "1) lowers F_cr further (939 kN against 1025 kN): it is not the facets' scatter along a "
        "chain. This is the mechanism behind the member's first cracking "
        f"({100 * off['composite']:+.1f} % here, -10.1 % over the ten seeds of \"Tie cracks over "
        "seeds\"); a finer mesh (fewer of the section's cells on bars) moves it little (-11.1 % at "
        "75 x 15 x 6, seed 1). Correcting it would need a rule for the strength of the chain "
        "links, which neither the paper nor the codes give; it is left as a shown mechanism."])
    replace_section(ROOT / "docs/validation.md", text, "tie-first-cracking")


if __name__ == "__main__":
    sys.exit(main())
