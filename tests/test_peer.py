"""The peer's bonds (tdem.studies.peer): a linearized BPM rotational bond with kr = EA/l, ks = 12 EI/l^3,
kb = EI/l, kt = GJ/l is the Euler-Bernoulli beam; the scaled masses bound the highest frequency."""
import dataclasses

import numpy as np
import pytest

from tdem.assembly import assemble
from tdem.beams import element_matrices
from tdem.geometry import Solid
from tdem.lattice import seed_nuclei, tessellate
from tdem.model import build_model
from tdem.studies.peer import bpm_bonds, bpm_element_matrices, path_work, scaled_masses
from tdem.scene import Concrete

CONCRETE = Concrete(E_b=40e9, alpha=0.85, eps_cr=1.2e-4, theta_cr=8e-4, nu_b=0.2)


def model(dim, cells=4):
    pts, idx = seed_nuclei(np.zeros(dim), np.ones(dim), (cells,) * dim, 1.0, np.random.default_rng(0))
    lat = tessellate(pts, Solid(dim, np.zeros(dim), np.ones(dim)), np.ones(dim) / cells)
    return build_model(dataclasses.replace(lat, cell_index=idx), CONCRETE)


@pytest.mark.parametrize("dim", [2, 3])
def test_bpm_bond_is_the_beam(dim):
    m = model(dim)
    lat, b = m.lattice, bpm_bonds(m)
    beam = element_matrices(dim, lat.beam_normal, lat.beam_length, m.ea, m.ei, m.gj)
    bond = bpm_element_matrices(dim, lat.beam_normal, lat.beam_length, b["kr"], b["ks"], b["kb"], b["kt"])
    assert np.abs(bond - beam).max() <= 1e-12 * np.abs(beam).max()
    assert np.allclose(b["fcr"], m.ea * CONCRETE.eps_cr)


@pytest.mark.parametrize("dim", [2, 3])
def test_scaled_masses_bound_the_highest_frequency(dim):
    m = model(dim)
    mass, inertia = scaled_masses(m)
    tr = 2 if dim == 2 else 3
    diag = np.column_stack([np.repeat(mass[:, None], tr, 1),
                            np.repeat(inertia[:, None], m.dofs_per_particle - tr, 1)]).ravel()
    s = 1.0 / np.sqrt(diag)
    w2 = np.linalg.eigvalsh(assemble(m).toarray() * s[:, None] * s[None, :]).max()
    assert 0.3 < w2 <= 1.0 + 1e-12


def test_path_work_of_a_saw_tooth():
    """Elastic to the first event (k = 2 N/m), then half the stiffness past it: k u^2 / 2 pieces."""
    w = path_work([1.0, 3.0], [2.0, 3.0], 2.0, samples=200001)
    assert w == pytest.approx(2.0 * 1.0**2 / 2 + 1.0 * (2.0**2 - 1.0**2) / 2, rel=1e-5)
