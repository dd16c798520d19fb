"""Members against the references an engineer would use (docs/validation.md): the default scene,
a reinforced 2D beam on pins and plates with calibrated concrete and a yielding bar, against beam
theory and the hand value of its section."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import tdem
from tdem import members, metrics, references
from tdem.geometry import region_particles
from tdem.lattice import KIND_STEEL
from tdem.run import prepare
from tdem.scene import load_scene

DEFAULT = Path(tdem.__file__).parent / "scenes" / "default.toml"
# the default beam's section as its scene builds it (the scene's header)
B, H, D, SPAN, F_Y = 0.1, 0.2, 0.17, 0.96, 500e6
A_S = np.pi * 0.010 ** 2 / 4
E_C, NU_C, F_C = 32e9, 0.2, 39e6        # scenes/concrete/mivelaz_2d.toml, measured by calibrate


@pytest.fixture(scope="module")
def default_member():
    """The default scene's event loop to its own stop (tdem.members.peak_state) and its pins."""
    sc = load_scene(DEFAULT)
    p = prepare(sc)
    pins = [p.lattice.points[region_particles(s.region, p.lattice.points, p.lattice.cell_index)][0]
            for s in sc.supports]
    return {**members.peak_state(p, sc.analysis.max_events, sc.analysis.stop_force_drop),
            "pins": pins, "lat": p.lattice, "ei": p.model.ei}


def test_the_default_beam_is_as_stiff_as_beam_theory(default_member):
    """Initial stiffness against bending and shear of the transformed section on the 0.96 m span
    (tdem.references.Section): measured +2.0 %; within 4 %."""
    sec = references.Section(B, H, E_C, NU_C, 200e9, ((H - D, A_S),))
    force, disp = default_member["first"]
    assert force / disp == pytest.approx(sec.stiffness(SPAN), rel=0.04)


def test_the_default_beam_fails_in_flexure_with_the_bar_yielding(default_member):
    """The beam stops by its force drop, not before 2000 events, past a peak within 20 % of the
    hand value 4 A_s f_y (d - a/2) / L = 26.85 kN (measured 31.38 kN, +16.9 %) at a deflection
    more than three times that of first yield (2.2 mm): a plateau. At the peak the bar at
    mid-span carries A_s f_y (within the secant tolerance, 2 % below)."""
    m = default_member
    hand = references.flexural_load(A_S, F_Y, D, B, F_C, SPAN)
    assert hand == pytest.approx(26847.0, rel=1e-4)
    assert m["events"] > 2000 and m["yielded"] > 0
    assert 1.0 < m["peak"]["force"] / hand < 1.2
    assert m["peak"]["displacement"] > 3 * 2.2e-3
    pk = m["peak"]
    cut = metrics.cut_beams(m["lat"], 0.5, pk["alive"])
    steel = cut[m["lat"].beam_kind[cut] == KIND_STEEL]
    tension = metrics.axial_forces(m["lat"], pk["ea"], pk["u"], steel)
    assert len(steel) == 1 and 0.98 * A_S * F_Y <= tension[0] <= 1.0001 * A_S * F_Y


def test_the_section_moments_balance_the_support_reaction(default_member):
    """Between the left support's pin (the particle nearest to (0.02, 0): x = 0.0266 m) and the
    load, the beams crossing a cut carry the bending moment R (x - x_pin): the same reaction R
    from three cuts (1e-6), and R is about half the peak load (the lattice is not symmetric: 5 %).
    The pins are 0.9604 m apart (the scene's 0.96 m within 0.1 %)."""
    assert default_member["pins"][1][0] - default_member["pins"][0][0] == pytest.approx(SPAN, rel=1e-3)
    m, pk = default_member, default_member["peak"]
    r = []
    for x in (0.205, 0.305, 0.405):
        cut = metrics.cut_beams(m["lat"], x, pk["alive"])
        r.append(metrics.section_moments(m["lat"], pk["ea"], m["ei"], pk["u"], cut, (x, 0.1)).sum()
                 / (x - m["pins"][0][0]))
    np.testing.assert_allclose(r, r[0], rtol=1e-6)
    assert r[0] == pytest.approx(pk["force"] / 2, rel=0.05)
