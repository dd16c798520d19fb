"""tdem.solver: the fused update + forward solve against dense references, the rhs change of a
break at an imposed dof, and the binding's refusals of misuse."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from helpers import bar3d, plate, scene
from tdem.assembly import assemble
from tdem.errors import NumericalError
from tdem.prediction import BROKEN, Predictor
from tdem.run import prepare
from tdem.solver import BAD_ARG, Factor, shim


def spd(n: int = 30, seed: int = 0) -> sp.csc_matrix:
    """A sparse SPD matrix: a 1D Laplacian with random positive weights plus a diagonal."""
    rng = np.random.default_rng(seed)
    w = rng.uniform(1.0, 2.0, n - 1)
    lap = sp.diags([np.r_[w, 0] + np.r_[0, w], -w, -w], [0, -1, 1])
    return sp.csc_matrix(lap + sp.diags(rng.uniform(0.1, 1.0, n)))


def test_an_update_of_many_rows_is_checked_and_applied_as_a_few():
    """Updates of more rows than the set check takes (tdem.solver.SMALL_ROWS) go through the
    sorted check: a repeated row or one out of range is refused before anything changes, and
    a valid one, in any row order, matches the dense solve."""
    from tdem.solver import SMALL_ROWS
    n = 3 * SMALL_ROWS
    rng = np.random.default_rng(4)
    k = spd(n).toarray()
    b = rng.normal(size=n)
    f = Factor(sp.csc_matrix(k), rhs=b)
    rows = rng.permutation(n)[: SMALL_ROWS + 8]
    c = 0.2 * rng.normal(size=(len(rows), 3))
    for bad in (np.r_[rows[:-1], rows[0]], np.r_[rows[:-1], n], np.r_[rows[:-1], -1]):
        with pytest.raises(ValueError, match="distinct and in"):
            f.update(bad, c)
    assert f.updates == 0
    f.update(rows, c)
    k[np.ix_(rows, rows)] += c @ c.T
    ref = np.linalg.solve(k, b)
    assert np.linalg.norm(f.solution() - ref) / np.linalg.norm(ref) < 1e-12


@pytest.mark.parametrize("method", Factor.METHODS)
def test_fused_updates_match_a_dense_solve(method):
    """Rank 1-6 updates and downdates with rhs changes: solution() (back solve of the carried
    forward solution) against numpy's dense solve of the explicitly modified system. Random rows
    on a tridiagonal matrix: the first updates need new entries in L (CHOLMOD does them), later
    ones fall in the grown pattern (the one pass does them, by default)."""
    n = 40
    rng = np.random.default_rng(1)
    k = spd(n).toarray()
    b = rng.normal(size=n)
    expected = b.copy()
    f = Factor(sp.csc_matrix(k), rhs=b, method=method)
    for step in range(60):
        rows = np.sort(rng.choice(n, size=rng.integers(2, 13), replace=False))
        c = 0.3 * rng.normal(size=(len(rows), rng.integers(1, 7)))
        delta = rng.normal(size=len(rows))
        up = step % 2 == 0 or np.linalg.eigvalsh(k)[0] < 2.0
        (f.update if up else f.downdate)(rows[::-1], c[::-1], delta[::-1])   # any row order
        k[np.ix_(rows, rows)] += (1 if up else -1) * c @ c.T
        expected[rows] += delta
        assert np.linalg.eigvalsh(k)[0] > 0
    ref = np.linalg.solve(k, b)
    assert np.abs(b - expected).max() <= 1e-14 * np.abs(expected).max()   # tracked in place
    assert np.linalg.norm(f.solution() - ref) / np.linalg.norm(ref) < 1e-12
    assert np.linalg.norm(f.solve(b) - ref) / np.linalg.norm(ref) < 1e-12
    info = f.info()
    assert f.updates == 60 and info["is_ll"] == 0
    assert info["onepass_updates"] + info["cholmod_updates"] == 60
    if method == "cholmod":
        assert info["onepass_updates"] == 0
    else:
        assert info["onepass_updates"] >= 10 and info["cholmod_updates"] >= 1


def test_one_pass_matches_cholmod_on_a_lattice():
    """The beams of a 2D plate downdated one by one (every 25th, so that no particle comes
    loose), each with the rhs change of its imposed end dofs: tdem's one pass and CHOLMOD's
    cholmod_updown_solve give the same unit solution, and a fresh factorization agrees."""
    pred = Predictor(*_setup(plate((40, 20))))
    k = pred.current_k_ff()
    f1, f2 = (Factor(k, rhs=pred.state.rhs.copy(), method=m) for m in Factor.METHODS)
    beams = np.arange(0, pred.model.lattice.beam_count, 25)
    for e in beams:
        pred.state.beam_state[e] = BROKEN
        rows, c, delta = pred.beam_term(int(e))
        f1.downdate(rows, c, delta)
        f2.downdate(rows, c, delta)
    u1, u2 = f1.solution(), f2.solution()
    ref = Factor(pred.current_k_ff()).solve(f1._rhs)
    assert len(beams) > 80 and f1.info()["onepass_updates"] == len(beams)
    assert f2.info()["onepass_updates"] == 0
    assert np.abs(f1._rhs - f2._rhs).max() == 0.0
    assert np.linalg.norm(u1 - u2) / np.linalg.norm(u2) < 1e-12
    assert np.linalg.norm(u1 - ref) / np.linalg.norm(ref) < 1e-10


def test_a_downdate_past_definiteness_is_caught():
    """The one pass checks its pivots: taking twice a diagonal entry out of a tracked factor is
    a NumericalError (CHOLMOD's downdate does not check, and would return garbage)."""
    k = spd(12)
    f = Factor(k, rhs=np.ones(12))
    f.downdate(np.array([5]), np.array([[0.5 * np.sqrt(k[5, 5])]]))     # fine: 1/4 of it
    assert f.info()["onepass_updates"] == 1
    with pytest.raises(NumericalError, match="not positive definite"):
        f.downdate(np.array([5]), np.array([[np.sqrt(2.0 * k[5, 5])]]))


@pytest.mark.parametrize("dim", [2, 3])
def test_break_at_an_imposed_dof_updates_the_rhs(dim):
    """Breaking beams with an end on the loaded face changes b = -K_fc u_imposed; the tracked b
    and its solution must equal those of the freshly assembled system."""
    pred = Predictor(*_setup(plate((12, 6)) if dim == 2 else bar3d((6, 3, 3))))
    dm, lat = pred.dofmap, pred.model.lattice
    loaded = np.isin(lat.beam_nodes, dm.load_particles)
    beams = np.flatnonzero(loaded.any(axis=1) & ~loaded.all(axis=1))[:3]
    rhs0 = pred.state.rhs.copy()
    for e in beams:
        assert pred.remove(int(e)) is False
    k = assemble(pred.model, pred.state.beam_state != BROKEN)
    fresh = -(k[dm.free][:, dm.fixed] @ dm.pattern[dm.fixed])
    assert np.abs(pred.state.rhs - rhs0).max() > 1e-3 * np.abs(rhs0).max()     # b did change
    assert np.abs(pred.state.rhs - fresh).max() <= 1e-12 * np.abs(fresh).max()
    ref = spla.spsolve(pred.current_k_ff().tocsc(), fresh)
    got = pred.factor.solution()
    assert np.linalg.norm(got - ref) / np.linalg.norm(ref) < 1e-10


def _setup(data):
    p = prepare(scene(data))
    return p.model, p.dofmap


def test_the_binding_refuses_misuse():
    n = 12
    f = Factor(spd(n))
    with pytest.raises(ValueError, match=r"shape \(5,\)"):
        f.solve(np.ones(5))
    with pytest.raises(ValueError, match="distinct and in"):
        f.downdate(np.array([0, n]), np.ones((2, 1)))
    with pytest.raises(ValueError, match="distinct and in"):
        f.update(np.array([3, 3]), np.ones((2, 1)))
    with pytest.raises(ValueError, match="distinct and in"):
        f.update(np.array([-1, 3]), np.ones((2, 1)))
    with pytest.raises(ValueError, match="one row per row"):
        f.update(np.array([1, 2]), np.ones((3, 1)))
    with pytest.raises(ValueError, match="tracked rhs"):
        f.update(np.array([1, 2]), np.ones((2, 1)), delta=np.ones(2))
    with pytest.raises(ValueError, match="no tracked right-hand side"):
        f.solution()
    with pytest.raises(ValueError, match="contiguous float64"):
        f.track(np.ones(n, dtype=np.float32))
    with pytest.raises(ValueError, match="the factor is 12 x 12"):
        f.refactor(spd(n + 1))
    f.free()
    f.free()                                          # idempotent
    for call in (lambda: f.solve(np.ones(n)), lambda: f.update(np.array([1]), np.ones((1, 1))),
                 lambda: f.refactor(spd(n)), lambda: f.info()):
        with pytest.raises(ValueError, match="after free"):
            call()


@pytest.mark.parametrize("method", Factor.METHODS)
def test_solution_into_writes_the_solution_around_the_imposed_values(method):
    """solution_into(out, dest): out[dest] is bitwise solution() (through CHOLMOD's own back
    solve too, after an update turned the factor simplicial), every other entry of out is
    left as it was, and the count of non-finite values is 0; a NaN in the tracked rhs makes
    the values it reaches non-finite and counts them."""
    n = 20
    rng = np.random.default_rng(3)
    f = Factor(spd(n), rhs=rng.normal(size=n), method=method)
    dest = rng.permutation(2 * n)[:n].astype(np.int32)
    for step in range(2):
        out = np.full(2 * n, 7.5)
        assert f.solution_into(out, dest) == 0
        assert np.array_equal(out[dest], f.solution())
        rest = np.setdiff1d(np.arange(2 * n), dest)
        assert np.all(out[rest] == 7.5)
        f.downdate(np.array([3, 4]), 0.1 * np.ones((2, 1)))
    rhs = rng.normal(size=n)
    rhs[n - 1] = np.nan
    f.track(rhs)
    out = np.zeros(2 * n)
    bad = f.solution_into(out, dest)
    assert bad == np.count_nonzero(~np.isfinite(f.solution())) and bad > 0


def test_solution_into_refuses_misuse():
    """Wrong dtypes, shapes or orders and positions outside out are a ValueError, never a
    write outside out."""
    n = 10
    f = Factor(spd(n), rhs=np.ones(n))
    dest = np.arange(n, dtype=np.int32)
    out = np.zeros(n)
    for bad_out in (np.zeros(n, dtype=np.float32), np.zeros((n, 1)), np.zeros(2 * n)[::2]):
        with pytest.raises(ValueError, match="out must be"):
            f.solution_into(bad_out, dest)
    for bad_dest in (dest.astype(np.int64), dest[:-1], np.zeros(2 * n, dtype=np.int32)[::2]):
        with pytest.raises(ValueError, match="dest must be"):
            f.solution_into(out, bad_dest)
    for pos in (n, -1):
        far = dest.copy()
        far[4] = pos
        before = out.copy()
        with pytest.raises(ValueError, match=r"outside \[0, 10\)"):
            f.solution_into(out, far)
        assert np.array_equal(out, before)
    with pytest.raises(ValueError, match="no tracked right-hand side"):
        Factor(spd(n)).solution_into(out, dest)
    f.free()
    with pytest.raises(ValueError, match="after free"):
        f.solution_into(out, dest)


def test_a_non_finite_solution_stops_the_event_loop():
    """A NaN that reaches the unit solution is a NumericalError naming the event, before the
    kernels see it."""
    pred = Predictor(*_setup(plate((10, 5))))
    pred.step()
    rhs = pred.state.rhs.copy()
    rhs[len(rhs) // 2] = np.nan
    pred.factor.track(rhs)
    pred.state.rhs = rhs
    with pytest.raises(NumericalError, match="non-finite displacement at event 2"):
        pred.step()


def test_the_shim_guards_its_own_arguments():
    """Below the Python checks, the C shim refuses a null handle and bad rows itself."""
    lib = shim()
    assert lib.tdem_solve(None, None, None) == BAD_ARG
    assert lib.tdem_back(None, None) == BAD_ARG
    assert lib.tdem_info(None, 0) == -1
    f = Factor(spd(8))
    rows, c = np.array([2, 9], dtype=np.int32), np.ones(2)
    code = lib.tdem_updown(f._h, 1, 2, rows.ctypes.data, 1, c.ctypes.data, None)
    assert code == BAD_ARG


def test_a_singular_matrix_is_a_numerical_error():
    k = spd(10).tolil()
    k[4, :] = 0.0
    k[:, 4] = 0.0
    with pytest.raises(NumericalError, match="not positive definite"):
        Factor(sp.csc_matrix(k))
    f = Factor(spd(10), rhs=np.ones(10))
    with pytest.raises(NumericalError, match="not positive definite"):
        f.refactor(sp.csc_matrix(k))
    with pytest.raises(ValueError, match="after a failed factorization"):
        f.solution()
    f.refactor(spd(10))                               # usable again after a good one
    ref = np.linalg.solve(spd(10).toarray(), np.ones(10))
    assert np.abs(f.solution() - ref).max() <= 1e-12 * np.abs(ref).max()


def test_restore_replays_the_fused_factor_bitwise(caplog):
    """A checkpoint taken after breaks at imposed dofs, refactorizations and fused downdates,
    restored in a new Predictor: the same rhs, forward solution and unit solution, bit for bit."""
    model, dofmap = _setup(plate((16, 8)))
    pred = Predictor(model, dofmap, refactor_every=7)
    loaded = np.isin(model.lattice.beam_nodes, dofmap.load_particles)
    for e in np.flatnonzero(loaded.any(axis=1) & ~loaded.all(axis=1))[:2]:
        pred.remove(int(e))              # b changes before the refactorizations below
    for _ in range(24):
        pred.step()
    assert pred.state.refactorizations >= 3
    ck = dict(pred.checkpoint(), stats=np.array([pred.state.max_residual, pred.state.residual_floor]))
    again = Predictor(model, dofmap, refactor_every=7)
    again.restore(ck)
    assert "differs from the checkpoint" not in caplog.text
    assert np.array_equal(again.state.rhs, pred.state.rhs)
    assert np.array_equal(again.factor.forward(), pred.factor.forward())
    assert np.array_equal(again.factor.solution(), pred.factor.solution())
    assert again.step().beam == pred.step().beam


def test_a_replaced_rhs_array_is_tracked_again():
    """If the state's rhs array is replaced (not changed in place), the next factor call tracks
    the new one: a later break at an imposed dof changes it, and the unit solution is the
    fresh system's."""
    pred = Predictor(*_setup(plate((12, 6))))
    dm, lat = pred.dofmap, pred.model.lattice
    pred.step()
    old = pred.state.rhs
    pred.state.rhs = old.copy()
    loaded = np.isin(lat.beam_nodes, dm.load_particles)
    e = int(np.flatnonzero(loaded.any(axis=1) & ~loaded.all(axis=1))[0])
    assert pred.remove(e) is False
    assert pred.factor.tracks(pred.state.rhs) and not np.array_equal(pred.state.rhs, old)
    k = assemble(pred.model, pred.state.beam_state != BROKEN)
    fresh = -(k[dm.free][:, dm.fixed] @ dm.pattern[dm.fixed])
    assert np.abs(pred.state.rhs - fresh).max() <= 1e-12 * np.abs(fresh).max()
    u, _ = pred.solve()
    ref = spla.spsolve(pred.current_k_ff().tocsc(), fresh)
    got = u.ravel()[dm.free]
    assert np.linalg.norm(got - ref) / np.linalg.norm(ref) < 1e-10


def test_the_wheels_blas_runs_on_one_thread_and_cholmods_keeps_its_pool():
    """init_taichi limits numpy's and scipy's bundled OpenBLAS to one thread (their idle threads
    spin beside CHOLMOD's during a factorization) and leaves the system OpenBLAS of CHOLMOD as
    it was."""
    from threadpoolctl import threadpool_info
    from tdem.backend import WHEEL_BLAS, limit_wheel_blas
    shim()                                          # CHOLMOD, and with it the system OpenBLAS
    system = {i["filepath"]: i["num_threads"] for i in threadpool_info()
              if i["internal_api"] == "openblas" and i["prefix"] != WHEEL_BLAS}
    limit_wheel_blas()
    info = threadpool_info()
    wheels = [i for i in info if i["prefix"] == WHEEL_BLAS]
    assert sorted(Path(i["filepath"]).parent.name for i in wheels) == ["numpy.libs", "scipy.libs"]
    assert [i["num_threads"] for i in wheels] == [1, 1]
    assert system and {i["filepath"]: i["num_threads"] for i in info
                       if i["filepath"] in system} == system


@pytest.mark.parametrize("data, threads", [(plate((40, 20)), 1), (bar3d((12, 10, 10)), 2)],
                         ids=["2D-one-thread", "3D-two-threads"])
def test_the_back_solve_is_cholmods_bitwise(data, threads):
    """The shim's back solve (two threads from 2e6 entries of L) gives bitwise what
    cholmod_solve2's CHOLMOD_DLt gives, fresh, after one-pass downdates (same pattern, same
    split) and after CHOLMOD's updates (the split is made again for the new pattern)."""
    pred = Predictor(*_setup(data))
    onepass = Factor(pred.current_k_ff(), rhs=pred.state.rhs.copy())
    by_cholmod = Factor(pred.current_k_ff(), rhs=pred.state.rhs.copy(), method="cholmod")
    for f in (onepass, by_cholmod):
        assert f.info()["back_threads"] == 0                 # no back solve yet
        assert np.array_equal(f.solution(), f.solution_by_cholmod())
        assert f.info()["back_threads"] == threads
    beams = np.arange(0, pred.model.lattice.beam_count, 40)
    for e in beams:
        pred.state.beam_state[e] = BROKEN
        rows, c, delta = pred.beam_term(int(e))
        for f in (onepass, by_cholmod):
            f.downdate(rows, c, delta)
    assert onepass.info()["onepass_updates"] == len(beams)
    assert by_cholmod.info()["cholmod_updates"] == len(beams)
    assert by_cholmod.info()["back_threads"] == 0            # the split went with the pattern
    for f in (onepass, by_cholmod):
        u = f.solution()
        assert np.array_equal(u, f.solution_by_cholmod())
        assert f.info()["back_threads"] == threads
    _assert_backward_stable(pred.current_k_ff(), onepass, updates=len(beams))


def _assert_backward_stable(k, f, updates: int) -> None:
    """The downdated factor's solution u of K u = b against K itself (no machine's round-off):
    its normwise backward error |b - K u| / (|K|_1 |u| + |b|) within 8 eps, whatever the number
    of updates (measured: 0.05 eps after 198 downdates in 3D); and its distance from a fresh
    factorization's within what backward errors allow, kappa (eta_u + eta_fresh), kappa(K)
    estimated by Lanczos on K and on K^-1."""
    b, eps = f._rhs, np.finfo(float).eps
    fresh = Factor(k)
    u, ref = f.solution(), fresh.solve(b)
    norm_k = spla.norm(k, 1)

    def eta(x):
        return np.linalg.norm(b - k @ x) / (norm_k * np.linalg.norm(x) + np.linalg.norm(b))
    assert eta(u) < 8 * eps, (eta(u) / eps, updates)
    lmax = spla.eigsh(k, k=1, which="LM", tol=1e-3, return_eigenvectors=False)[0]
    inv = spla.LinearOperator(k.shape, matvec=fresh.solve, dtype=float)
    kappa = lmax * spla.eigsh(inv, k=1, which="LM", tol=1e-3, return_eigenvectors=False)[0]
    assert np.linalg.norm(u - ref) / np.linalg.norm(ref) <= 2 * kappa * (eta(u) + eta(ref))


def test_the_shared_one_pass_is_the_serial_one_bitwise():
    """On a 3D lattice large enough for the second thread, the one pass splits its long paths
    between the threads by rows (the second thread's share, whatever of it it claims in time):
    after the same downdates, forward and unit solutions are bitwise those of a factor kept on
    one thread, and within 1e-9 of CHOLMOD's own updates (which round differently: 5e-11
    here). The second thread is used whatever the load here, so the split is exercised."""
    pred = Predictor(*_setup(bar3d((16, 12, 12))))     # many of its paths hold 1e6 entries and more
    k = pred.current_k_ff()
    two, one = Factor(k, rhs=pred.state.rhs.copy()), Factor(k, rhs=pred.state.rhs.copy())
    ref = Factor(k, rhs=pred.state.rhs.copy(), method="cholmod")
    one.back_threads(1)
    two.back_threads(2, any_load=True)
    for f in (two, one, ref):
        f.solution()                                      # starts the second thread of ``two``
    beams = np.arange(0, pred.model.lattice.beam_count, 150)
    for e in beams:
        pred.state.beam_state[e] = BROKEN
        rows, c, delta = pred.beam_term(int(e))
        for f in (two, one, ref):
            f.downdate(rows, c, delta)
    assert two.info()["back_threads"] == 2 and one.info()["back_threads"] == 1
    assert two.info()["split_paths"] > len(beams) // 2 and one.info()["split_paths"] == 0
    assert np.array_equal(two.forward(), one.forward())
    u = two.solution()
    assert np.array_equal(u, one.solution())
    assert np.linalg.norm(u - ref.solution()) / np.linalg.norm(u) < 1e-9


def test_one_solver_thread_where_the_environment_asks(monkeypatch):
    """TDEM_SOLVER_THREADS=1 (what the sweep gives its workers when they fill the cores) keeps
    a large factor's back solve on one thread; the sweep sets it only then."""
    from tdem.solver import SOLVER_THREADS_VAR
    from tdem.sweep import _spawn_environ
    import os
    pred = Predictor(*_setup(bar3d((12, 10, 10))))
    monkeypatch.setenv(SOLVER_THREADS_VAR, "1")
    f = Factor(pred.current_k_ff(), rhs=pred.state.rhs.copy())
    f.solution()
    assert f.info()["back_threads"] == 1
    cores = os.cpu_count() or 1
    assert _spawn_environ(cores).get(SOLVER_THREADS_VAR) == ("1" if cores > 1 else None)
    assert SOLVER_THREADS_VAR not in _spawn_environ(1) or cores < 2


def test_no_core_is_free_for_the_second_thread_beside_busy_processes():
    """The second thread is given work only where a core is free for it: with two busy processes
    a core beside this one, the shim sees none free within 3 s; its counts parse (this thread is
    among this process's runnable ones)."""
    import ctypes
    import os
    import time
    lib = shim()
    lib.tdem_core_free.argtypes = [ctypes.POINTER(ctypes.c_int)] * 2
    every, own = ctypes.c_int(), ctypes.c_int()
    lib.tdem_core_free(ctypes.byref(every), ctypes.byref(own))
    assert own.value >= 1 and every.value >= 1
    cores = len(os.sched_getaffinity(0))
    if cores < 2:
        pytest.skip("one core: never a second thread")
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2 * cores)]
    try:
        deadline, free = time.time() + 3.0, 1
        while time.time() < deadline and free:
            free = lib.tdem_core_free(None, None)
            time.sleep(0.05)
        assert free == 0
    finally:
        for p in busy:
            p.kill()
            p.wait()


def test_the_low_rank_factor_keeps_the_eigenpairs_above_its_threshold():
    """C C^T = K_e with one column per eigenvalue above tol x the largest, bitwise the columns
    numpy's eigh gives those eigenvalues (times their square roots), for beams' element
    matrices and a matrix of lower rank."""
    from tdem.solver import low_rank_factor
    rng = np.random.default_rng(5)
    mats = []
    for rank in (1, 3, 6):
        a = rng.normal(size=(6, rank))
        mats.append(a @ a.T)
    mats.append(np.zeros((6, 6)))
    for ke in mats:
        w, v = np.linalg.eigh(ke)
        keep = w > 1e-13 * max(w[-1], 1e-300)
        c = low_rank_factor(ke)
        assert np.array_equal(c, v[:, keep] * np.sqrt(w[keep]))
        np.testing.assert_allclose(c @ c.T, ke, atol=1e-12 * max(1.0, np.abs(ke).max()))
    assert [low_rank_factor(m).shape[1] for m in mats] == [1, 3, 6, 0]
