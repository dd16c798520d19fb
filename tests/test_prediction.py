"""The event loop and its hard cases: fragments, splits, ties, contrast, drift, criteria."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from sksparse.cholmod import cholesky

from helpers import bar3d, plate, scene
from tdem.errors import TdemError
from tdem.prediction import BROKEN, Predictor
from tdem.run import prepare


def predictor(data, **kw) -> Predictor:
    p = prepare(scene(data))
    a = p.scene.analysis
    opts = dict(criterion=a.criterion, residual_tol=a.residual_tol,
                refactor_every=a.refactor_every, batch_tolerance=a.batch_tolerance)
    opts.update(kw)
    return Predictor(p.model, p.dofmap, **opts)


def fresh_solution(pred: Predictor) -> np.ndarray:
    """Solution of the current reduced system by a fresh sparse LU (independent of CHOLMOD)."""
    return spla.spsolve(pred.current_k_ff().tocsc(), pred.state.rhs)


def interior_particle(pred: Predictor) -> int:
    lat = pred.model.lattice
    centre = lat.points.mean(axis=0)
    return int(np.argmin(np.sum((lat.points - centre) ** 2, axis=1)))


def test_isolated_particle_leaves_the_system():
    pred = predictor(plate((12, 6)))
    p = interior_particle(pred)
    beams = np.flatnonzero(np.any(pred.model.lattice.beam_nodes == p, axis=1))
    for e in beams:
        assert pred.remove(int(e)) is False
    assert pred.state.pinned[p] and len(pred.state.pins) == 1
    u, f = pred.solve()
    assert np.all(np.isfinite(u))
    # it stays put: zero up to the rounding of the downdates that cut it loose
    assert np.abs(u[p]).max() <= 1e-12 * np.abs(u).max()
    ref = fresh_solution(pred)
    got = u.ravel()[pred.dofmap.free]
    assert np.linalg.norm(got - ref) / np.linalg.norm(ref) < 1e-10
    assert pred.state.max_residual < 1e-10


def test_a_cut_off_block_keeps_its_broken_beams_broken():
    """A 2 x 2 block of a regular 8 x 4 plate (its 4 inner beams a ring), one inner beam broken
    first, then the 6 beams that tie it to the rest: the block is a load-free fragment, pinned.
    Its 3 intact inner beams become fragment beams (kept in K, never critical); the one broken
    before stays broken, out of K: the current K is the assembly of every beam not broken, plus
    the pin's springs."""
    from tdem.assembly import assemble
    from tdem.prediction import FRAGMENT
    pred = predictor(plate((8, 4), randomness=0.0))
    lat = pred.model.lattice
    col, row = (np.round(lat.points[:, k] / 0.025 - 0.5).astype(int) for k in (0, 1))
    block = np.flatnonzero((col >= 3) & (col <= 4) & (row >= 2))
    member = np.isin(lat.beam_nodes, block)
    inner = np.flatnonzero(member.all(axis=1))
    ties = np.flatnonzero(member.sum(axis=1) == 1)
    assert len(block) == 4 and len(inner) == 4 and len(ties) == 6
    removed = [int(inner[0])] + [int(e) for e in ties]
    assert not any(pred.remove(e) for e in removed)
    assert len(pred.state.pins) == 1 and np.array_equal(np.flatnonzero(pred.state.pinned), block)
    assert np.all(pred.state.beam_state[removed] == BROKEN)
    assert np.all(pred.state.beam_state[inner[1:]] == FRAGMENT)
    assert np.count_nonzero(pred.state.beam_state) == len(removed) + 3
    keep = np.ones(lat.beam_count, dtype=bool)
    keep[removed] = False
    free = pred.dofmap.free
    want = assemble(pred.model, keep)[free][:, free].toarray()
    for rows, c in pred.pin_terms():
        want[np.ix_(rows, rows)] += c @ c.T
    np.testing.assert_allclose(pred.current_k_ff().toarray(), want, rtol=0, atol=1e-9 * np.abs(want).max())


@pytest.mark.parametrize("dim", [2, 3])
def test_split_specimen_stops_disconnected(dim):
    pred = predictor(plate((12, 6)) if dim == 2 else bar3d((8, 3, 3)))
    lat = pred.model.lattice
    x = lat.points[:, 0]
    mid = 0.5 * (x.min() + x.max())
    crossing = np.flatnonzero((x[lat.beam_nodes[:, 0]] < mid) != (x[lat.beam_nodes[:, 1]] < mid))
    results = [pred.remove(int(e)) for e in crossing]
    assert results[-1] is True and not any(results[:-1])
    assert pred.state.beam_state[crossing[-1]] == 0       # the factor was left untouched
    u, _ = pred.solve()
    assert np.all(np.isfinite(u))


