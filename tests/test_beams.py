"""Beam physics against answers known in advance (docs/model.md, sections 2 and 3).

- element_matrices against the textbook local Euler-Bernoulli matrices rotated to the global frame;
- single-beam closed forms (axial EA/l, cantilever P l^3/3EI and P l^2/2EI, torsion GJ/l);
- the Taichi kernels (internal forces, critical factors, argmin) against numpy references.
"""
import dataclasses

import numpy as np
import pytest

from tdem.assembly import assemble
from tdem.beams import element_matrices
from tdem.geometry import Solid
from tdem.kernels import TUNE_LAUNCHES, BeamKernels, _chunking, _finish_min
from tdem.lattice import seed_nuclei, tessellate
from tdem.model import build_model
from tdem.scene import Concrete

CONCRETE = Concrete(E_b=40e9, alpha=0.85, eps_cr=1.2e-4, theta_cr=8e-4, nu_b=0.2)
ND = {2: 3, 3: 6}


def make_model(dim, cells, seed=0):
    """A random unit-box lattice (randomness 1) with concrete beams."""
    rng = np.random.default_rng(seed)
    pts, idx = seed_nuclei(np.zeros(dim), np.ones(dim), (cells,) * dim, 1.0, rng)
    lat = tessellate(pts, Solid(dim, np.zeros(dim), np.ones(dim)), np.ones(dim) / cells)
    return build_model(dataclasses.replace(lat, cell_index=idx), CONCRETE)


@pytest.fixture(scope="module", params=[2, 3], ids=["2d", "3d"])
def model(request):
    dim = request.param
    return make_model(dim, 8 if dim == 2 else 4, seed=3)


def random_axis(dim, rng):
    n = rng.normal(size=dim)
    return n / np.linalg.norm(n)


def completion(n, rng):
    """A proper orthonormal frame (rows e1 = n, e2, e3) with a random e2 (3D) / the rotated n (2D)."""
    if len(n) == 2:
        return np.array([n, [-n[1], n[0]]])
    v = rng.normal(size=3)
    e2 = v - v.dot(n) * n
    e2 /= np.linalg.norm(e2)
    return np.array([n, e2, np.cross(n, e2)])


def textbook_local(dim, l, ea, ei, gj):
    """The local Euler-Bernoulli stiffness: 2D frame element (u, v, theta) x 2, 6x6;
    3D (u, v, w, theta_x, theta_y, theta_z) x 2, 12x12 with Iy = Iz and torsion GJ/l."""
    a, t = ea / l, gj / l
    k1, k2, k3, k4 = 12 * ei / l**3, 6 * ei / l**2, 4 * ei / l, 2 * ei / l
    if dim == 2:
        return np.array([
            [a, 0, 0, -a, 0, 0],
            [0, k1, k2, 0, -k1, k2],
            [0, k2, k3, 0, -k2, k4],
            [-a, 0, 0, a, 0, 0],
            [0, -k1, -k2, 0, k1, -k2],
            [0, k2, k4, 0, -k2, k3]])
    k = np.zeros((12, 12))
    k[np.ix_([0, 6], [0, 6])] = [[a, -a], [-a, a]]
    k[np.ix_([3, 9], [3, 9])] = [[t, -t], [-t, t]]
    # bending in the local x-y plane: (v, theta_z)
    k[np.ix_([1, 5, 7, 11], [1, 5, 7, 11])] = [
        [k1, k2, -k1, k2], [k2, k3, -k2, k4], [-k1, -k2, k1, -k2], [k2, k4, -k2, k3]]
    # bending in the local x-z plane: (w, theta_y), opposite coupling sign
    k[np.ix_([2, 4, 8, 10], [2, 4, 8, 10])] = [
        [k1, -k2, -k1, -k2], [-k2, k3, k2, k4], [-k1, k2, k1, k2], [-k2, k4, k2, k3]]
    return k


def textbook_global(dim, n, l, ea, ei, gj, rng):
    frame = completion(n, rng)
    if dim == 2:
        r = np.eye(3)
        r[:2, :2] = frame
        t = np.kron(np.eye(2), r)
    else:
        t = np.kron(np.eye(4), frame)
    return t.T @ textbook_local(dim, l, ea, ei, gj) @ t


