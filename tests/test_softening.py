"""Regularized fracture energy: the saw-tooth softening of concrete beams (concrete.G_F, teeth)."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import CONCRETE, assert_same_run, bar3d, plate, scene
from tdem.model import teeth_for, tooth_capacity, tooth_energy, tooth_ratio, tooth_strain
from tdem.errors import TdemError
from tdem.prediction import Predictor
from tdem.run import prepare, run_scene


def test_the_saw_tooth_law_by_hand():
    # r = 3: eps_i / eps_cr = 3 / (2^-i 2 + 1): 1, 1.5, 2, 2.4 (i = 0..3)
    np.testing.assert_allclose(tooth_strain(np.arange(4), np.full(4, 3.0)), [1.0, 1.5, 2.0, 2.4], rtol=1e-15)
    # N = 2: (1 - 1/2) 1^2 + (1/2 - 1/4) 1.5^2 + 1/4 2^2 = 0.5 + 0.5625 + 1 = 2.0625 brittle energies
    assert tooth_energy(np.array([3.0]), 2)[0] == pytest.approx(2.0625, rel=1e-15)
    assert tooth_energy(np.array([1.0]), 5)[0] == pytest.approx(1.0, rel=1e-15)   # r = 1: brittle
    target = np.array([1.0, 2.0625, 5.4])                 # N = 2 holds (4 - 1) / 2 + 4 = 5.5
    assert tooth_capacity(2) == 5.5 and teeth_for(5.4) == 3 and teeth_for(4.0) == 2
    np.testing.assert_allclose(tooth_energy(tooth_ratio(target, 2), 2), target, rtol=1e-10)
    assert tooth_ratio(np.array([2.0625]), 2)[0] == pytest.approx(3.0, rel=1e-10)
    assert tooth_energy(np.array([1e12]), 2)[0] == pytest.approx(5.5, rel=1e-9)


def one_beam(g_f=None, teeth=None) -> dict:
    """Two particles on a regular grid, one beam along x in pure tension."""
    data = plate((2, 1), randomness=0.0, max_events=50)
    data["geometry"]["box"] = [0.02, 0.01]
    data["support"] = [{"region": "x_min", "fix": ["ux", "uy", "rz"]}]
    data["load"] = [{"region": "x_max", "displacement": {"ux": 1e-6}}]
    if g_f is not None:
        data["concrete"]["G_F"] = g_f
    if teeth is not None:
        data["concrete"]["teeth"] = teeth
    return data


def test_one_beam_follows_its_teeth_and_dissipates_g_f_over_its_section():
    p = prepare(scene(one_beam(g_f=40.0, teeth=4)))
    pred = Predictor(p.model, p.dofmap)
    rows = []
    while True:
        try:
            ev = pred.step()
        except StopIteration:
            break
        rows.append((ev.displacement, ev.force, ev.kind == "sawtooth"))
        if ev.disconnected:
            break
    d, f, soft = (np.array(c) for c in zip(*rows))
    assert list(soft) == [True] * 4 + [False]                 # 4 teeth, then the break
    m, lat = p.model, p.lattice
    area, length = m.ea[0] / CONCRETE["E_b"], lat.beam_length[0]
    r = m.soften[0]
    eps = CONCRETE["eps_cr"] * tooth_strain(np.arange(5), np.full(5, r))
    np.testing.assert_allclose(d / length, eps, rtol=1e-9)                      # where each tooth comes
    np.testing.assert_allclose(f, CONCRETE["E_b"] * 2.0 ** -np.arange(5) * area * eps, rtol=1e-9)
    k = f / d
    released = 0.5 * np.sum((k[:-1] - k[1:]) * d[:-1] ** 2) + 0.5 * k[-1] * d[-1] ** 2
    assert released == pytest.approx(40.0 * area, rel=1e-9)                    # G_F over the section


def one_beam_3d(displacement: dict) -> dict:
    """Two cells of a regular 3D grid (0.02 x 0.01 x 0.01 m): one beam along x, l = 0.01 m,
    A = 1e-4 m^2, clamped at x_min, ``displacement`` imposed at x_max; G_F over 3 teeth."""
    data = bar3d((2, 1, 1), max_events=50)
    data["geometry"]["box"] = [0.02, 0.01, 0.01]
    data["lattice"]["randomness"] = 0.0
    data["concrete"].update(G_F=10.0, teeth=3)
    data["support"] = [{"region": "x_min", "fix": ["ux", "uy", "uz", "rx", "ry", "rz"]}]
    data["load"] = [{"region": "x_max", "displacement": displacement}]
    return data


@pytest.mark.parametrize("displacement", [{"rx": 1e-4}, {"ux": 1e-6, "rx": 1e-4}])
def test_a_tooth_takes_the_same_share_of_ea_ei_and_gj_in_3d(displacement):
    """A saw-tooth stage halves the whole element matrix: after k teeth the beam's torsional
    stiffness is 2^-k G J / l, as its axial one is 2^-k E A / l. One 3D beam twisted (and
    stretched) by the imposed end values u: F / d = 2^-k (E_b A u_x^2 + G J r_x^2) / (l s^2),
    s = max |u|, A = 1e-4, J = 2 alpha A^2 / (4 pi), G = E_b / (2 (1 + nu_b)), nu_b = 0.2;
    twisted alone each tooth comes at the rotation theta_cr eps_k / eps_cr."""
    p = prepare(scene(one_beam_3d(displacement)))
    assert p.lattice.beam_count == 1
    pred = Predictor(p.model, p.dofmap)
    rows = []
    while True:
        ev = pred.step()
        rows.append((ev.displacement, ev.force, ev.kind == "sawtooth"))
        if ev.disconnected:
            break
    d, f, soft = (np.array(c) for c in zip(*rows))
    assert list(soft) == [True] * 3 + [False]
    e_b, a, length = CONCRETE["E_b"], 1e-4, 0.01
    gj = e_b / (2.0 * 1.2) * 2.0 * CONCRETE["alpha"] * a**2 / (4.0 * np.pi)
    ux, rx = displacement.get("ux", 0.0), displacement["rx"]
    k0 = (e_b * a * ux**2 + gj * rx**2) / (length * max(ux, rx) ** 2)
    np.testing.assert_allclose(f / d, k0 * 2.0 ** -np.arange(4), rtol=1e-9)
    if ux == 0.0:
        r = p.model.soften[0]
        np.testing.assert_allclose(d, CONCRETE["theta_cr"] * tooth_strain(np.arange(4), np.full(4, r)),
                                   rtol=1e-9)


def test_saw_tooth_runs_resume_byte_identically(tmp_path):
    data = plate((20, 10), max_events=120)
    data["concrete"]["G_F"] = 60.0
    data["output"]["every"] = 13
    s = run_scene(scene(data), tmp_path / "full")
    run_scene(scene(data), tmp_path / "part", max_events=50)
    run_scene(scene(data), tmp_path / "part", resume=True)
    assert s["softened_beams"] > 0
    assert (tmp_path / "full/curve.csv").read_bytes() == (tmp_path / "part/curve.csv").read_bytes()
    assert_same_run(tmp_path / "full", tmp_path / "part")


@pytest.mark.parametrize("key, value, match", [
    ("G_F", 0.5, r"concrete\.G_F"), ("G_F", "a lot", r"concrete\.G_F"), ("teeth", 0, r"concrete\.teeth"),
    ("G_F", 1.0, r"concrete\.G_F.*below what a brittle beam"),
])
def test_softening_keys_reject_bad_values(key, value, match):
    data = one_beam()
    data["concrete"][key] = value
    with pytest.raises(TdemError, match=match):
        prepare(scene(data))


def test_too_few_teeth_for_g_f_are_refused():
    with pytest.raises(TdemError, match=r"concrete\.teeth.*too few.*at least"):
        prepare(scene(one_beam(g_f=400.0, teeth=2)))


def test_teeth_need_g_f():
    with pytest.raises(TdemError, match=r"concrete\.teeth.*needs G_F"):
        scene(one_beam(teeth=3))