def test_plate_runs_until_disconnected(tmp_path):
    from tdem.run import run_scene
    summary = run_scene(scene(plate((16, 8), max_events=2000)), tmp_path / "out")
    assert summary["stop_reason"] == "disconnected"
    assert 0 < summary["events"] < 2000
    assert summary["max_residual"] < 1e-10
    # the disconnecting event's beam is restored: it breaks nothing, every other event one beam
    from tdem.io import read_curve, read_npz
    ck = read_npz(tmp_path / "out" / "checkpoint.npz")
    last = int(read_curve(tmp_path / "out" / "curve.csv")[-1, 4])
    broken = np.flatnonzero(ck["beam_state"] == BROKEN)
    assert summary["broken_beams"] == summary["events"] - 1 == len(broken)
    np.testing.assert_array_equal(np.flatnonzero(ck["broken_event"] > 0), broken)
    assert ck["beam_state"][last] == 0 and ck["broken_event"][last] == -1
    assert sorted(ck["broken_event"][broken]) == list(range(1, summary["events"]))
    # peak stress of a brittle lattice with eps_cr = 1.2e-4 and E ~ 32 GPa: a few MPa
    stress = summary["peak_force"] / (0.1 * 0.1)
    assert 1.5e6 < stress < 5e6


def test_regular_grid_is_deterministic_and_takes_the_smallest_index():
    runs = []
    for _ in range(2):
        pred = predictor(plate((10, 5), randomness=0.0))
        evs = [pred.step() for _ in range(12)]
        runs.append([(e.load_factor, e.beam, e.force) for e in evs])
    assert runs[0] == runs[1]
    pred = predictor(plate((10, 5), randomness=0.0))
    u, _ = pred.solve()
    lam = pred.kernels.critical(u, pred.state.beam_state, False).copy()
    ties = np.flatnonzero(lam <= lam.min() * (1 + 1e-12))
    assert len(ties) > 1                             # the regular grid has massive ties
    assert pred.step().beam == ties.min()


def test_stiffness_contrast_keeps_the_residual_small():
    pred0 = prepare(scene(plate((16, 8))))
    m = pred0.model
    band = np.abs(m.lattice.beam_centroid[:, 1] - 0.05) < 0.01
    stiff = replace(m, ea=np.where(band, m.ea * 1e4, m.ea), ei=np.where(band, m.ei * 1e4, m.ei))
    pred = Predictor(stiff, pred0.dofmap)
    for _ in range(40):
        if pred.step().disconnected:
            break
    assert pred.state.max_residual < 1e-10
    got = pred.factor.solve(pred.state.rhs)            # residual against the assembled matrix too
    res = np.linalg.norm(pred.current_k_ff() @ got - pred.state.rhs) / np.linalg.norm(pred.state.rhs)
    assert res < 1e-10


def test_supports_leaving_a_rigid_mode_are_rejected():
    data = plate()
    data["support"] = [{"region": "x_min", "fix": ["ux"]}]
    with pytest.raises(TdemError, match="rigid-body mode"):
        prepare(scene(data))


def test_drift_after_random_downdates():
    """300 removals at random (fragments pinned on the way) against a fresh factorization.
    (Random removal ruins the conditioning much faster than a crack does; the 1,000-event drift
    check on a real run is in test_rebars.py.)"""
    data = plate((40, 20))
    data["support"] = [{"region": "x_min", "fix": ["ux", "uy", "rz"]}]
    pred = predictor(data)
    rng = np.random.default_rng(0)
    order = rng.permutation(pred.model.lattice.beam_count)
    done = 0
    for e in order:
        if pred.remove(int(e)):
            pred.state.beam_state[e] = 0
            continue
        done += 1
        if done == 300:
            break
    assert done == 300 and pred.factor.updates >= 290
    ref = cholesky(pred.current_k_ff())(pred.state.rhs)
    got = pred.factor.solve(pred.state.rhs)
    assert np.linalg.norm(got - ref) / np.linalg.norm(ref) < 1e-9


def test_tight_tolerance_triggers_refactorization(tmp_path):
    from tdem.run import run_scene
    summary = run_scene(scene(plate((16, 8), max_events=30, residual_tol=1e-16)), tmp_path / "o")
    assert summary["refactorizations"] >= 1
    loose = run_scene(scene(plate((16, 8), max_events=30)), tmp_path / "p")
    assert loose["refactorizations"] == 0


def test_refactor_every_n_events():
    pred = predictor(plate((16, 8)), refactor_every=5)
    for _ in range(21):
        pred.step()
    assert pred.state.refactorizations == 4


def test_exact_criterion_is_scale_free_inverse_p_is_not():
    """Exact: the breaking displacement does not depend on the size of the unit load.
    inverse-P: lambda = 1 / P(1) does, as the formula says."""
    out = {}
    for crit in ("exact", "inverse-P"):
        for scale in (1e-5, 4e-5):
            data = plate((16, 8), criterion=crit)
            data["load"][0]["displacement"]["ux"] = scale
            ev = predictor(data).step()
            out[crit, scale] = ev
    e1, e4 = out["exact", 1e-5], out["exact", 4e-5]
    assert e1.beam == e4.beam
    assert e1.displacement == pytest.approx(e4.displacement, rel=1e-12)
    i1, i4 = out["inverse-P", 1e-5], out["inverse-P", 4e-5]
    assert i1.displacement != pytest.approx(i4.displacement, rel=1e-6)