# ------------------------------------------------------------------ element matrix
@pytest.mark.parametrize("dim", [2, 3])
def test_element_matrix_is_textbook_rotated(dim):
    """1e-12 relative (Frobenius) on 20 random oblique beams, each against two completions."""
    rng = np.random.default_rng(11)
    b = 20
    normal = np.array([random_axis(dim, rng) for _ in range(b)])
    length = rng.uniform(0.01, 2.0, b)
    ea, ei, gj = rng.uniform(1e6, 1e9, b), rng.uniform(1e2, 1e5, b), rng.uniform(1e2, 1e5, b)
    k = element_matrices(dim, normal, length, ea, ei, gj)
    assert k.shape == (b, 2 * ND[dim], 2 * ND[dim])
    for e in range(b):
        for _ in range(2):   # any orthonormal completion of n is a valid local frame
            ref = textbook_global(dim, normal[e], length[e], ea[e], ei[e], gj[e], rng)
            err = np.linalg.norm(k[e] - ref) / np.linalg.norm(ref)
            assert err < 1e-12, (e, err)


def test_2d_element_matrix_is_the_3d_one_restricted():
    """A 2D beam is the 3D one with n_z = 0 on the dofs (ux, uy, rz) of each end: bitwise."""
    rng = np.random.default_rng(12)
    b = 50
    normal = np.array([random_axis(2, rng) for _ in range(b)])
    length, ea, ei, gj = (rng.uniform(0.1, 2.0, b) for _ in range(4))
    k3 = element_matrices(3, np.c_[normal, np.zeros(b)], length, ea, ei, gj)
    keep = [0, 1, 5, 6, 7, 11]
    assert np.array_equal(element_matrices(2, normal, length, ea, ei, gj),
                          k3[:, keep][:, :, keep])


def clamped_tip(dim, n, l, ea, ei, gj, load):
    """Tip displacement (u, r) of a beam clamped at i under a tip load (force, moment)."""
    nd = ND[dim]
    k = element_matrices(dim, n[None], np.array([l]), np.array([ea]), np.array([ei]),
                         np.array([gj]))[0]
    x = np.linalg.solve(k[nd:, nd:], load)
    return (x[:2], x[2]) if dim == 2 else (x[:3], x[3:])


BEAM = dict(l=0.37, ea=2.3e7, ei=4.1e4, gj=2.9e4)


@pytest.mark.parametrize("dim", [2, 3])
def test_axial_stiffness(dim):
    """A tip force P n gives u = P l / EA along n and nothing else (1e-10 relative)."""
    rng = np.random.default_rng(5)
    n = random_axis(dim, rng)
    p = 1.3e3
    load = np.zeros(ND[dim])
    load[:dim] = p * n
    u, r = clamped_tip(dim, n, **BEAM, load=load)
    stiffness = p / u.dot(n)
    assert stiffness == pytest.approx(BEAM["ea"] / BEAM["l"], rel=1e-10)
    assert np.linalg.norm(u - u.dot(n) * n) < 1e-10 * abs(u.dot(n))
    assert np.linalg.norm(r) < 1e-10 * abs(u.dot(n)) / BEAM["l"]


@pytest.mark.parametrize("dim", [2, 3])
def test_cantilever_tip_force(dim):
    """A tip force P t (t normal to n): deflection P l^3 / 3EI along t, rotation P l^2 / 2EI
    about n x t (positive rz in 2D, t = (-n_y, n_x)); 1e-10 relative."""
    rng = np.random.default_rng(6)
    n = random_axis(dim, rng)
    t = completion(n, rng)[1]
    p = 7.0e2
    load = np.zeros(ND[dim])
    load[:dim] = p * t
    u, r = clamped_tip(dim, n, **BEAM, load=load)
    l, ei = BEAM["l"], BEAM["ei"]
    defl, rot = p * l**3 / (3 * ei), p * l**2 / (2 * ei)
    assert u.dot(t) == pytest.approx(defl, rel=1e-10)
    assert np.linalg.norm(u - u.dot(t) * t) < 1e-10 * defl
    if dim == 2:
        assert r == pytest.approx(rot, rel=1e-10)
    else:
        np.testing.assert_allclose(r, rot * np.cross(n, t), rtol=0, atol=1e-10 * rot)


