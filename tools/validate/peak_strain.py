"""The strain at the compressive peak of the 2D facet-traction lattice against EC2's eps_c1, over
the parameters the facet law's identification holds: its friction mu and its stress averaging
(rings). Writes the "peak-strain-2d" section of docs/validation.md.

    nice -n 10 .venv/bin/python tools/validate/peak_strain.py [--render]

For each variant the C30/37 targets (E 33 GPa, nu 0.2, f_t 2.9 MPa, f_c 38 MPa, MC2010's
f_c2c / f_c) are fitted as `tdem calibrate --dim 2 --cell 0.01 --seeds 3 --failure traction`
fits them (tdem.traction_fit.identify, seeds 1-3) with that mu and rings held, and the fitted
concrete is tested in uniaxial compression on the strength prisms of the held-out seeds 4-6
(frictionless platens, tdem.calibrate's 40 x 20 prism of 10 mm cells): f_c and the strain at
its peak against EC2's eps_c1 = 0.7 f_cm^0.31 (tdem.references.ec2_peak_strain; target within
30 %). The shipped table scenes/concrete/c30_2d_traction.toml is the variant mu = 0.5, rings = 0.
Results are kept in out/validate_peak_strain/results.json; ``--render`` writes the section from
them without running.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from tdem import metrics
from tdem.studies.report import machine, machine_line, replace_section

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "out" / "validate_peak_strain"
E, NU, F_T, F_C = 33e9, 0.2, 2.9e6, 38e6
VARIANTS = ((0.25, 0), (0.5, 0), (0.8, 0), (0.5, 1), (0.5, 2))    # (mu, rings)


def run_variant(mu: float, rings: int) -> dict:
    from tdem.calibrate import STRENGTH_CELLS, STRENGTH_EVENTS, _Prism
    from tdem.material import CALIBRATED_CELL, HELD_OUT_SEEDS
    from tdem.scene import Concrete
    from tdem.traction_fit import identify
    h = CALIBRATED_CELL[2]
    t0 = time.perf_counter()
    r = identify(2, E, NU, F_T, F_C, h, seeds=3, rings=rings, mu=mu)
    fit_s = time.perf_counter() - t0
    c = Concrete(E_b=r["E_b"], alpha=r["alpha"], eps_cr=r["eps_cr"], theta_cr=r["theta_cr"],
                 nu_b=r["nu_b"], failure="traction", sigma_t=r["sigma_t"], cohesion=r["cohesion"],
                 mu=r["mu"], sigma_c=r["sigma_c"], rings=r["rings"])
    prism = _Prism(2, STRENGTH_CELLS[2], h, list(HELD_OUT_SEEDS))
    comp = [k for (k,) in prism.tests(c, STRENGTH_EVENTS[2], modes=("compression",))]
    return {"mu": mu, "rings": rings, "fit_seconds": fit_s, "cap_over_shear": r["biaxial"]["cap_over_shear"],
            "ratio_k": r["sigma_c"] / r["sigma_t"], "biaxial": r["biaxial"]["measured"],
            "f_c_fit": r["f_c"]["mean"], "f_c": [k["peak_stress"] for k in comp],
            "strain_at_peak": [abs(k["strain_at_peak"]) for k in comp], "events": [k["events"] for k in comp],
            "seeds": list(HELD_OUT_SEEDS)}


def section(rows: list[dict], command: str, info: str) -> str:
    from tdem.references import ec2_peak_strain
    eps_c1 = ec2_peak_strain(F_C)
    lines = [
        "## The strain at the compressive peak in 2D, over the facet law's friction and averaging",
        "",
        f"Regenerate: `{command}`. Each row is the C30/37 targets (E 33 GPa, nu 0.2, f_t 2.9 MPa, "
        "f_c 38 MPa, MC2010's f_c2c / f_c) fitted by `tdem.traction_fit.identify` (what `tdem calibrate "
        "--dim 2 --cell 0.01 --seeds 3 --failure traction` runs, on seeds 1-3) with the friction mu and "
        "the stress averaging rings held as the row says, then tested in uniaxial compression on the "
        f"strength prisms of seeds {', '.join(map(str, rows[0]['seeds']))} (40 x 20 cells of 10 mm, "
        f"frictionless platens): f_c and the strain at its peak against EC2's eps_c1 = 0.7 f_cm^0.31 = "
        f"{1e3 * eps_c1:.2f} per mille (target within 30 %). The shipped c30_2d_traction.toml is the "
        f"row mu = 0.5, rings = 0. {info}",
        "",
        "| mu | rings | fitted cap / f_s | sigma_c / sigma_t | f_c2c / f_c (fit seeds) | f_c, held out (MPa) | "
        "strain at the peak (per mille) | against eps_c1 | per seed | secant modulus at the peak / E | fit (s) |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|",
    ]
    rel = []
    for r in rows:
        fm, fsd = metrics.mean_sd(r["f_c"])
        em, esd = metrics.mean_sd(r["strain_at_peak"])
        rel.append(em / eps_c1 - 1)
        sec = np.mean([f / e for f, e in zip(r["f_c"], r["strain_at_peak"])]) / E
        lines.append(f"| {r['mu']:g} | {r['rings']} | {r['cap_over_shear']:.3f} | {r['ratio_k']:.2f} | "
                     f"{r['biaxial']:.3f} | {fm / 1e6:.1f} ± {fsd / 1e6:.1f} | {1e3 * em:.2f} ± {1e3 * esd:.2f} | "
                     f"{100 * rel[-1]:+.1f} % | {', '.join(f'{1e3 * e:.2f}' for e in r['strain_at_peak'])} | "
                     f"{sec:.2f} | {r['fit_seconds']:.0f} |")
    inside = [r for r, x in zip(rows, rel) if abs(x) <= 0.30]
    secants = [np.mean([f / e for f, e in zip(r["f_c"], r["strain_at_peak"])]) / E for r in rows]
    verdict = ("none brings it within 30 %" if not inside else
               "within 30 % only " + ", ".join(f"mu = {r['mu']:g}, rings = {r['rings']} "
                                               f"({100 * x:+.1f} %, sd {1e3 * metrics.mean_sd(r['strain_at_peak'])[1]:.2f} per mille)"
                                               for r, x in zip(rows, rel) if abs(x) <= 0.30))
    lines += [
        "",
        f"Over these settings the strain at the peak stays {100 * min(rel):+.1f} to {100 * max(rel):+.1f} % "
        f"from eps_c1: {verdict}. The 2D lattice (plane stress, brittle facets) keeps a secant modulus at "
        f"its compressive peak of {min(secants):.2f} to {max(secants):.2f} E, where EC2's curve has "
        f"f_cm / (E_cm eps_c1) = {F_C / (E * eps_c1):.2f}: it is far less damaged before its peak than "
        "concrete, and neither the friction nor the averaging of the stresses changes that by much.",
    ]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--render", action="store_true", help="write the section from the kept results")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    cache = OUT / "results.json"
    rows = json.loads(cache.read_text()) if cache.is_file() else []
    info = machine_line(machine(ROOT))
    if not args.render:
        from tdem.backend import init_taichi
        init_taichi("cpu")
        done = {(r["mu"], r["rings"]) for r in rows}
        for mu, rings in VARIANTS:
            if (mu, rings) not in done:
                rows.append(run_variant(mu, rings))
                cache.write_text(json.dumps(rows, indent=1))
                print(f"mu {mu}, rings {rings}: strain at the peak {np.mean(rows[-1]['strain_at_peak']):.4g}",
                      flush=True)
    rows = [r for v in VARIANTS for r in rows if (r["mu"], r["rings"]) == v]
    text = section(rows, "nice -n 10 .venv/bin/python tools/validate/peak_strain.py", info)
    replace_section(ROOT / "docs" / "validation.md", text, "peak-strain-2d")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
