"""Yielding steel: bilinear bars in the sequentially linear way (secant steps)."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import CONCRETE, assert_same_run, scene
from tdem.beams import YIELD_TOL, secant_ratio, yield_switch_strain
from tdem.run import prepare, run_scene

F_Y, E_S, E_H, PHI = 500e6, 200e9, 2e9, 0.016
A_S = np.pi * PHI**2 / 4


def bar(cells=10, f_y=F_Y, e_h=E_H, **analysis) -> dict:
    """A bare bar: one row of cells, every particle on the bar, so every beam is steel."""
    return {"name": "bar", "dim": 2, "seed": 1,
            "geometry": {"box": [1.0, 0.1], "thickness": 0.1},
            "lattice": {"cells": [cells, 1]}, "concrete": dict(CONCRETE),
            "rebar": [{"points": [[0.0, 0.05], [1.0, 0.05]], "diameter": PHI, "f_y": f_y, "E_h": e_h}],
            "support": [{"region": "x_min", "fix": ["ux", "uy", "rz"]}],
            "load": [{"region": "x_max", "displacement": {"ux": 1e-4}}],
            "analysis": {"max_events": 3000, "stop_displacement": 0.02, **analysis},
            "output": {"every": 100, "vtu": False, "render": False}}


def bilinear(eps):
    eps_y = F_Y / E_S
    return np.where(eps <= eps_y, E_S * eps, F_Y + E_H * (eps - eps_y))


def test_secants_meet_the_curve_at_their_switch_strains():
    eps_y, h = F_Y / E_S, E_H / E_S
    k = np.arange(0, 50)
    sw = yield_switch_strain(k, eps_y)
    s = secant_ratio(k, eps_y, h)
    assert sw[0] == eps_y and s[0] == 1.0
    np.testing.assert_allclose(E_S * s[1:] * sw[1:], bilinear(sw[1:]), rtol=1e-13)
    # on the strains a secant covers, [switch(k-1), switch(k)], it is below the curve by <= tol
    np.testing.assert_array_less(1.0 - YIELD_TOL - 1e-12, E_S * s[1:] * sw[:-1] / bilinear(sw[:-1]))


def test_a_bare_bar_follows_the_bilinear_curve_within_the_secant_tolerance(tmp_path):
    """The beams are in series, so at every event each carries sigma = F / A_s at the strain
    sigma / (E_s s_k) of its own secant: that point lies on the bilinear curve within
    YIELD_TOL (below it, never above). First yield at F = f_y A_s; one event per secant step."""
    s = run_scene(scene(bar()), tmp_path / "bar")
    curve = np.loadtxt(tmp_path / "bar" / "curve.csv", delimiter=",", skiprows=1)
    pipe = prepare(scene(bar()))
    steel = np.flatnonzero(pipe.lattice.beam_kind == 1)
    assert len(steel) == pipe.lattice.beam_count == 9
    stage = np.zeros(pipe.lattice.beam_count, dtype=int)
    worst = 0.0
    for _, lam, d, force, beam in curve:
        sigma = force / A_S
        eps = sigma / (E_S * secant_ratio(stage[steel], F_Y / E_S, E_H / E_S))
        ratio = sigma / bilinear(eps)
        assert np.all(ratio <= 1 + 1e-9)
        worst = max(worst, 1 - ratio.min())
        stage[int(beam)] += 1
    assert worst <= YIELD_TOL + 1e-12
    assert curve[0, 3] == pytest.approx(F_Y * A_S, rel=1e-9)
    assert s["steel_yielded"] == 9 and s["stop_reason"] == "displacement"
    # the end of the curve: the mean strain over the bar on the hardening branch
    first, last = pipe.lattice.points[[0, -1], 0]
    assert curve[-1, 3] / A_S == pytest.approx(bilinear(curve[-1, 2] / (last - first)), rel=YIELD_TOL)
    assert s["max_residual"] < 1e-10
    # every event is a secant step, and tdem.studies.members tells them from breaks
    from tdem.studies.members import yield_events
    never = np.full(pipe.lattice.beam_count, -1)
    assert len(yield_events(curve, pipe.lattice, never)) == len(curve)
    assert len(yield_events(curve, pipe.lattice, np.where(never < 0, 1, 0))) == len(curve) - 1


def test_elastic_bars_take_no_secant_step(tmp_path):
    doc = bar()
    del doc["rebar"][0]["f_y"], doc["rebar"][0]["E_h"]
    doc["analysis"] = {"max_events": 5}
    with pytest.raises(StopIteration):          # nothing can break or yield
        from tdem.prediction import Predictor
        p = prepare(scene(doc))
        Predictor(p.model, p.dofmap).step()


def test_yield_resume_is_byte_identical(tmp_path):
    full = tmp_path / "full"
    run_scene(scene(bar()), full)
    part = tmp_path / "part"
    run_scene(scene(bar()), part, max_events=450)
    run_scene(scene(bar()), part, resume=True)
    assert (part / "curve.csv").read_bytes() == (full / "curve.csv").read_bytes()
    assert_same_run(full, part)


@pytest.mark.parametrize("key, value", [("f_y", -1.0), ("f_y", 1e12), ("E_h", -1.0), ("E_h", 3e11)])
def test_bad_steel_keys_are_refused(key, value):
    from tdem.errors import TdemError
    doc = bar()
    doc["rebar"][0][key] = value
    with pytest.raises(TdemError, match=rf"rebar\[0\]\.{key}"):
        scene(doc)


def test_a_bar_in_compression_yields_at_minus_f_y_and_hardens_with_e_h():
    """The bilinear law is symmetric: a bare bar shortened yields at sigma = -f_y and then
    follows sigma = -(f_y + E_h (|eps| - eps_y)). The beams are in series, so at every event each
    carries the stress F / A_s of the bar at its own strain, on that curve within YIELD_TOL
    (below it, never above), and its secant stress E_s s_k eps is that same stress."""
    doc = bar(cells=4)
    doc["load"][0]["displacement"] = {"ux": -1e-4}
    p = prepare(scene(doc))
    from tdem.prediction import Predictor
    pred = Predictor(p.model, p.dofmap)
    eps_y = F_Y / E_S
    first = True
    while True:
        stage = pred.state.yield_stage.copy()
        ev = pred.step()
        assert ev.kind == "steel"
        eps = ev.eps * ev.load_factor                  # (B,) each steel beam's strain
        assert np.all(eps < 0)
        sigma = ev.force / A_S                         # |F| / A_s: the force is the reaction's work
        secant = E_S * secant_ratio(stage, eps_y, E_H / E_S) * eps
        np.testing.assert_allclose(secant, -sigma, rtol=1e-9)
        ratio = sigma / bilinear(-eps)
        assert np.all(ratio <= 1 + 1e-9) and np.all(ratio >= 1 - YIELD_TOL - 1e-9)
        if first:                                      # first yield: at -f_y, at -eps_y
            assert sigma == pytest.approx(F_Y, rel=1e-9)
            np.testing.assert_allclose(eps, -eps_y, rtol=1e-9)
            first = False
        if eps.max() < -3 * eps_y:
            break
    # saturated: far below the elastic line, on the hardening one
    assert sigma < 0.4 * E_S * -eps.max()
    assert sigma == pytest.approx(F_Y + E_H * (-eps.mean() - eps_y), rel=YIELD_TOL)
    assert np.all(pred.state.yield_stage > 0)


def test_the_kept_switch_strains_and_rhs_norm_are_those_computed_afresh():
    """The steel law keeps its beams' switch strains between events and the drift monitor its
    |rhs| while the factor's rhs_version stays: after every event both equal, bitwise, what a
    fresh computation over every beam gives (the bar's end beam has an imposed dof, so its
    secant steps change the rhs too)."""
    from tdem.prediction import Predictor
    pipe = prepare(scene(bar()))
    pred = Predictor(pipe.model, pipe.dofmap)
    law = pred.law("steel")
    versions = set()
    for _ in range(30):
        pred.step()
        fresh = yield_switch_strain(pred.state.yield_stage[law.beams], pipe.model.yield_strain[law.beams])
        assert np.array_equal(law._target, fresh)
        pred.solve()                                   # a residual on the state after the step
        factor, version, norm = pred._rhs_norm
        assert factor is pred.factor and version == pred.factor.rhs_version
        assert norm == pred.free_norm(pred.state.rhs)
        versions.add(version)
    assert len(versions) > 1                           # the rhs did change along the way
    assert pred.state.yield_stage.sum() == 30


@pytest.mark.parametrize("e_h", [E_H, 0.0])
def test_a_step_in_floats_is_the_array_functions_bitwise(e_h):
    """A secant step's values from the table of switch factors in floats (the steel law's step)
    are those of secant_ratio and yield_switch_strain bit for bit, whether these are called for
    the step's two stages, for one stage or for every stage at once."""
    from tdem.beams import secant_at, switch_factors
    eps_y, h = F_Y / E_S, e_h / E_S
    f = switch_factors(400)
    every = np.arange(400)
    all_ratio, all_switch = secant_ratio(every, eps_y, h), yield_switch_strain(every, eps_y)
    for k in range(399):
        pair = np.array([k, k + 1])
        ratio, switch = secant_ratio(pair, eps_y, h), yield_switch_strain(pair, eps_y)
        s_k = 1.0 if k == 0 else secant_at(eps_y * f[k], eps_y, h)
        assert s_k == ratio[0] == all_ratio[k]
        assert secant_at(eps_y * f[k + 1], eps_y, h) == ratio[1] == all_ratio[k + 1]
        assert eps_y * f[k + 1] == switch[1] == all_switch[k + 1] == \
            yield_switch_strain(np.array([k + 1]), eps_y)[0]