@pytest.mark.parametrize("dim", [2, 3])
def test_cantilever_tip_moment(dim):
    """A tip moment M about n x t: rotation M l / EI, deflection M l^2 / 2EI along t."""
    rng = np.random.default_rng(7)
    n = random_axis(dim, rng)
    t = completion(n, rng)[1]
    m = 55.0
    load = np.zeros(ND[dim])
    if dim == 2:
        load[2] = m
    else:
        load[3:] = m * np.cross(n, t)
    u, r = clamped_tip(dim, n, **BEAM, load=load)
    l, ei = BEAM["l"], BEAM["ei"]
    assert u.dot(t) == pytest.approx(m * l**2 / (2 * ei), rel=1e-10)
    rot = r if dim == 2 else r.dot(np.cross(n, t))
    assert rot == pytest.approx(m * l / ei, rel=1e-10)


def test_torsion_3d():
    """A tip torque T n: twist T l / GJ about n, no translation (1e-10 relative)."""
    rng = np.random.default_rng(8)
    n = random_axis(3, rng)
    torque = 12.0
    load = np.zeros(6)
    load[3:] = torque * n
    u, r = clamped_tip(3, n, **BEAM, load=load)
    twist = r.dot(n)
    assert torque / twist == pytest.approx(BEAM["gj"] / BEAM["l"], rel=1e-10)
    assert np.linalg.norm(r - twist * n) < 1e-10 * twist
    assert np.linalg.norm(u) < 1e-10 * twist * BEAM["l"]


@pytest.mark.parametrize("dim", [2, 3])
def test_sections_from_facets(dim):
    """docs/model.md, section 2: 2D A = h t, I = alpha t h^3 / 12, no torsion; 3D A = facet area,
    I = alpha A^2 / (4 pi), GJ = E_b / (2 (1 + nu_b)) (I_y + I_z); all times E_b (1e-14)."""
    rng = np.random.default_rng(1)
    pts, idx = seed_nuclei(np.zeros(dim), np.ones(dim), (5,) * dim, 1.0, rng)
    t = 0.13 if dim == 2 else 1.0
    lat = tessellate(pts, Solid(dim, np.zeros(dim), np.ones(dim)), np.ones(dim) / 5, t)
    model = build_model(lat, CONCRETE)
    e, al, h = CONCRETE.E_b, CONCRETE.alpha, lat.beam_facet
    if dim == 2:
        ea, ei, gj = e * h * t, e * al * t * h**3 / 12, np.zeros_like(h)
    else:
        ei = e * al * h**2 / (4 * np.pi)
        ea, gj = e * h, e / (2 * (1 + CONCRETE.nu_b)) * 2 * al * h**2 / (4 * np.pi)
    np.testing.assert_allclose(model.ea, ea, rtol=1e-14)
    np.testing.assert_allclose(model.ei, ei, rtol=1e-14)
    np.testing.assert_allclose(model.gj, gj, rtol=1e-14, atol=0)
    np.testing.assert_allclose(model.inv_eps_cr, 1 / CONCRETE.eps_cr, rtol=1e-15)
    np.testing.assert_allclose(model.inv_theta_cr, 1 / CONCRETE.theta_cr, rtol=1e-15)


# ------------------------------------------------------------------ Taichi kernels
def broken_mask(model, fraction, seed):
    rng = np.random.default_rng(seed)
    return (rng.random(model.lattice.beam_count) < fraction).astype(np.int32)


@pytest.mark.parametrize("fraction", [0.0, 0.2], ids=["intact", "20pc-broken"])
def test_forces_kernel_matches_assembled_k(model, fraction):
    """BeamKernels.forces(u, broken) = assemble(model, active=broken == 0) @ u, 1e-12 relative."""
    lat = model.lattice
    nd = model.dofs_per_particle
    rng = np.random.default_rng(21)
    u = rng.normal(size=(lat.particle_count, nd))
    broken = broken_mask(model, fraction, 4)
    assert broken.sum() == 0 if fraction == 0 else broken.sum() > 0
    f = BeamKernels(model).forces(u, broken)
    k = assemble(model, active=broken == 0)
    ref = (k @ u.ravel()).reshape(-1, nd)
    assert f.shape == ref.shape
    assert np.linalg.norm(f - ref) <= 1e-12 * np.linalg.norm(ref)
    # per entry, against the size of the summed terms |K| |u|
    scale = (abs(k) @ abs(u.ravel())).reshape(-1, nd)
    assert np.all(np.abs(f - ref) <= 1e-12 * scale.max())


