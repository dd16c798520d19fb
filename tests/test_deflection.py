"""tdem.studies.deflection on the default scene: its first event (intact, elastic) against beam
theory of the transformed section, and the state at the bottom bar's first yield against the
cracked section's yield load with the moment at the load plate's edge."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import tdem
from tdem import references
from tdem.run import prepare
from tdem.scene import load_scene
from tdem.studies.deflection import decompose, run_beam

DEFAULT = Path(tdem.__file__).parent / "scenes" / "default.toml"
B, H, D, F_Y, PLATE = 0.1, 0.2, 0.17, 500e6, 0.10     # the scene's header
A_S = np.pi * 0.010 ** 2 / 4
E_C, NU_C, F_T = 32e9, 0.2, 2.6e6                     # its concrete, measured by calibrate


@pytest.fixture(scope="module")
def beam():
    """The default scene stepped to just past its bottom bar's first yield (at 2.17 mm)."""
    pipe = prepare(load_scene(DEFAULT))
    sec = references.Section(B, H, E_C, NU_C, 200e9, ((H - D, A_S),))
    return pipe, sec, run_beam(pipe, 0.01, 2.5e-3, 2000)


def test_the_intact_beam_against_beam_theory(beam):
    """First event: the load point's deflection is beam theory's bending + shear within 4 %
    (measured -2.1 %); the chords' curvatures give 92.0 % of its bending part and the
    fitted rotations 92.5 %, each within 3 points (the steel plates stiffen the chords where
    they sit, the fit near them undercounts, as in tdem.studies.members.deflection_parts): the
    measures' own bias, which docs/validation.md states beside their values; the pins do not
    move, the parts add up."""
    pipe, sec, run = beam
    force, disp = run["first"]
    r = decompose(pipe, run["first_u"], force, sec, F_T)
    bend, shear = sec.flexibility(r["span"])
    assert r["total"] == pytest.approx(disp, rel=1e-12)
    assert r["total"] == pytest.approx(force * (bend + shear), rel=0.04)
    assert r["chord"] / (force * bend) == pytest.approx(0.920, abs=0.03)
    assert r["bending"] / (force * bend) == pytest.approx(0.925, abs=0.03)
    assert r["support_settlement"] == 0.0
    assert r["bending"] + r["rest"] == pytest.approx(r["total"], rel=1e-12)
    assert abs(r["bottom"] - r["total"]) < 0.05 * r["total"]
    # the first break: MC2010's flexural strength of a 0.2 m deep section, f_ctm,fl I_I / y_c,
    # as the central load, within 10 % (measured -7.5 %)
    fl = references.mc2010_flexural_strength(F_T, H) / F_T
    assert force == pytest.approx(4 * fl * r["M_cr"] / r["span"], rel=0.10)
    assert r["span"] == pytest.approx(0.96, abs=0.01)


def test_the_first_yield_state(beam):
    """The first secant step of the bottom bar: its force within 3 % of the cracked section's
    yield load with the moment at the load plate's edge, 4 A_s f_y (d - c/3) / (L - c_plate)
    (measured +0.8 %); the state's load-point deflection is the event's; EC2's parts are the
    section's own (zeta below the bare cracked section, both above the shear term); the rest
    splits into its part near the stirrups and the rest of the span (within 5 % of the whole:
    the columns outside the supports are left out)."""
    pipe, sec, run = beam
    y = run["yield"]
    assert y is not None
    r = decompose(pipe, y["u"], y["force"], sec, F_T, y["alive"])
    c, _ = sec.cracked()
    hand = 4 * A_S * F_Y * (D - c / 3) / (r["span"] - PLATE)
    assert y["force"] == pytest.approx(hand, rel=0.03)
    assert r["total"] == pytest.approx(y["displacement"], rel=1e-12)
    assert r["ec2"] == pytest.approx(sec.ec2_deflection(r["span"], y["force"], F_T, 1.0), rel=1e-12)
    assert r["shear_elastic"] < r["ec2_bending"] < r["bare_bending"]
    assert r["rest_at_stirrups"] + r["rest_elsewhere"] == pytest.approx(r["rest"], rel=0.05)
    assert 0 < r["broken_near_bar"] <= r["broken"] == int(np.sum(~y["alive"]))
    assert run["stop"] == "displacement"


def test_the_open_section_at_the_peak_balances_the_load(beam):
    """The cut of least concrete tension at the run's peak state, on either side of the load
    plate: the moment of the beams crossing it about the bar's height is the statically
    determinate beam's at that x under the peak force (pins, one load particle: to 1e-8; measured
    3e-11 and 8e-11), the bar's force there at most A_s f_y plus a secant step's overshoot
    (tdem.beams.YIELD_TOL), and the concrete's tension across it non-negative and below the
    bar's force (the most open cut of a beam past its bar's yield)."""
    from tdem.beams import YIELD_TOL
    from tdem.studies.deflection import beam_points, open_section
    pipe, _, run = beam
    pts = beam_points(pipe)
    (x0, x1), xl, force = pts["x_sup"], pts["x_load"], run["peak"]
    for lo, hi in ((xl - 0.3, xl - 0.1), (xl + 0.1, xl + 0.3)):
        s = open_section(pipe, run["at_peak"], (lo, hi))
        x = s["x"]
        assert lo - 1e-9 <= x <= hi + 1e-9
        statics = force * ((x1 - xl) * (x - x0) if x < xl else (xl - x0) * (x1 - x)) / (x1 - x0)
        assert s["moment"] == pytest.approx(statics, rel=1e-8)
        assert 0 < s["steel"] <= A_S * F_Y * (1 + YIELD_TOL)
        assert 0 <= s["tension"] < s["steel"]