def test_criteria_agree_for_pure_rotation_and_follow_the_formula():
    pred = predictor(plate((8, 4)))
    lat = pred.model.lattice
    rng = np.random.default_rng(3)
    u = np.zeros((lat.particle_count, 3))
    u[:, 2] = rng.normal(size=lat.particle_count) * 1e-4       # rotations only: a = 0
    broken = np.zeros(lat.beam_count, dtype=np.int32)
    exact = pred.kernels.critical(u, broken, False).copy()
    inv = pred.kernels.critical(u, broken, True).copy()
    np.testing.assert_allclose(exact, inv, rtol=1e-14)
    u[:, :2] = rng.normal(size=(lat.particle_count, 2)) * 1e-6  # now with stretching
    exact = pred.kernels.critical(u, broken, False).copy()
    inv = pred.kernels.critical(u, broken, True).copy()
    a = (np.maximum(pred.kernels.eps, 0) / 1.2e-4) ** 2
    b = pred.kernels.dth / 8e-4
    np.testing.assert_allclose(inv, 1 / (a + b), rtol=1e-12)
    np.testing.assert_allclose(exact, 2 / (b + np.sqrt(b * b + 4 * a)), rtol=1e-12)
    assert np.any(np.abs(exact - inv) > 1e-3 * exact)


def test_batched_breaking_breaks_every_beam_within_the_tolerance():
    pred = predictor(plate((16, 8)), batch_tolerance=5e-2)
    u, _ = pred.solve()
    lam = pred.kernels.critical(u, pred.state.beam_state, False).copy()
    expect = np.flatnonzero(lam <= lam.min() * 1.05)
    assert len(expect) > 2
    ev = pred.step()
    assert not ev.disconnected
    assert sorted(ev.beams.tolist()) == sorted(expect.tolist())
    assert np.all(pred.state.beam_state[expect] == BROKEN)


def test_cutting_off_the_last_lateral_support_pins_the_body_isostatically():
    """The plate is held in y by one particle; isolating it leaves the loaded body free to slide
    in y. Its free rigid motion is held by one spring (an isostatic pin), which carries no force
    since the imposed displacements do no work on it: the unit solution equals the one with a
    true support on the pinned dof (a fresh sparse LU), and the run goes on."""
    pred = predictor(plate((12, 6)))
    corner = int(pred.dofmap.support_particles[np.argmin(
        np.sum(pred.model.lattice.points[pred.dofmap.support_particles] ** 2, axis=1))])
    beams = np.flatnonzero(np.any(pred.model.lattice.beam_nodes == corner, axis=1))
    assert not any(pred.remove(int(e)) for e in beams)
    body = [r for parts, (r, _) in zip(pred.state.pins, pred.pin_terms()) if len(parts) > 1]
    assert len(body) == 1 and len(body[0]) == 1    # one spring holds the body's y translation
    u = pred.factor.solve(pred.state.rhs)
    keep = np.setdiff1d(np.arange(len(pred.state.rhs)), body[0])
    k = pred.current_k_ff()[keep][:, keep]
    ref = spla.spsolve(k.tocsc(), pred.state.rhs[keep])  # the pinned dof held at 0 instead
    assert abs(u[body[0][0]]) < 1e-12 * np.abs(u).max()
    assert np.allclose(u[keep], ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    pred.step()
    assert pred.state.max_residual < 1e-10


@pytest.mark.parametrize("data", [plate((12, 6)), bar3d((6, 3, 3))], ids=["2d", "3d"])
def test_a_loaded_particle_cut_free_keeps_the_run_exact(data):
    """A loaded-face particle (u_x imposed) cut free: its other dofs have no stiffness left. The
    pin must hold them (a pin built from an unpivoted QR of [0 | I] held none and the factor
    went singular); the run continues with the residual below 1e-10 and the particle moves
    rigidly with its imposed displacement, carrying no force."""
    pred = predictor(data)
    lat = pred.model.lattice
    loaded = pred.dofmap.load_particles
    p = int(loaded[np.argmin(np.sum((lat.points[loaded] - lat.points.mean(axis=0)) ** 2, axis=1))])
    beams = np.flatnonzero(np.any(lat.beam_nodes == p, axis=1))
    assert not any(pred.remove(int(e)) for e in beams)
    u, f = pred.solve()
    nd = pred.dofmap.nd
    assert pred.state.max_residual < 1e-10
    assert np.allclose(u[p, 1:], 0.0, atol=1e-14) and u[p, 0] == pred.dofmap.pattern[p * nd]
    assert np.allclose(f[p], 0.0, atol=1e-9 * np.abs(f).max())
    for _ in range(5):
        pred.step()
    assert pred.state.max_residual < 1e-10