def test_forces_kernel_rigid_motion_is_free(model):
    """A rigid-body motion produces no internal force (relative to EA/l * |u|)."""
    from tdem.assembly import rigid_modes
    lat = model.lattice
    nd = model.dofs_per_particle
    modes = rigid_modes(lat.points, lat.dim)
    bk = BeamKernels(model)
    broken = np.zeros(lat.beam_count, dtype=np.int32)
    scale = np.max(model.ea / lat.beam_length)
    for m in modes.T:
        f = bk.forces(m.reshape(-1, nd), broken)
        assert np.abs(f).max() < 1e-12 * scale * np.abs(m).max()


def reference_critical(model, u, broken, inverse_p):
    """numpy version of docs/model.md, section 3."""
    lat = model.lattice
    i, j = lat.beam_nodes[:, 0], lat.beam_nodes[:, 1]
    dim = lat.dim
    eps = np.einsum("bk,bk->b", u[j, :dim] - u[i, :dim], lat.beam_normal) / lat.beam_length
    if dim == 2:
        dth = np.abs(u[j, 2] - u[i, 2])
    else:
        dth = np.linalg.norm(u[j, 3:] - u[i, 3:], axis=1)
    a = (np.maximum(eps, 0.0) * model.inv_eps_cr) ** 2
    b = dth * model.inv_theta_cr
    with np.errstate(divide="ignore"):
        lam = 1.0 / (a + b) if inverse_p else 2.0 / (b + np.sqrt(b * b + 4.0 * a))
    lam = np.where((a == 0) & (b == 0), np.inf, lam)
    lam = np.where(broken == 1, np.inf, lam)
    return eps, dth, a, b, lam


def unit_field(model, seed):
    """A random displacement at the scale of the strength thresholds (eps ~ 1e-4)."""
    lat = model.lattice
    rng = np.random.default_rng(seed)
    u = np.zeros((lat.particle_count, model.dofs_per_particle))
    u[:, :lat.dim] = 1e-5 * rng.normal(size=(lat.particle_count, lat.dim))
    u[:, lat.dim:] = 5e-4 * rng.normal(size=(lat.particle_count, u.shape[1] - lat.dim))
    return u


@pytest.mark.parametrize("inverse_p", [False, True], ids=["exact", "inverse-P"])
def test_critical_kernel_matches_numpy(model, inverse_p):
    """eps, dtheta and lambda per beam against numpy (1e-12 relative); broken beams give inf."""
    u = unit_field(model, 31)
    broken = broken_mask(model, 0.15, 9)
    bk = BeamKernels(model)
    lam = bk.critical(u, broken, inverse_p).copy()
    eps, dth, a, b, ref = reference_critical(model, u, broken, inverse_p)
    np.testing.assert_allclose(bk.eps, eps, rtol=1e-12, atol=1e-12 * np.abs(eps).max())
    np.testing.assert_allclose(bk.dth, dth, rtol=1e-12, atol=1e-12 * np.abs(dth).max())
    assert np.all(np.isinf(lam[broken == 1]))
    ok = broken == 0
    assert np.all(np.isfinite(lam[ok]))
    np.testing.assert_allclose(lam[ok], ref[ok], rtol=1e-12, atol=0)
    # both branches occur: tension (a > 0) and compression (a = 0)
    assert np.any(eps[ok] > 0) and np.any(eps[ok] < 0)


def test_exact_criterion_reaches_one(model):
    """P(lambda u) = 1 to 1e-12 for the exact factor; inverse-P is exact where eps <= 0 (a = 0)."""
    u = unit_field(model, 32)
    broken = np.zeros(model.lattice.beam_count, dtype=np.int32)
    bk = BeamKernels(model)
    lam = bk.critical(u, broken, False).copy()
    eps, dth, a, b, _ = reference_critical(model, u, broken, False)
    p = a * lam**2 + b * lam                        # P is quadratic in eps, linear in dtheta
    np.testing.assert_allclose(p, 1.0, rtol=0, atol=1e-12)
    # and through the kernel itself at the scaled fields of a few beams
    for e in np.flatnonzero(np.isfinite(lam))[:5]:
        bk.critical(lam[e] * u, broken, False)
        p_e = (max(bk.eps[e], 0) * model.inv_eps_cr[e]) ** 2 + bk.dth[e] * model.inv_theta_cr[e]
        assert p_e == pytest.approx(1.0, abs=1e-12)
    lam_ip = bk.critical(u, broken, True).copy()
    compression = eps <= 0
    np.testing.assert_allclose(lam_ip[compression], lam[compression], rtol=1e-12)
    # with a > 0 the degree-one form differs from the root of P = 1
    tension = (a > 1e-3 * b) & (a > 0)
    assert np.all(np.abs(lam_ip[tension] - lam[tension]) > 1e-9 * lam[tension])


