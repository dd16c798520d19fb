"""Members against the references an engineer would use (docs/validation.md): the default scene,
a reinforced 2D beam on pins and plates with calibrated concrete and a yielding bar, against beam
theory and the hand value of its section; a strip of the Mivelaz tie member against the
transformed section and Eurocode 2; the numbers of the tie's report on hand-made seeds."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import tdem
from tdem import metrics, references
from tdem.studies import members, variants
from tdem.geometry import region_particles
from tdem.lattice import KIND_STEEL
from tdem.results import read_lattice
from tdem.run import prepare
from tdem.scene import load_scene

DEFAULT = Path(tdem.__file__).parent / "scenes" / "default.toml"
# the default beam's section as its scene builds it (the scene's header)
B, H, D, SPAN, F_Y = 0.1, 0.2, 0.17, 0.96, 500e6
A_S = np.pi * 0.010 ** 2 / 4
E_C, NU_C, F_C = 32e9, 0.2, 39e6        # scenes/concrete/mivelaz_2d.toml, measured by calibrate


@pytest.fixture(scope="module")
def default_member():
    """The default scene's event loop to its own stop (tdem.studies.members.peak_state) and its pins."""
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


# ------------------------------------------------------------------ a reduced tie
TIE = Path(__file__).resolve().parents[1] / "scenes" / "mivelaz_tie_member.toml"
STRIP = 2 / 12                   # m: two of the tie's twelve bar columns (83 mm per bar)


def tie_strip(seed: int, out: Path) -> dict:
    """A 1.25 m x 0.167 m x 0.42 m strip of the tie member (4 of its bars, the same rho_eff,
    cover and calibrated concrete; 15 x 2 x 5 cells) pulled to 1.0 per mille."""
    import tomllib
    from tdem.run import run_scene
    from tdem.scene import parse_scene
    d = tomllib.loads(TIE.read_text())
    d["seed"] = seed
    d["geometry"]["box"], d["lattice"]["cells"] = [1.25, STRIP, 0.42], [15, 2, 5]
    d["rebar"] = [b for b in d["rebar"] if b["points"][0][1] < STRIP]
    for b in d["rebar"]:
        b["points"][1][0] = 1.25
    d["analysis"] = {"max_events": 2000, "stop_displacement": 1.25e-3}
    d["output"] = {"every": 10, "vtu": False, "render": False}
    sc = parse_scene(d, TIE)
    run_scene(sc, out)
    ref = members.tie_references(sc, E_C, 2.6e6)
    res = members.tie_seed(out, ref, strains=(1.0e-3,))
    k_tr = references.transformed_axial_stiffness(E_C, ref["A_c"], 200e9, ref["A_s"],
                                                  variants.layer_length(read_lattice(out)))
    return {"ref": ref, "k0": res["k0"] / k_tr, "F_cr": res["F_cr"] / ref["F_tr"], **res["stages"][0],
            "bond": members.tie_bond(out, ref, d["concrete"]["eps_cr"])}


