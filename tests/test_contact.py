"""Compression across closed cracks (contact = "axial"): the stiffness a closed crack carries,
the line search, the settled contact set, exactness over a whole compression test, resume."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from helpers import CONCRETE, assert_same_run, scene
from tdem.assembly import assemble, beam_dofs
from tdem.laws.contact import exact_line_search
from tdem.errors import TdemError
from tdem.material import run_strength
from tdem.prediction import BROKEN, Predictor
from tdem.run import prepare, run_scene


def prism(mode="compression", cells=(20, 10), **analysis) -> dict:
    return {"name": "prism", "dim": 2, "seed": 3,
            "geometry": {"box": [0.2, 0.1], "thickness": 0.1},
            "lattice": {"cells": list(cells)}, "concrete": dict(CONCRETE),
            "analysis": {"kind": "uniaxial", "axis": "x", "mode": mode, "max_events": 3000,
                         "stop_force_drop": 0.5, "contact": "axial", **analysis},
            "output": {"every": 1000, "vtu": False, "render": False}}


def contact_predictor(data) -> Predictor:
    p = prepare(scene(data))
    return Predictor(p.model, p.dofmap, p.scene.analysis)


def axial_beam(pred, sign: float) -> int:
    """An interior beam along x whose unit strain has the given sign."""
    lat = pred.model.lattice
    u, ev = pred.solve_drift()
    mid = np.abs(lat.points[lat.beam_nodes].mean(axis=1) - lat.points.mean(axis=0)).max(axis=1)
    ok = (np.abs(lat.beam_normal[:, 0]) > 0.95) & (sign * ev.eps > 0)
    return int(np.flatnonzero(ok)[np.argmin(mid[ok])])


def reference_solution(pred, broken: int, axial: bool) -> np.ndarray:
    """The free displacements with beam ``broken`` removed, its axial part EA/l a a^T kept when
    ``axial``: assembled and solved from scratch (sparse LU, no CHOLMOD)."""
    m, dm = pred.model, pred.dofmap
    keep = np.ones(m.lattice.beam_count, dtype=bool)
    keep[broken] = False
    k = assemble(m, keep).tolil()
    if axial:
        dofs = beam_dofs(m, np.array([broken]))[0]
        a = np.zeros(len(dofs))
        n, nd = m.lattice.beam_normal[broken], dm.nd
        a[:m.dim], a[nd:nd + m.dim] = -n, n
        k[np.ix_(dofs, dofs)] = k[np.ix_(dofs, dofs)].toarray() + m.ea[broken] / m.lattice.beam_length[broken] * np.outer(a, a)
    k = sp.csc_matrix(k)
    rhs = -(k[dm.free][:, dm.fixed] @ dm.pattern[dm.fixed])
    return spla.spsolve(sp.csc_matrix(k[dm.free][:, dm.free]), rhs)


def settled(pred) -> np.ndarray:
    pred.law("contact")._settle()
    u, _ = pred.solve_drift()
    return u.ravel()[pred.dofmap.free]


def test_a_closed_crack_carries_exactly_the_axial_stiffness_again():
    pred = contact_predictor(prism())
    e = axial_beam(pred, -1.0)
    pred.remove(e)
    u = settled(pred)
    assert pred.state.contact[e] and pred.state.beam_state[e] == BROKEN
    ref = reference_solution(pred, e, axial=True)
    assert np.max(np.abs(u - ref)) <= 1e-10 * np.max(np.abs(ref))
    no_contact = reference_solution(pred, e, axial=False)
    assert np.max(np.abs(no_contact - ref)) > 1e-4 * np.max(np.abs(ref))   # the test can tell


def test_an_opening_crack_carries_nothing():
    pred = contact_predictor(prism("tension"))
    e = axial_beam(pred, +1.0)
    pred.remove(e)
    u = settled(pred)
    assert not pred.state.contact.any()
    ref = reference_solution(pred, e, axial=False)
    assert np.max(np.abs(u - ref)) <= 1e-10 * np.max(np.abs(ref))


def test_the_contact_set_is_the_same_from_above_and_from_below():
    pred = contact_predictor(prism())
    for _ in range(250):
        pred.step()
    best = pred.state.contact.copy()
    u_best = settled(pred)
    broken = np.flatnonzero(pred.state.beam_state == BROKEN)
    assert 0 < best.sum() < len(broken)
    for start in (broken[~best[broken]], None):      # every broken beam closed, then every one open
        if start is not None:
            pred.law("contact")._change(on=start)
        else:
            pred.law("contact")._change(off=np.flatnonzero(pred.state.contact))
        u = settled(pred)
        np.testing.assert_array_equal(pred.state.contact, best)
        assert np.max(np.abs(u - u_best)) <= 1e-9 * np.max(np.abs(u_best))


def test_a_compression_test_with_contact_stays_exact_and_is_stronger():
    data = prism()
    p = prepare(scene(data))
    on = run_strength(p.model, p.solid, 0, "compression", max_events=3000, drop=0.5, contact="axial")
    off = run_strength(p.model, p.solid, 0, "compression", max_events=3000, drop=0.5)
    assert np.all(np.isfinite(on["rows"]))
    assert on["stop_reason"] == "force_drop"
    # contact on closed cracks can only add compression paths: the peak rises (here by > 2 %)
    assert on["peak_stress"] > 1.02 * off["peak_stress"]


def test_contact_runs_stay_exact_against_a_fresh_factorization():
    pred = contact_predictor(prism())
    for _ in range(300):
        pred.step()
    assert pred.state.contact.sum() > 0 and pred.state.max_residual < 1e-8
    u = settled(pred)
    fresh = spla.spsolve(pred.current_k_ff().tocsc(), pred.state.rhs)
    assert np.max(np.abs(u - fresh)) <= 1e-9 * np.max(np.abs(fresh))


def test_exact_line_search_finds_the_minimum_of_the_energy():
    rng = np.random.default_rng(5)
    for _ in range(20):
        g0, dg, k = rng.normal(size=30), rng.normal(size=30), rng.uniform(0.5, 2.0, size=30)
        a, b = rng.uniform(0.1, 3.0), rng.normal()          # smooth part a t^2 / 2 + b t
        s0, s1 = b, a + b

        t = np.linspace(0.0, 1.0, 200001)[:, None]
        energy = 0.5 * a * t[:, 0] ** 2 + b * t[:, 0] + 0.5 * np.sum(k * np.minimum(0.0, g0 + t * dg) ** 2, axis=1)
        best = t[np.argmin(energy), 0]
        assert exact_line_search(g0, dg, k, s0, s1) == pytest.approx(best, abs=2e-5)


def test_resume_with_contact_is_byte_identical(tmp_path):
    data = prism(max_events=500)
    data["output"]["every"] = 23
    s = run_scene(scene(data), tmp_path / "full")
    run_scene(scene(data), tmp_path / "part", max_events=60)
    r = run_scene(scene(data), tmp_path / "part", resume=True)
    assert (r["contact_settle_steps"], r["spring_share"]) == (s["contact_settle_steps"], s["spring_share"])
    full, part = (tmp_path / "full/curve.csv").read_bytes(), (tmp_path / "part/curve.csv").read_bytes()
    assert s["contacts"] > 0 and s["contact_settle_steps"] > 0 and s["max_residual"] < 1e-8
    assert len(full.splitlines()) > 61 and full == part
    assert (tmp_path / "full/cracks.csv").read_bytes() == (tmp_path / "part/cracks.csv").read_bytes()
    assert_same_run(tmp_path / "full", tmp_path / "part")


def test_contact_off_is_the_plain_predictor():
    p = prepare(scene(prism(contact="none")))
    pred = Predictor(p.model, p.dofmap, p.scene.analysis)
    assert [law.name for law in pred.laws] == ["strain"] and pred.fragments is pred


@pytest.mark.parametrize("kind, value", [("uniaxial", "friction"), ("uniaxial", 1), ("homogenize", "axial")])
def test_contact_key_rejects_bad_values(kind, value):
    doc = prism()
    doc["analysis"]["contact"] = value
    if kind == "homogenize":
        doc["analysis"] = {"kind": "homogenize", "contact": value}
    with pytest.raises(TdemError, match=r"analysis\.contact"):
        scene(doc)