def test_critical_never_breaks_without_tension_or_rotation(model):
    """lambda = inf for a = b = 0: rigid translation, uniform compression, and zero strengths."""
    lat = model.lattice
    nd = model.dofs_per_particle
    broken = np.zeros(lat.beam_count, dtype=np.int32)
    bk = BeamKernels(model)
    shift = np.zeros((lat.particle_count, nd))
    shift[:, :lat.dim] = [0.3, -0.2, 0.1][:lat.dim]
    assert np.all(np.isinf(bk.critical(shift, broken, False)))
    squeeze = np.zeros((lat.particle_count, nd))
    squeeze[:, :lat.dim] = -1e-4 * lat.points           # eps = -1e-4 < 0 on every beam, no rotation
    for inverse_p in (False, True):
        assert np.all(np.isinf(bk.critical(squeeze, broken, inverse_p)))
    steel = dataclasses.replace(model, inv_eps_cr=np.zeros(lat.beam_count),
                                inv_theta_cr=np.zeros(lat.beam_count))
    assert np.all(np.isinf(BeamKernels(steel).critical(unit_field(model, 1), broken, False)))


@pytest.mark.parametrize("values, expected", [
    ([3.0, 1.0, 2.0, 1.0, 1.0], (1.0, 1)),                    # exact ties
    ([3.0, 1.0 + 5e-13, 2.0, 1.0], (1.0, 1)),                 # tie within 1e-12 relative
    ([3.0, 1.0 + 3e-12, 2.0, 1.0], (1.0, 3)),                 # outside the tolerance
    ([np.inf, 2.5, np.inf, 2.5 * (1 - 4e-13)], (2.5 * (1 - 4e-13), 1)),
    ([7.0], (7.0, 0)),
    ([np.inf, np.inf, np.inf], (np.inf, -1)),
])
def test_argmin_smallest_index_among_ties(model, values, expected):
    val, idx = BeamKernels(model).argmin(np.array(values, dtype=np.float64))
    assert (val, idx) == expected


def test_argmin_large_array_against_numpy(model):
    """Many ties scattered over 100 000 entries: the first index within 1e-12 of the minimum."""
    rng = np.random.default_rng(13)
    lam = rng.uniform(1.0, 2.0, 100_000)
    lam[rng.random(lam.size) < 0.1] = np.inf
    m = 0.75
    ties = rng.choice(lam.size, 50, replace=False)
    lam[ties] = m * (1 + rng.uniform(0, 0.9e-12, 50))
    lam[ties[:5]] = m * (1 + 1.5e-12)                          # just outside
    lam[ties[-1]] = m
    expected = int(np.flatnonzero(lam <= lam.min() * (1 + 1e-12))[0])
    assert expected == min(ties[5:]) and expected != int(np.argmin(lam))
    val, idx = BeamKernels(model).argmin(lam)
    assert (val, idx) == (m, expected)


def chunk_minima(lam: np.ndarray) -> tuple[np.ndarray, int]:
    """The event kernel's chunk minima, by numpy."""
    nc, chunk = _chunking(len(lam))
    return np.array([lam[c * chunk:(c + 1) * chunk].min(initial=np.inf) for c in range(nc)]), chunk


@pytest.mark.parametrize("values, expected", [
    ([3.0, 1.0, 2.0, 1.0, 1.0], (1.0, 1)),
    ([3.0, 1.0 + 5e-13, 2.0, 1.0], (1.0, 1)),
    ([3.0, 1.0 + 3e-12, 2.0, 1.0], (1.0, 3)),
    ([np.inf, 2.5, np.inf, 2.5 * (1 - 4e-13)], (2.5 * (1 - 4e-13), 1)),
    ([7.0], (7.0, 0)),
    ([np.inf, np.inf, np.inf], (np.inf, -1)),
])
def test_event_minimum_smallest_index_among_ties(values, expected):
    """_finish_min, the numpy form of the event kernel's last pass, keeps the rule of the
    argmin kernel: the smallest index within 1e-12 of the minimum."""
    lam = np.array(values, dtype=np.float64)
    assert _finish_min(lam, *chunk_minima(lam), 1e-12) == expected


