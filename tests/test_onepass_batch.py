"""tdem.solver's one pass: its SIMD row loop against the scalar one, and the batched downdate of
several beams in one pass over their paths against the same downdates one after another and
against a fresh factorization; the event loop's batches (batch_tolerance) through it."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from helpers import bar3d, plate, scene
from test_solver import _assert_backward_stable, spd
from tdem.prediction import BROKEN, Predictor
from tdem.run import prepare
from tdem.solver import Factor


def _predictor(data, **knobs) -> Predictor:
    p = prepare(scene(data))
    return Predictor(p.model, p.dofmap, **knobs)


def _beam_terms(pred: Predictor, every: int) -> list:
    """(rows, C, delta) of every ``every``-th beam, broken in the predictor's state (so that
    current_k_ff is the downdated K), and of the beams with an end on an imposed dof among them."""
    lat, dm = pred.model.lattice, pred.dofmap
    loaded = np.isin(lat.beam_nodes, dm.load_particles)
    edge = np.flatnonzero(loaded.any(axis=1) & ~loaded.all(axis=1))[:4]
    beams = np.unique(np.r_[np.arange(0, lat.beam_count, every), edge])
    terms = []
    for e in beams:
        pred.state.beam_state[e] = BROKEN
        terms.append(pred.beam_term(int(e)))
    assert sum(t[2] is not None for t in terms) >= 4           # some change the rhs
    return terms


def _factors(k, rhs, count: int, threads: int = 1) -> list[Factor]:
    out = [Factor(k, rhs=rhs.copy()) for _ in range(count)]
    for f in out:
        f.back_threads(threads)
    return out


def _same(a: Factor, b: Factor) -> None:
    assert np.array_equal(a._rhs, b._rhs)
    assert np.array_equal(a.forward(), b.forward())
    assert np.array_equal(a.solution(), b.solution())


@pytest.fixture(scope="module")
def levels() -> list[int]:
    """The SIMD levels this CPU runs besides the scalar loop (1 AVX2, 2 AVX-512)."""
    best = Factor(spd(8)).simd()
    if best == 0:
        pytest.skip("no SIMD row loop here (a CPU without AVX2, or a build without it)")
    return list(range(1, best + 1))


@pytest.mark.parametrize("data, every", [(plate((40, 20)), 9), (bar3d((8, 6, 6)), 23)],
                         ids=["2D-rank-3", "3D-rank-6"])
def test_the_simd_row_loop_is_the_scalar_one_bitwise(levels, data, every):
    """The same beams downdated by the AVX2 (and AVX-512) row loop and by the scalar one
    (Factor.simd): the same forward solution and unit solution, bit for bit (no fused
    multiply-add, the same operations in the same order per row), and a backward-stable
    solution."""
    pred = _predictor(data)
    sca, *vec = _factors(pred.current_k_ff(), pred.state.rhs, 1 + len(levels))
    assert sca.simd(0) == 0 and sca.info()["simd"] == 0
    assert [f.simd(level) for f, level in zip(vec, levels)] == levels
    terms = _beam_terms(pred, every)
    for rows, c, delta in terms:
        for f in [sca] + vec:
            f.downdate(rows, c, delta)
    for f in vec:
        assert f.info()["onepass_updates"] == len(terms)
        _same(f, sca)
    _assert_backward_stable(pred.current_k_ff(), vec[-1], updates=len(terms))


def test_every_rank_takes_the_same_bits_in_simd(levels):
    """Ranks 1 to 7 (the unrolled 1, 3, 6 and the generic loop), updates and downdates, on a
    dense SPD matrix (every row in every pattern: the one pass takes them all; columns of every
    length, the rows past the last group of 4 by the scalar step): SIMD and scalar factors
    stay bitwise equal, and match a dense solve within 1e-12."""
    n = 60
    rng = np.random.default_rng(3)
    m = rng.normal(size=(n, n))
    kd = m @ m.T + n * np.eye(n)
    k = sp.csc_matrix(kd)
    b = rng.normal(size=n)
    sca, *vecs = _factors(k, b, 1 + len(levels))
    sca.simd(0)
    for f, level in zip(vecs, levels):
        f.simd(level)
    for step in range(40):
        rows = np.sort(rng.choice(n, size=int(rng.integers(2, 12)), replace=False))
        c = 0.2 * rng.normal(size=(len(rows), 1 + step % 7))
        delta = rng.normal(size=len(rows))
        up = step % 3 != 2
        for f in [sca] + vecs:
            (f.update if up else f.downdate)(rows, c, delta)
        kd[np.ix_(rows, rows)] += (1 if up else -1) * c @ c.T
    for f in vecs:
        assert f.info()["onepass_updates"] == 40          # all in the pattern: the one pass
        _same(f, sca)
    ref = np.linalg.solve(kd, sca._rhs)
    assert np.linalg.norm(sca.solution() - ref) / np.linalg.norm(ref) < 1e-12


@pytest.mark.parametrize("data, every, groups", [(plate((40, 20)), 7, 8), (bar3d((8, 6, 6)), 17, 8),
                                                (bar3d((8, 6, 6)), 17, 3)],
                         ids=["2D", "3D", "3D-passes-of-3"])
def test_a_batched_downdate_is_the_one_after_another_bitwise(data, every, groups):
    """Beams downdated in batches of 1 to 11 (downdate_many: one pass over the union of their
    paths, at most ``groups`` beams a pass) and one after another (downdate): the same rhs,
    forward solution and unit solution, bit for bit (each group's operations per entry of L and
    of x in the same order; the bound is 0), with each SIMD loop and with the scalar one; and the
    batched factor's solution is backward-stable against the downdated K itself."""
    pred = _predictor(data)
    one, many, many_avx2, many_scalar = _factors(pred.current_k_ff(), pred.state.rhs, 4)
    for f, level in ((many, 2), (many_avx2, 1), (many_scalar, 0)):
        f.batch_groups(groups)
        f.simd(level)
    terms = _beam_terms(pred, every)
    for rows, c, delta in terms:
        one.downdate(rows, c, delta)
    sizes = np.random.default_rng(0).integers(1, 12, size=len(terms))
    start, batches = 0, 0
    while start < len(terms):
        batch = terms[start:start + int(sizes[batches])]
        for f in (many, many_avx2, many_scalar):
            f.downdate_many(batch)
        start, batches = start + len(batch), batches + 1
    assert batches < len(terms) // 3
    for f in (many, many_avx2, many_scalar):
        assert f.updates == len(terms) and f.info()["onepass_updates"] == len(terms)
        _same(f, one)
    _assert_backward_stable(pred.current_k_ff(), many, updates=len(terms))