@pytest.fixture(scope="module")
def strips(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("strip")
    return [tie_strip(s, tmp / f"seed-{s}") for s in (1, 2)]


def test_the_tie_strip_against_the_transformed_section_and_eurocode_2(strips):
    """Mean of seeds 1 and 2. Pre-cracking stiffness against (E_c A_c + (E_s - E_c) A_s) / L_n
    (measured +2.5 / -0.1 %): within 4 %. First cracking (envelope before the first 20 % drop)
    against f_t (A_c + (n - 1) A_s) = 2.6 MPa x (0.07 + 5.25 x 8.04e-4) m^2 = 193.0 kN
    (measured -6.2 / -6.0 %): within 10 %, the target.
    At 1.0 per mille: 3 and 4 cracks, mean spacing 0.393 / 0.328 m inside EC2's band s_r,max / 1.7
    = 0.239 to s_r,max = 0.407 m (rho_eff = 0.0201, c = 40 mm, phi 16); largest width 0.545 /
    0.433 mm against w_k = 0.429 / 0.422 mm at the state's steel stress: within 30 %."""
    ref = strips[0]["ref"]
    assert ref["F_tr"] == pytest.approx(192.98e3, rel=1e-4)
    assert ref["s_rmax"] == pytest.approx(0.4066, abs=1e-4)
    assert ref["s_rm"] == pytest.approx(0.2392, abs=1e-4)
    mean = {k: np.mean([s[k] for s in strips]) for k in ("k0", "F_cr", "n", "s_mean", "w_max", "w_k")}
    assert mean["k0"] == pytest.approx(1.0, abs=0.04)
    assert mean["F_cr"] == pytest.approx(1.0, abs=0.10)
    assert 3 <= mean["n"] <= 1.25 / ref["s_rm"]
    assert ref["s_rm"] <= mean["s_mean"] <= ref["s_rmax"]
    assert mean["w_max"] == pytest.approx(mean["w_k"], rel=0.30)


def test_the_tie_strips_bar_layers_follow_the_steel(strips):
    """Bars without slip (docs/model.md, section 6: the bar's particles are concrete particles): at
    1.0 per mille the two outer layers of the strip, whose particles are on bars (96-100 %), have no
    cell whose mean axial strain is below 2.7 eps_cr (measured smallest 7.0 / 6.5 and 3.5 / 2.8
    eps_cr), while the middle layer, with no bar particle, keeps cells below eps_cr (0.49 and -2.3):
    the concrete on the bars is cracked in every cell. Of the beams within 25.8 degrees of the axis
    (|cos| >= 0.9) 92 / 91 % are broken (within 0.05), of those more than 72.5 degrees off it
    (|cos| < 0.3) 4 / 9 % (under 0.15)."""
    for s in strips:
        layers = s["bond"]["layers"]
        assert [round(layer["bar"], 1) for layer in layers] in ([1.0, 0.2, 0.0, 0.2, 1.0], [1.0, 0.2, 0.0, 0.1, 1.0])
        assert min(layers[0]["min"], layers[4]["min"]) > 2.7
        assert layers[2]["min"] < 1.0
        angles = s["bond"]["angles"]
        assert angles[-1]["broken"] == pytest.approx(0.915, abs=0.05)
        assert angles[0]["broken"] < 0.15


def test_layer_strains_and_broken_angles_on_a_hand_made_lattice():
    """Four particles in two z-layers, two x-columns 0.1 m apart; u_x = 1e-3 x in layer 0 and
    2e-3 x in layer 1: cell strains 1e-3 and 2e-3, over eps_cr = 1.5e-3: 2/3 (intact) and 4/3
    (cracked); jumps 1e-4 and 2e-4 m; layer 1 is all on a bar. Beams at cos 1, 0.95, 0.5 and 0.1 to x, one steel; the
    ones at 1 and 0.5 broken: shares 1/2 in [0.9, 1], 1 in [0.3, 0.6), 0 in [0, 0.3)."""
    from types import SimpleNamespace
    from tdem.lattice import KIND_STEEL
    pts = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.0, 0, 1], [0.1, 0, 1]])
    lat = SimpleNamespace(points=pts, cell_index=np.array([[0, 0, 0], [1, 0, 0], [0, 0, 1], [1, 0, 1]]),
                          particle_bar=np.array([-1, -1, 0, 0]))
    u = np.zeros((4, 6))
    u[:, 0] = np.array([1e-3, 1e-3, 2e-3, 2e-3]) * pts[:, 0]
    rows = members.layer_strains(lat, u, 1.5e-3)
    assert [(r["bar"], r["min"], r["median"], r["intact"], r["jump"]) for r in rows] == \
        pytest.approx([(0.0, 2 / 3, 2 / 3, 1.0, 1e-4), (1.0, 4 / 3, 4 / 3, 0.0, 2e-4)], rel=1e-12)
    cos = np.array([1.0, 0.95, 0.5, 0.1, 1.0])
    normals = np.column_stack([cos, np.sqrt(1 - cos ** 2), np.zeros(5)])
    lat = SimpleNamespace(beam_normal=normals, beam_kind=np.array([0, 2, 0, 0, KIND_STEEL]))
    shares = members.broken_by_angle(lat, np.array([0, 2]))
    assert [(a["beams"], a["broken"]) for a in shares] == [(1, 0.0), (1, 1.0), (0, 0.0), (2, 0.5)]


def fake_seed(f_cr, share, n0, **at_1):
    """A tie_seed-like dict: two stages, every STAGE_KEYS value 0 but n at stage 0 and ``at_1``."""
    zero = dict.fromkeys(members.STAGE_KEYS, 0.0)
    return {"F_cr": f_cr, "bar_share": share, "stages": [{**zero, "n": n0}, {**zero, **at_1}]}