def test_event_minimum_ties_across_chunks():
    """100 000 entries (chunks of 391): a tie inside the tolerance in an earlier chunk than the
    exact minimum wins."""
    rng = np.random.default_rng(14)
    lam = rng.uniform(1.0, 2.0, 100_000)
    lam[70_000] = 0.5
    lam[1_000] = 0.5 * (1 + 0.8e-12)             # tied, earlier chunk
    lam[500] = 0.5 * (1 + 1.2e-12)               # outside the tolerance
    cmin, chunk = chunk_minima(lam)
    assert chunk > 1 and 1_000 // chunk != 70_000 // chunk
    assert _finish_min(lam, cmin, chunk, 1e-12) == (0.5, 1_000)


@pytest.mark.parametrize("serial", [True, False], ids=["serial", "parallel"])
def test_event_kernel_minimum_keeps_the_tie_rule(model, serial):
    """The event kernel's own minimum (its last serial pass): pure rotations and the inverse-P
    criterion give lambda = 1 / (|dtheta| / theta_cr) per beam; the exact minimum is put in the
    last chunk, beam 0 of the first chunk 2e-12 above it (outside the 1e-12 tolerance), beam 1
    5e-13 above (inside), beam 2 below it but broken. Beam 1 wins, as _finish_min finds on the
    kernel's own factors; with every beam broken, (inf, -1)."""
    from tdem.prediction import TIE_TOL
    bk = BeamKernels(model)
    bk.serial = serial
    b, dim = len(bk.props), model.dim
    u = unit_field(model, 37)
    u[:, :dim] = 0.0                                    # eps = 0: lambda = 1 / (r inv_theta)
    state = np.zeros(b, dtype=np.int32)
    first = bk.evaluate(u, state, True)
    r, m = first.dth.copy(), 0.5 * first.lam.min()
    assert np.all(r > 0)
    for e, target in ((b - 1, m), (0, m * (1 + 2e-12)), (1, m * (1 + 5e-13)), (2, 0.5 * m)):
        bk.inv_theta[e] = 1.0 / (r[e] * target)
    state[2] = 1
    ev = bk.evaluate(u, state, True, TIE_TOL)
    lam = ev.lam
    assert lam[b - 1] < np.delete(lam, [0, 1, b - 1]).min()
    assert (b - 1) // _chunking(b)[1] > 0 and np.isinf(lam[2])
    assert lam[0] > lam[b - 1] * (1 + TIE_TOL) >= lam[1] > lam[b - 1]
    assert ev.minimum == (lam[b - 1], 1) == _finish_min(lam, *chunk_minima(lam), TIE_TOL)
    assert bk.evaluate(u, np.ones(b, dtype=np.int32), True).minimum == (np.inf, -1)


def test_event_kernel_serial_and_parallel_agree_bitwise(model):
    """Both loop modes of the event kernel give bitwise the same forces, eps, dtheta, lambda
    and minimum; the minimum is numpy's first index within the tolerance."""
    u = unit_field(model, 33)
    broken = broken_mask(model, 0.15, 9)
    runs = []
    for serial in (True, False):
        bk = BeamKernels(model)
        bk.serial = serial
        runs.append(bk.evaluate(u, broken, False))
    for a, b in zip(runs[0][:4], runs[1][:4]):
        assert np.array_equal(a, b)
    lam = runs[0].lam
    assert runs[0].minimum == runs[1].minimum == (
        lam.min(), int(np.flatnonzero(lam <= lam.min() * (1 + 1e-12))[0]))


def test_event_kernel_times_both_modes_then_keeps_one(model):
    """With no mode set, the first launches alternate the two modes and then one is kept."""
    u = unit_field(model, 34)
    broken = broken_mask(model, 0.1, 5)
    bk = BeamKernels(model)
    bk.serial = None
    first = bk.evaluate(u, broken, False).lam.copy()
    for _ in range(2 * TUNE_LAUNCHES + 1):
        assert np.array_equal(bk.evaluate(u, broken, False).lam, first)
    assert [m for m, _ in bk._timings] == [False, True] * (TUNE_LAUNCHES + 1)
    assert bk.serial in (True, False)