def test_a_batch_the_one_pass_cannot_take_goes_one_by_one():
    """Updates whose rows lie outside the pattern of L (a tridiagonal matrix, random rows):
    downdate_many/update_many leave them to CHOLMOD one by one, bitwise the same as the single
    calls, and refuse bad rows before anything changes."""
    n = 30
    rng = np.random.default_rng(2)
    k = spd(n)
    b = rng.normal(size=n)
    one, many = _factors(k, b, 2)
    terms = [(np.sort(rng.choice(n, size=4, replace=False)), 0.2 * rng.normal(size=(4, 2)),
              rng.normal(size=4)) for _ in range(5)]
    for rows, c, delta in terms:
        one.update(rows, c, delta)
    many.update_many(terms)
    assert many.info()["cholmod_updates"] >= 1
    _same(one, many)
    with pytest.raises(ValueError, match="distinct"):
        many.downdate_many([terms[0], (np.array([1, 1]), np.ones((2, 1)), None)])
    with pytest.raises(ValueError, match="1 to 8"):
        many.batch_groups(9)
    _same(one, many)


def test_the_event_loop_batch_is_the_beams_one_after_another():
    """The event loop with batch_tolerance: each event's beams go in one call (here in one
    batched pass), and a beam whose removal frees a part (a pin, an update of the factor) is
    taken in its place in the order: events, broken beams, pins, rhs and forward solution
    bitwise those of the same run downdating each beam on its own (Factor.downdate)."""
    data = plate((12, 6))

    def run(batched: bool):
        pred = _predictor(data, batch_tolerance=0.2)
        f = pred.factor
        if batched:
            f.batch_groups(8)
        else:
            f.downdate_many = lambda terms: [f.downdate(*term) for term in terms]
        beams = [tuple(pred.step().beams) for _ in range(6)]
        # a batch by hand that isolates a particle: its last beam pins it before its downdate
        lat = pred.model.lattice
        centre = np.argmin(np.sum((lat.points - lat.points.mean(axis=0)) ** 2, axis=1))
        ring = np.flatnonzero(np.any(lat.beam_nodes == centre, axis=1) & (pred.state.beam_state == 0))
        pred._deferred = []
        assert not any(pred.remove(int(e)) for e in ring)
        pred._flush()
        beams += [tuple(pred.step().beams) for _ in range(3)]
        return pred, beams

    (a, beams_a), (b, beams_b) = run(True), run(False)
    assert beams_a == beams_b and max(len(x) for x in beams_a) >= 2
    assert len(a.state.pins) == len(b.state.pins) >= 1 and a.state.ops == b.state.ops
    assert a.factor.info()["onepass_updates"] == b.factor.info()["onepass_updates"]
    _same(a.factor, b.factor)
