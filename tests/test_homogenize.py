"""Virtual tension tests (docs/model.md, section 7): isotropy, E proportional to E_b, nu independent
of E_b, mesh independence within the seed scatter, calibration round trip.

Reference values seen when these tests were written (unit box, randomness 1, seeds 0-5):
2D, E_b = 40 GPa, alpha = 0.85: 24^2 E = 33.06 GPa (sd 0.27), nu = 0.178 (sd 0.007);
32^2 E = 32.95 (sd 0.07), nu = 0.180; 64^2 E = 32.84, nu = 0.181.
3D, E_b = 48 GPa, alpha = 0.77: 6^3 E = 35.7 GPa (sd 0.47), nu = 0.133 (sd 0.004);
10^3 E = 34.6, nu = 0.144.
"""
import dataclasses
import functools

import numpy as np
import pytest

from tdem.calibrate import calibrate
from tdem.geometry import Solid
from tdem.homogenize import homogenize
from tdem.lattice import seed_nuclei, tessellate
from tdem.model import build_model
from tdem.scene import Concrete

MATERIAL = {2: Concrete(E_b=40e9, alpha=0.85, eps_cr=1.2e-4, theta_cr=8e-4, nu_b=0.2),
            3: Concrete(E_b=48e9, alpha=0.77, eps_cr=1.2e-4, theta_cr=8e-4, nu_b=0.2)}
SCATTER_CELLS = {2: 24, 3: 6}
SEEDS = range(6)


def unit_box(dim):
    return Solid(dim, np.zeros(dim), np.ones(dim))


def make_lattice(dim, cells, seed):
    rng = np.random.default_rng(seed)
    pts, idx = seed_nuclei(np.zeros(dim), np.ones(dim), (cells,) * dim, 1.0, rng)
    lat = tessellate(pts, unit_box(dim), np.ones(dim) / cells)
    return dataclasses.replace(lat, cell_index=idx)


@functools.cache
def measure(dim, cells, seed, concrete=None):
    """(E per axis (dim,), nu per axis (dim,)) of a cells^dim unit box (cached: read only)."""
    model = build_model(make_lattice(dim, cells, seed), concrete or MATERIAL[dim])
    r = homogenize(model, unit_box(dim))
    axes = "xyz"[:dim]
    return np.array([r[f"E_{a}"] for a in axes]), np.array([r[f"nu_{a}"] for a in axes])


@pytest.fixture(scope="module", params=[2, 3], ids=["2d-24", "3d-6"])
def scatter(request):
    """E (seeds, dim) and nu (seeds, dim) over a few seeds, and their seed standard deviations."""
    dim = request.param
    runs = [measure(dim, SCATTER_CELLS[dim], s) for s in SEEDS]
    e = np.array([r[0] for r in runs])
    nu = np.array([r[1] for r in runs])
    return dim, e, nu, e.std(ddof=1), nu.std(ddof=1)


def test_values_are_physical(scatter):
    """Sanity: E below E_b (beams in series/bending), 0 < nu < 1/dim, non-trivial scatter."""
    dim, e, nu, sd_e, sd_nu = scatter
    e_b = MATERIAL[dim].E_b
    assert np.all((e > 0.5 * e_b) & (e < e_b))
    assert np.all((nu > 0.05) & (nu < 1.0 / dim))
    assert 0 < sd_e < 0.05 * e.mean() and 0 < sd_nu < 0.1 * nu.mean()


def test_isotropy(scatter):
    """Every axis agrees with every other within 3 seed sd, per seed and for the seed mean
    (3 standard errors); same for nu."""
    dim, e, nu, sd_e, sd_nu = scatter
    k = len(SEEDS)
    for a in range(dim):
        for b in range(a + 1, dim):
            assert np.all(np.abs(e[:, a] - e[:, b]) < 3 * sd_e + 1e-9 * e.mean())
            assert np.all(np.abs(nu[:, a] - nu[:, b]) < 3 * sd_nu + 1e-9)
            assert abs(e[:, a].mean() - e[:, b].mean()) < 3 * sd_e / np.sqrt(k)
            assert abs(nu[:, a].mean() - nu[:, b].mean()) < 3 * sd_nu / np.sqrt(k)


@pytest.mark.parametrize("dim, cells", [(2, 16), (3, 4)])
def test_e_linear_in_e_b_and_nu_independent(dim, cells):
    """E(s E_b) = s E(E_b) and nu(s E_b) = nu(E_b), 1e-10 relative, for several s."""
    base = MATERIAL[dim]
    e0, nu0 = measure(dim, cells, 3, base)
    for s in (1.37, 0.025, 11.0):
        e, nu = measure(dim, cells, 3, dataclasses.replace(base, E_b=s * base.E_b))
        np.testing.assert_allclose(e, s * e0, rtol=1e-10)
        np.testing.assert_allclose(nu, nu0, rtol=1e-10)


@pytest.mark.parametrize("dim, coarse, fine", [(2, 32, 64), (3, 6, 10)],
                         ids=["2d-32-64", "3d-6-10"])
def test_mesh_independence(dim, coarse, fine):
    """The fine lattice's E and nu (axes averaged, one seed) lie within 3 seed standard
    deviations of the coarse mean; sd = scatter of single-axis values over 8 coarse seeds.

    Seen: 2D 33.00 GPa (sd 0.16) vs 32.78, nu 0.178 (sd 0.004) vs 0.182: 1.4 and 1.1 sd;
    3D 35.67 GPa (sd 0.45) vs 34.72, nu 0.134 (sd 0.004) vs 0.141: 2.1 and 1.7 sd (3D E still
    falls with size below the 15 particles per unit length of docs/model.md, section 7).
    """
    runs = [measure(dim, coarse, s) for s in range(8)]
    e_c = np.array([r[0] for r in runs])
    nu_c = np.array([r[1] for r in runs])
    e_f, nu_f = measure(dim, fine, 100)
    assert abs(e_f.mean() - e_c.mean()) < 3 * e_c.std(ddof=1)
    assert abs(nu_f.mean() - nu_c.mean()) < 3 * nu_c.std(ddof=1)


def test_calibration_round_trip():
    """calibrate(2D, 32 GPa, 0.2, 16 cells, seeds 1 and 2) returns E and nu at the targets
    (1e-3) as the mean over the seeds, with the seeds' own scatter."""
    r = calibrate(dim=2, e_target=32e9, nu_target=0.2, cells=16, seeds=[1, 2])
    assert r["E"]["mean"] == pytest.approx(32e9, rel=1e-3)
    assert r["nu"]["mean"] == pytest.approx(0.2, rel=1e-3)
    assert 0 < r["E"]["sd"] < 0.05 * 32e9 and 0 < r["nu"]["sd"] < 0.05
    assert r["seeds"] == 2 and r["seed_numbers"] == [1, 2]
    assert 0.02 < r["alpha"] < 5.0 and r["E_b"] > 32e9