def test_event_kernel_mode_by_size_and_threads(monkeypatch):
    """The loop mode before any launch: serial below SERIAL_BELOW beams, timed (None) from there
    up, and serial whatever the size where Taichi's CPU has a single thread."""
    from types import SimpleNamespace

    import taichi as ti

    from tdem import kernels
    for threads, small, large in ((2, True, None), (1, True, True)):
        cfg = SimpleNamespace(arch=ti.cpu, cpu_max_num_threads=threads)
        monkeypatch.setattr(kernels.impl, "current_cfg", lambda cfg=cfg: cfg)
        assert kernels._serial_default(kernels.SERIAL_BELOW - 1) is small
        assert kernels._serial_default(kernels.SERIAL_BELOW) is large


@pytest.mark.parametrize("serial", [True, False], ids=["serial", "parallel"])
def test_event_kernel_fast_launch_is_taichis_own_call(model, serial, monkeypatch):
    """The launcher (tdem.kernels.launch on the CPU) gives bitwise the results of Taichi's own
    call of the same kernel on the same arrays, and it is the path the event takes."""
    from tdem import kernels
    u = unit_field(model, 35)
    state = broken_mask(model, 0.2, 11)
    bk = BeamKernels(model)
    bk.serial = serial
    bk.evaluate(u, state, False)                      # Taichi's own first call, then the launcher
    kern = kernels.event_kernel(model.dim, serial, False)
    assert kern in kernels._LAUNCHERS
    calls = []
    monkeypatch.setattr(kernels._Launcher, "__call__",
                        lambda self, args, _f=kernels._Launcher.__call__: calls.append(1) or _f(self, args))
    fast = bk.evaluate(u, state, False)
    assert calls == [1]
    b = len(state)
    res, out = np.full(3 * b + bk._nc + kernels.RES_TAIL, np.nan), np.full_like(u, np.nan)
    res[-kernels.RES_TAIL] = 1e-12
    kern(np.ascontiguousarray(u), bk.topo, bk.props, state, res, bk._ends, out)
    assert np.array_equal(fast.forces, out)
    assert np.array_equal(np.concatenate([fast.eps, fast.dth, fast.lam]), res[:3 * b])
    assert fast.minimum == (res[-2], int(res[-1]))
    assert np.isfinite(fast.forces).all() and np.abs(fast.forces).max() > 0