def test_the_kept_first_reached_search_is_first_reached():
    """FirstReached (the steel law's search, its arrays kept) against first_reached and a brute
    force over the items: the same lambda and item, with rates of zero, exact ties and ties
    within the tolerance."""
    from tdem.laws.base import TIE_TOL, FirstReached, first_reached
    rng = np.random.default_rng(3)
    for trial in range(200):
        n = int(rng.integers(1, 40))
        items = np.sort(rng.choice(500, n, replace=False))
        values = rng.normal(size=500) * 1e-3
        target = 1e-3 * (1.0 + rng.random(n))
        if trial % 4 == 1:
            values[items[rng.integers(0, n, 3)]] = 0.0            # rates of zero
        if trial % 4 == 2 and n > 2:                               # an exact tie, a near one
            values[items[-1]], target[-1] = values[items[0]], target[0]
            target[1] = target[0] * abs(values[items[1]] / values[items[0]]) * (1 + TIE_TOL / 4)
        if trial % 4 == 3:
            values[items] = 0.0                                    # none can
        rate = np.abs(values[items])
        got = FirstReached(items)(target, values)
        assert got == first_reached(target, rate, items)
        lam = [t / r if r > 0 else np.inf for t, r in zip(target, rate)]
        low = min(lam)
        want = (np.inf, -1) if low == np.inf else \
            (low, min(int(i) for i, x in zip(items, lam) if x <= low * (1 + TIE_TOL)))
        assert got == want
