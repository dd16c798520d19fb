"""Global stiffness (docs/model.md, section 2): symmetry, semi-definiteness, rigid-body null
space."""
import dataclasses

import numpy as np
import pytest

from tdem.assembly import assemble, element_stack, rigid_modes
from tdem.geometry import Solid
from tdem.lattice import seed_nuclei, tessellate
from tdem.model import build_model
from tdem.scene import Concrete

CONCRETE = Concrete(E_b=40e9, alpha=0.85, eps_cr=1.2e-4, theta_cr=8e-4, nu_b=0.2)
RIGID = {2: 3, 3: 6}


def make_model(dim, cells, seed=0, randomness=1.0):
    rng = np.random.default_rng(seed)
    pts, idx = seed_nuclei(np.zeros(dim), np.ones(dim), (cells,) * dim, randomness, rng)
    lat = tessellate(pts, Solid(dim, np.zeros(dim), np.ones(dim)), np.ones(dim) / cells)
    return build_model(dataclasses.replace(lat, cell_index=idx), CONCRETE)


@pytest.fixture(scope="module", params=[(2, 5), (3, 3)], ids=["2d-5x5", "3d-3x3x3"])
def small(request):
    dim, cells = request.param
    model = make_model(dim, cells, seed=4)
    k = assemble(model)
    return model, k, np.linalg.eigvalsh(k.toarray())


def test_symmetric(small):
    model, k, _ = small
    n = model.lattice.particle_count * model.dofs_per_particle
    assert k.shape == (n, n)
    assert abs(k - k.T).max() <= 1e-14 * abs(k).max()


def test_positive_semidefinite_with_rigid_null_space(small):
    """Eigenvalues >= -1e-12 max; exactly 3 (2D) / 6 (3D) below 1e-10 of the largest, and the
    next one clearly above (the lattice is connected and bends: no mechanism)."""
    model, _, w = small
    top = w[-1]
    assert w[0] > -1e-12 * top
    zero = int(np.sum(w < 1e-10 * top))
    assert zero == RIGID[model.dim]
    assert w[zero] > 1e-6 * top


def test_rigid_modes_are_the_null_space(small):
    """K @ mode = 0 (1e-12 relative to ||K|| ||mode||) and the modes span the whole null space."""
    model, k, w = small
    lat = model.lattice
    modes = rigid_modes(lat.points, lat.dim)
    assert modes.shape == (lat.particle_count * model.dofs_per_particle, RIGID[lat.dim])
    assert np.linalg.matrix_rank(modes) == RIGID[lat.dim]
    knorm = np.abs(k).sum(axis=1).max()                      # infinity norm of K
    for m in modes.T:
        assert np.abs(k @ m).max() <= 1e-12 * knorm * np.abs(m).max()
    # the eigenvectors of the zero eigenvalues lie in span(modes)
    _, vecs = np.linalg.eigh(k.toarray())
    null = vecs[:, : RIGID[lat.dim]]
    q, _ = np.linalg.qr(modes)
    assert np.linalg.norm(null - q @ (q.T @ null)) < 1e-8


@pytest.mark.parametrize("dim", [2, 3])
def test_rigid_modes_about_any_centre(dim):
    """Rotations about an arbitrary centre are rigid too (K m = 0), on a larger regular grid."""
    model = make_model(dim, 6 if dim == 2 else 3, randomness=0.0)
    k = assemble(model)
    centre = np.array([3.0, -2.0, 0.5][:dim])
    modes = rigid_modes(model.lattice.points, dim, center=centre)
    knorm = np.abs(k).sum(axis=1).max()
    assert np.abs(k @ modes).max() <= 1e-12 * knorm * np.abs(modes).max()


@pytest.mark.parametrize("dim", [2, 3])
def test_element_rank_and_sum(dim):
    """Each element matrix has rank 3 (2D) / 6 (3D) — the rank of the downdate in docs/model.md,
    section 4 — and K is their sum: assembling disjoint halves adds up to the whole."""
    model = make_model(dim, 5 if dim == 2 else 3, seed=2)
    ke = element_stack(model)
    sv = np.linalg.svd(ke, compute_uv=False)
    rank = np.sum(sv > 1e-12 * sv[:, :1], axis=1)
    assert np.all(rank == RIGID[dim])
    rng = np.random.default_rng(0)
    half = rng.random(model.lattice.beam_count) < 0.5
    whole = assemble(model)
    parts = assemble(model, active=half) + assemble(model, active=~half)
    assert abs(whole - parts).max() <= 1e-14 * abs(whole).max()
    assert abs(assemble(model, active=np.zeros_like(half))).max() == 0