def test_the_launcher_follows_its_arrays_from_launch_to_launch(model):
    """The launcher keeps the address of an argument array that comes again (the event's
    state and section arrays): the values it reads are that array's at each launch, a new
    array in the same place is read in its stead, and a read-only one too; each launch
    bitwise Taichi's own call on the same arrays."""
    from tdem import kernels
    u = unit_field(model, 36)
    bk = BeamKernels(model)
    state = broken_mask(model, 0.1, 12)
    bk.evaluate(u, state, False)                      # Taichi's own first call, then the launcher
    kern = kernels.event_kernel(model.dim, bk.serial, False)
    b = len(state)

    def own(st, props):
        res, out = np.full(3 * b + bk._nc + kernels.RES_TAIL, np.nan), np.full_like(u, np.nan)
        res[-kernels.RES_TAIL] = 1e-12
        kern(np.ascontiguousarray(u), bk.topo, props, st, res, bk._ends, out)
        return out, res[:3 * b]

    first = bk.evaluate(u, state, False)
    state[np.flatnonzero(state == 0)[:b // 4]] = 1    # the same array, changed in place
    again = bk.evaluate(u, state, False)
    other = broken_mask(model, 0.3, 13)               # another array in its place
    props = bk.props.copy()
    props[:, model.dim + kernels.P_EA] *= 0.5
    props.flags.writeable = False
    third = bk.evaluate(u, other, False, props=props)
    for ev, st, pr in ((again, state, bk.props), (third, other, props)):
        out, res = own(st, pr)
        assert np.array_equal(ev.forces, out)
        assert np.array_equal(np.concatenate([ev.eps, ev.dth, ev.lam]), res)
    assert not np.array_equal(first.forces, again.forces)
    assert not np.array_equal(again.forces, third.forces)


def test_launch_without_the_launchers_internals_is_taichis_call(model, monkeypatch):
    """Where the launcher cannot be built (another Taichi's internals), launch() keeps using
    Taichi's own call, with the same results."""
    from tdem import kernels
    u, state = unit_field(model, 38), broken_mask(model, 0.1, 3)
    ref = BeamKernels(model).evaluate(u, state, False)
    kern = kernels.event_kernel(model.dim, True, False)
    monkeypatch.setattr(kernels, "_LAUNCHERS", {})

    def broken(self, kernel, args):
        raise AttributeError("no _primal")
    monkeypatch.setattr(kernels._Launcher, "__init__", broken)
    for _ in range(3):
        bk = BeamKernels(model)
        bk.serial = True
        ev = bk.evaluate(u, state, False)
        assert kernels._LAUNCHERS == {kern: None}
        assert np.array_equal(ev.lam, ref.lam) and np.array_equal(ev.forces, ref.forces)


def test_fast_launch_refuses_arrays_it_was_not_built_for(model):
    """The launcher takes only arrays of the dtype, dimensions and C order of Taichi's first
    call, and only in the runtime it was built in; anything else goes through Taichi's call."""
    from tdem import kernels
    bk = BeamKernels(model)
    u = unit_field(model, 36)
    bk.evaluate(u, broken_mask(model, 0.1, 2), False)
    fast = kernels._LAUNCHERS[kernels.event_kernel(model.dim, bk.serial, False)]
    b = len(bk.props)
    args = [np.ascontiguousarray(u), bk.topo, bk.props, np.zeros(b, dtype=np.int32),
            np.zeros(3 * b + bk._nc + kernels.RES_TAIL), bk._ends, np.zeros_like(u)]
    assert fast.fits(tuple(args))
    for k, bad in ((0, u.astype(np.float32)), (0, np.asfortranarray(u)), (3, np.zeros(b)),
                   (4, np.zeros((1, 3 * b + bk._nc + kernels.RES_TAIL))), (2, bk.props[:, ::-1])):
        assert not fast.fits(tuple(args[:k] + [bad] + args[k + 1:])), k
    assert not fast.fits(tuple(args[:-1]))
    real = fast.prog
    try:
        fast.prog = object()                          # as after a new ti.init
        assert not fast.fits(tuple(args))
    finally:
        fast.prog = real


def test_axial_jump_and_strain_by_hand():
    """Beam 0 -> 1 along x (l = 2): u_1 - u_0 = (0.002, 0.5) gives a jump 0.002 and eps 1e-3;
    beam 1 -> 2 along (0.6, 0.8) (l = 1): (0.01, 0.02) . n = 0.006 + 0.016 = 0.022. The 2D
    rotation column (third) does not enter."""
    from tdem.lattice import axial_jump, axial_strain
    u = np.array([[0.0, 0.0, 0.3], [0.002, 0.5, -0.1], [0.012, 0.52, 7.0]])
    nodes = np.array([[0, 1], [1, 2]])
    normal = np.array([[1.0, 0.0], [0.6, 0.8]])
    np.testing.assert_allclose(axial_jump(u, nodes, normal), [0.002, 0.022], rtol=1e-12)
    np.testing.assert_allclose(axial_strain(u, nodes, normal, np.array([2.0, 1.0])), [1e-3, 0.022],
                               rtol=1e-12)


def test_steel_stress_2d_ignores_rotations():
    """A 2D steel beam along y, l = 0.5, stretched by 1e-4 with any end rotations: sigma =
    E eps = 200e9 x 2e-4 = 40 MPa (the concrete beam beside it is left out)."""
    from types import SimpleNamespace
    from tdem.lattice import KIND_STEEL
    from tdem.metrics import steel_stress
    lat = SimpleNamespace(beam_kind=np.array([0, KIND_STEEL], dtype=np.int8), beam_nodes=np.array([[0, 1], [0, 1]]),
                          beam_normal=np.array([[0.0, 1.0], [0.0, 1.0]]), beam_length=np.array([0.5, 0.5]))
    u = np.array([[0.0, 0.0, 0.01], [0.3, 1e-4, -0.02]])
    np.testing.assert_allclose(steel_stress(lat, u, 200e9), [40e6], rtol=1e-12)
