"""Bar link rules for members: link = "composite" gives the transformed-section stiffness."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from tdem.homogenize import axis_layers, uniaxial
from tdem.model import build_model, composite_chain_links
from tdem.prediction import Predictor
from tdem.run import prepare
from tdem.scene import load_scene

ROOT = Path(__file__).resolve().parent.parent
E_S = 200e9


def small_tie(link: str):
    """scenes/mivelaz_tie_small.toml (1.25 x 1.0 x 0.42 m, 2 x 12 phi16) with its bars' link."""
    scene = load_scene(ROOT / "scenes" / "mivelaz_tie_small.toml")
    return dataclasses.replace(scene, rebars=tuple(dataclasses.replace(b, link=link)
                                                   for b in scene.rebars))


def k0(pipe) -> float:
    ev = Predictor(pipe.model, pipe.dofmap).step()
    return ev.force / ev.displacement


@pytest.fixture(scope="module")
def plain_modulus():
    """E_c of the plain lattice of the same box (no bar, no remeshing) along x."""
    scene = small_tie("replace")
    pipe = prepare(dataclasses.replace(scene, rebars=()))
    return uniaxial(pipe.model, pipe.solid, 0)[0]


@pytest.mark.parametrize("link, within", [("composite", 0.05)])
def test_small_tie_meets_the_transformed_section(link, within, plain_modulus):
    """k0 = (E_c A_c + (E_s - E_c) A_s) / L_n, E_c the plain lattice's own modulus, L_n the
    distance between the mean positions of the held and the driven layers."""
    pipe = prepare(small_tie(link))
    first, last = axis_layers(pipe.lattice, 0)
    l_n = pipe.lattice.points[last, 0].mean() - pipe.lattice.points[first, 0].mean()
    a_c, a_s = 1.0 * 0.42, 24 * np.pi * 0.016**2 / 4
    k_tr = (plain_modulus * a_c + (E_S - plain_modulus) * a_s) / l_n
    assert k0(pipe) == pytest.approx(k_tr, rel=within)


def test_the_other_rules_miss_it(plain_modulus):
    """The same reference separates the rules: replace is far too soft, parallel too stiff."""
    ks = {}
    for link in ("replace", "parallel", "composite"):
        ks[link] = k0(prepare(small_tie(link)))
    assert ks["replace"] < 0.8 * ks["composite"]
    assert ks["parallel"] > 1.05 * ks["composite"]


def test_composite_chain_links_keep_beta_minus_the_bar_area():
    scene = small_tie("composite")
    pipe = prepare(scene)
    lat = pipe.lattice
    parallel = build_model(lat, scene.concrete, small_tie("parallel").rebars)
    chain = composite_chain_links(lat, 0)
    ratio = pipe.model.ea[chain] / parallel.ea[chain]
    beta = ratio + np.pi * 0.016**2 / 4 / lat.beam_facet[chain]
    assert np.allclose(beta, beta[0], rtol=1e-12) and 0.5 < beta[0] < 1.0
    others = ~np.any([composite_chain_links(lat, b) for b in range(len(scene.rebars))], axis=0)
    assert np.array_equal(pipe.model.ea[others], parallel.ea[others])


def test_the_correction_gives_the_remeshed_concrete_the_plain_modulus(plain_modulus):
    """Without its steel, the tie's remeshed concrete with the chain links at beta (the bar
    area left in) is as stiff along x as the plain lattice, to the secant iteration's 1e-4:
    remeshing alone does not change E."""
    scene = small_tie("composite")
    pipe = prepare(scene)
    lat = pipe.lattice
    parallel = build_model(lat, scene.concrete, small_tie("parallel").rebars)
    chain = np.any([composite_chain_links(lat, b) for b in range(len(scene.rebars))], axis=0)
    beta = (pipe.model.ea[chain] / parallel.ea[chain] + np.pi * 0.016**2 / 4 / lat.beam_facet[chain])[0]
    scale = np.where(chain, beta, np.where(lat.beam_kind == 1, 0.0, 1.0))
    concrete = dataclasses.replace(parallel, ea=parallel.ea * scale, ei=parallel.ei * scale,
                                   gj=parallel.gj * scale)
    assert uniaxial(concrete, pipe.solid, 0)[0] == pytest.approx(plain_modulus, rel=2e-4)


def test_small_beam_bars_stiffen_it_as_the_transformed_section_says():
    """scenes/pera_3pb_small.toml (6 cells deep): the coarse plain lattice is itself about 12 %
    stiffer in bending than beam theory, so the bar rule is checked on what it adds: k0 of the
    reinforced beam over k0 of the plain one, against the beam-theory ratio for I_tr (n = E_s /
    E_c, 2 phi32 at 32 mm, 2 phi8 at 468 mm) over I (bending plus shear, kappa = 5/6, L = 4.917 m
    between the support boxes' centres), E_c and nu of the plain lattice. Within 5 %."""
    scene = load_scene(ROOT / "scenes" / "pera_3pb_small.toml")
    composite = dataclasses.replace(scene, rebars=tuple(dataclasses.replace(b, link="composite")
                                                        for b in scene.rebars))
    plain = prepare(dataclasses.replace(scene, rebars=()))
    e_c, nu = uniaxial(plain.model, plain.solid, 0)
    b, h, span = 0.2, 0.5, 4.917
    bars = [(2 * np.pi * 0.032**2 / 4, 0.032), (2 * np.pi * 0.008**2 / 4, 0.468)]
    n = E_S / e_c
    area = b * h + sum((n - 1) * a for a, _ in bars)
    yc = (b * h * h / 2 + sum((n - 1) * a * y for a, y in bars)) / area
    i_tr = b * h**3 / 12 + b * h * (h / 2 - yc) ** 2 + sum((n - 1) * a * (y - yc) ** 2 for a, y in bars)
    shear = span / (4 * 5 / 6 * e_c / (2 * (1 + nu)) * b * h)

    def theory(inertia):
        return 1 / (span**3 / (48 * e_c * inertia) + shear)
    ratio = theory(i_tr) / theory(b * h**3 / 12)
    assert k0(prepare(composite)) / k0(plain) == pytest.approx(ratio, rel=0.05)


def test_a_bar_across_the_axis_needs_no_remeshing_correction():
    """A composite bar along the diagonal of a 1.2 x 0.6 x 0.6 m box on the regular grid
    (12 x 6 x 6 cells): moving its nuclei onto it makes the lattice softer along x, not stiffer
    (-1.5 % without correction), so there is no stiffening to take out and beta is 1. Before,
    the secant search ran away (beta 37) and the valid scene ended in exit 1."""
    from helpers import bar3d, scene
    from tdem.run import _chain_beta, make_solid, prepare
    data = bar3d((12, 6, 6)) | {"seed": 3}
    data["geometry"] = {"box": [1.2, 0.6, 0.6]}
    data["lattice"]["randomness"] = 0.0
    data["rebar"] = [{"points": [[0.0, 0.0, 0.0], [1.2, 0.6, 0.6]], "diameter": 0.016, "link": "composite"}]
    sc = scene(data)
    pipe = prepare(sc)
    assert _chain_beta(sc, make_solid(sc), pipe.lattice) == 1.0
    assert (pipe.lattice.beam_kind == 1).sum() == 11       # its steel beams (nuclei merged along it)

