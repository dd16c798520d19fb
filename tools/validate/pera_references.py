"""Pera's test record against the beam as built, by plane-section theory alone (no lattice run):
writes the "pera-references" section of docs/validation.md.

    .venv/bin/python tools/validate/pera_references.py

The beam as code_aster's documentation of SSNL119 gives it (tdem.references.PERA_BEAM: 5.0 m
span, 0.5 x 0.2 m, 2 HA32 44 mm above the soffit, 2 HA8 32 mm below the top) with its command
file's materials (concrete E 37.272 GPa, nu 0.2, f_t 3.058 MPa, f_c 40.963 MPa; steel E 200 GPa,
f_y 400 MPa), as a transformed section (tdem.references.Section). At each point of Pera's record
(tdem.references.PERA_TEST and PERA_TEST_STEEL_STRAIN, as code_aster stores them): the central
load EC2's deflection rule gives at the record's deflection (Section.ec2_load: beta = 1, tension
stiffening; beta = 0, the bare cracked section), and the strain of the tension bars that the
cracked section gives under the record's load (n M (d - c) / I_II / E_s, elastic), against the
strain the record measured. Then the loads at which the bars reach f_y / E_s: in the record
(its strain interpolated against its load), in the cracked section (elastic) and by the
rectangular block (tdem.references.flexural_load).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from tdem import references
from tdem.studies.report import replace_section

ROOT = Path(__file__).resolve().parents[2]
E_C, NU_C, F_C, F_T = 37.272e9, 0.2, 40.963e6, 3.05778e6   # SSNL119 (astest/ssnl119a.comm)
E_S, F_Y = 200e9, 400e6
SOFTER_E = (30e9, 25e9)          # lower concrete moduli tried for the bare cracked section


def section(e_c: float = E_C) -> references.Section:
    b = references.PERA_BEAM
    a32, a8 = math.pi * 0.016 ** 2, math.pi * 0.004 ** 2
    return references.Section(b=b["width"], h=b["height"], e_c=e_c, nu_c=NU_C, e_s=E_S,
                              bars=((b["bottom_y"], 2 * a32), (b["top_y"], 2 * a8)))


def steel_strain(sec: references.Section, load: float, span: float) -> float:
    """Strain of the bottom bars in the cracked section under a central load (elastic)."""
    c, i2 = sec.cracked()
    d = sec.h - sec.bars[0][0]
    return sec.n * load * span / 4 * (d - c) / i2 / sec.e_s


def record_yield_load(eps_y: float) -> float:
    """The record's load at which its tension steel strain reaches eps_y (linear between its
    points past the last decrease of the strain)."""
    d, p = (np.array(v) for v in zip(*references.PERA_TEST))
    e = np.array([v for _, v in references.PERA_TEST_STEEL_STRAIN])
    k = int(np.flatnonzero(np.diff(e) < 0).max()) + 1 if np.any(np.diff(e) < 0) else 0
    return float(np.interp(eps_y, e[k:], p[k:]))


def text() -> str:
    beam = references.PERA_BEAM
    span = beam["span"]
    sec = section()
    c, i2 = sec.cracked()
    d = sec.h - sec.bars[0][0]
    rows = ["| deflection (mm) | Pera's test (kN) | EC2 7.4.3, zeta (kN) | bare cracked section (kN) | "
            "test / bare cracked | test: bar strain (1e-3) | cracked section at the test's load (1e-3) | "
            "test / section |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    eps_y = F_Y / E_S
    p_rec = record_yield_load(eps_y)
    p_el = eps_y * E_S / sec.n * i2 / (d - c) * 4 / span     # the bars at f_y, cracked, elastic
    ratios = {}
    for (u, p), (_, eps) in zip(references.PERA_TEST[1:], references.PERA_TEST_STEEL_STRAIN[1:]):
        zeta, bare = sec.ec2_load(span, u, F_T, 1.0), sec.ec2_load(span, u, F_T, 0.0)
        e_sec = steel_strain(sec, p, span)
        if bare <= p_el:                  # EC2's rule is elastic: it holds up to the bars' yield
            ratios[u] = p / bare
            ec2 = f"{zeta / 1e3:.1f} | {bare / 1e3:.1f} | {p / bare:.3f}"
        else:
            ec2 = "past yield | past yield | "
        rows.append(f"| {1e3 * u:.2f} | {p / 1e3:.1f} | {ec2} | "
                    f"{1e3 * eps:.3f} | {1e3 * e_sec:.3f} | {eps / e_sec:.3f} |")
    p_block = references.flexural_load(sec.bars[0][1], F_Y, d, sec.b, F_C, span)
    soft = [(e, [section(e).ec2_load(span, u, F_T, 0.0) for u in (10e-3, 14e-3)]) for e in SOFTER_E]
    test = [references.pera_test_load(u) for u in (10e-3, 14e-3)]
    for u in (10e-3, 14e-3):
        ratios[u] = references.pera_test_load(u) / sec.ec2_load(span, u, F_T, 0.0)
    mid = sorted(u for u in ratios if u >= 10e-3)
    soft_txt = "; ".join(f"E_c {e / 1e9:.0f} GPa: {b10 / 1e3:.1f} and {b14 / 1e3:.1f} kN"
                         for e, (b10, b14) in soft)
    return "\n".join([
        "## Pera's test record against the beam as built",
        "",
        "Regenerate: `.venv/bin/python tools/validate/pera_references.py` (plane-section theory only, "
        "no lattice run; under a second). The beam as built (`tdem.references.PERA_BEAM`, the section "
        "\"The Pera beam as built\" above) with SSNL119's materials (concrete E 37.272 GPa, f_t 3.058 MPa, "
        "f_c 40.963 MPa; steel E 200 GPa, f_y 400 MPa), span "
        f"{span:.1f} m, as a transformed section (`tdem.references.Section`: d = {1e3 * d:.0f} mm, "
        f"cracked neutral axis {1e3 * c:.0f} mm below the top, I_II = {1e6 * i2:.0f}e-6 m^4, "
        f"I_I = {1e6 * sec.inertia:.0f}e-6 m^4). At each point of Pera's record (as code_aster stores it, "
        "`tdem.references.PERA_TEST`): the load that EC2's deflection rule gives at the record's deflection "
        "(`Section.ec2_load`, with tension stiffening and for the bare cracked section, plus the elastic "
        "shear term), and the strain of the tension bars that the cracked section gives under the "
        "record's load, against the strain the record measured.",
        "",
        *rows,
        "",
        "- At " + ", ".join(f"{1e3 * u:.1f} mm" for u in mid) + " the record carries "
        + ", ".join(f"{100 * (1 - ratios[u]):.0f}" for u in mid) + " % less load "
        "than the bare cracked section of the beam as built (10 and 14 mm interpolated in the record), "
        "which has no concrete in tension at all: the least stiffness a plane-section model of this beam "
        "can have before its bars yield (rows past the section's yield load are marked). "
        f"A softer concrete lowers that bound less than in proportion (at 10 and 14 mm the record has "
        f"{test[0] / 1e3:.1f} and {test[1] / 1e3:.1f} kN; the bare cracked section {soft_txt}): at 14 mm even "
        f"E_c {soft[-1][0] / 1e9:.0f} GPa leaves it {100 * (soft[-1][1][1] / test[1] - 1):.0f} % above the record, "
        "since the cracked section's stiffness is mostly the bars'.",
        f"- The record's bars reach f_y / E_s = {1e3 * eps_y:.1f}e-3 at {p_rec / 1e3:.0f} kN, where the cracked "
        f"section reaches it at {p_el / 1e3:.0f} kN (elastic) and the rectangular block gives 4 M_y / L = "
        f"{p_block / 1e3:.0f} kN: the record's bars yield at a load {100 * (1 - p_rec / p_el):.0f} % below the "
        "section's, while its measured bar strain up to 11 mm is at or below the section's (the record's first points, where the "
        "beam is not yet cracked through, are well below it).",
        "- So a model of the beam as built that keeps plane sections and the documented bars and steel "
        "(the lattice, the multifibre SSNL119, EC2) lies above the record from about 10 mm on, by more "
        "than the 10 % band of the record once the bars near yield; the record's extra compliance and its "
        "earlier yield are not in the section as documented (the supports, the loading rig, the bars' real "
        "yield stress and area are not in the record). The lattice's envelope against the record, SSNL119 "
        "and these loads is in the section \"The Pera beam as built\".",
    ])


def main() -> int:
    out = text()
    replace_section(ROOT / "docs" / "validation.md", out, "pera-references")
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