def test_the_tie_reports_numbers_over_seeds():
    """Two seeds: F_cr 100 and 120 N (mean 110, sd 10 sqrt 2); bar shares 0.8 and 0.6 of the
    early beams (0.7), 0.2 of all; at stage 1 w_max / w_mean 3 and 2 (2.5), w_max / w_k 1.5 and
    1 (1.25), strain / deps_ec2 2 and 1 (1.5), k_t 0.5, mean spacing 0.25 m; crack counts 3 and
    5 at stage 0: 4 +- sqrt 2. Plain lattices 90 and 110 N (100), remeshed 80 and 100 (90). Runs
    of 100 and 200 events (150 +- 50 sqrt 2), 60 and 120 s: 3 min in all."""
    seeds = [fake_seed(100.0, (0.8, 0.2), 3, strain=1e-3, deps_ec2=0.5e-3, w_max=0.3, w_mean=0.1, w_k=0.2,
                       k_t=0.4, s_mean=0.3),
             fake_seed(120.0, (0.6, 0.2), 5, strain=1e-3, deps_ec2=1e-3, w_max=0.2, w_mean=0.1, w_k=0.2,
                       k_t=0.6, s_mean=0.2)]
    k = members.tie_mechanisms(seeds, [{"plain": 90.0, "remeshed": 80.0}, {"plain": 110.0, "remeshed": 100.0}])
    assert k["F_cr"] == pytest.approx((110.0, 10 * np.sqrt(2)), rel=1e-12)
    assert {key: k[key] for key in ("plain", "remeshed", "early", "share", "k_t", "s_mean", "ratio", "wk", "de")} \
        == pytest.approx({"plain": 100.0, "remeshed": 90.0, "early": 0.7, "share": 0.2, "k_t": 0.5,
                          "s_mean": 0.25, "ratio": 2.5, "wk": 1.25, "de": 1.5}, rel=1e-12)
    stages = members.stage_stats(seeds)
    assert len(stages) == 2 and stages[0]["n"] == pytest.approx((4.0, np.sqrt(2)), rel=1e-12)
    runs = members.run_stats([{"events": 100, "wall_seconds": 60.0}, {"events": 200, "wall_seconds": 120.0}])
    assert runs["events"] == pytest.approx((150.0, 50 * np.sqrt(2)), rel=1e-12) and runs["minutes"] == 3.0


PERA = Path(__file__).resolve().parents[1] / "scenes" / "pera_beam.toml"


def test_the_pera_beams_hand_values_against_a_hand_calculation():
    """scenes/pera_beam.toml, the beam as built (bottom bars 44 mm above the soffit), on SSNL119's
    materials (E_c 37.272 GPa, f_c 40.963 MPa, f_y 400 MPa), span 5.0 m, worked by hand: the
    stirrups are not bars along x; A_s = 2 phi32 = 1608.5 mm^2, d = 0.456 m,
    a = A_s f_y / (0.85 f_c b) = 92.39 mm, M_y = A_s f_y (d - a/2) = 263.67 kN m,
    P_y = 4 M_y / L = 210.93 kN; EC2 V_Rc = 0.18 k (100 rho f_ck)^(1/3) b d with k = 1.6623,
    rho = 0.017637: 113.65 kN, so 227.30 kN of central load; I_tr = 2.3852e-3 m^4 (n = 5.366,
    centroid 237.4 mm up), L^3 / (48 E I) = 2.9293e-8 m/N, L / (4 (5/6) G A) = 9.659e-10 m/N:
    k = 33.05 kN/mm."""
    from tdem.studies.members import beam_hand_values
    from tdem.studies.variants import horizontal_bars
    sc = load_scene(PERA)
    bars = horizontal_bars(sc)
    assert [y for y, _ in bars] == [0.044, 0.468]
    assert bars[0][1] == pytest.approx(1608.5e-6, rel=1e-4) and bars[1][1] == pytest.approx(100.53e-6, rel=1e-4)
    assert sum(1 for b in sc.rebars if b.points[0][0] == b.points[-1][0]) == 52     # stirrups every 0.1 m
    h = beam_hand_values(sc, 5.0, 37.272e9, 0.2, 40.963e6)
    assert h["P_y"] == pytest.approx(210.93e3, rel=1e-4)
    assert h["P_Rc"] == pytest.approx(227.30e3, rel=1e-4)
    assert h["k_theory"] == pytest.approx(33.05e6, rel=1e-3)


def test_deflection_parts_of_the_uncracked_default_beam(tmp_path):
    """tdem.studies.members.deflection_parts at the default scene's first event (intact, elastic): the
    deflection is beam theory's bending + shear of the transformed section within 4 % (measured
    -2.0 %), and the plane sections' fitted rotations give 92.5 % of its bending part (within
    3 points: the fit over a random lattice's particles, near the plates too, undercounts the
    rotations a little); the rest is the remainder."""
    from dataclasses import replace
    from tdem.run import run_scene
    sc = load_scene(DEFAULT)
    sc = replace(sc, analysis=replace(sc.analysis, max_events=2),
                 output=replace(sc.output, every=1, vtu=False, render=False))
    run_scene(sc, tmp_path / "o")
    (r,) = members.deflection_parts(tmp_path / "o", sc, (0.0,), envelope=0.0)
    assert r["event"] == 1
    sec = references.Section(B, H, E_C, NU_C, 200e9, ((H - D, A_S),))
    bend, shear = sec.flexibility(SPAN)
    assert r["deflection"] == pytest.approx(r["force"] * (bend + shear), rel=0.04)
    assert r["rotation"] / (r["force"] * bend) == pytest.approx(0.925, abs=0.03)
    assert r["rotation"] + r["rest"] == pytest.approx(r["deflection"], rel=1e-12)
