"""Platens with Coulomb friction (platens = "friction"): the limits (no friction, full stick), the
stick/slip conditions of a settled state, exactness against a fresh factorization, resume."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from helpers import CONCRETE, assert_same_run, scene
from tdem.errors import TdemError
from tdem.material import elastic_constants, run_strength, uniaxial_setup
from tdem.platens import OP_SLIP, FrictionPredictor, predictor as platen_predictor
from tdem.run import prepare, run_scene


def cube(dim=2, cells=None, **analysis) -> dict:
    cells = cells or ([10, 10] if dim == 2 else [5, 5, 5])
    doc = {"name": "cube", "dim": dim, "seed": 3,
           "geometry": {"box": [0.15] * dim},
           "lattice": {"cells": cells}, "concrete": dict(CONCRETE),
           "analysis": {"kind": "uniaxial", "axis": "x", "mode": "compression", "max_events": 3000,
                        "stop_force_drop": 0.5, "platens": "friction", "friction": 0.15,
                        **analysis},
           "output": {"every": 1000, "vtu": False, "render": False}}
    if dim == 2:
        doc["geometry"]["thickness"] = 0.1
    return doc


def predictor(doc) -> FrictionPredictor:
    p = prepare(scene(doc))
    return platen_predictor(p.model, p.dofmap, p.scene.analysis, "scene")


@pytest.mark.parametrize("dim", [2, 3])
def test_the_limits_are_the_frictionless_and_the_fixed_platens(dim):
    """mu -> 0: every platen particle slips and E, nu are the frictionless ones (but for the
    weak springs, 1e-6 x the median stiffness: 1e-5; in 3D the frictionless pin also holds the
    centre particle's rotation about the axis, which is not a rigid motion alone: 2e-3);
    mu = 5: all stick and they are the fixed platens' (stick springs 1e4 x the median
    stiffness: 1e-3)."""
    p = prepare(scene(cube(dim)))
    m, solid = p.model, p.solid
    free = elastic_constants(m, uniaxial_setup(m, solid, 0, "compression", "frictionless"))
    fixed = elastic_constants(m, uniaxial_setup(m, solid, 0, "compression", "fixed"))
    setup = uniaxial_setup(m, solid, 0, "compression", "friction")
    low = elastic_constants(m, setup, 1e-9)
    high = elastic_constants(m, setup, 5.0)
    assert low == pytest.approx(free, rel=1e-5 if dim == 2 else 2e-3)
    assert high == pytest.approx(fixed, rel=1e-3)
    assert fixed[0] > 1.005 * free[0] and fixed[1] < 0.9 * free[1]     # the limits differ


@pytest.mark.parametrize("dim", [2, 3])
def test_a_settled_state_meets_coulomb_on_every_platen_particle(dim):
    """Slipping: the beams' lateral force on the particle is mu |R_n| along -d (equilibrium with
    the friction force) and the particle moves along d; sticking: the spring's force is within
    the cone."""
    pred = predictor(cube(dim))
    for _ in range(20):
        pred.step()
    u, ev = pred.solve_drift()
    lat_ = pred.lateral
    rn = np.abs(ev.forces[pred.platen, pred.axis])
    ft = ev.forces[pred.platen][:, lat_]               # f = K u: what the beams exert
    s = pred.slip
    assert 0 < s.sum() < len(s)
    np.testing.assert_allclose(ft[s], -pred.mu * rn[s, None] * pred.slip_dir[s], rtol=1e-5,
                               atol=1e-5 * rn.max())     # less the weak spring's force
    assert np.all(np.sum(u[pred.platen[s]][:, lat_] * pred.slip_dir[s], axis=1) >= 0)
    spring = pred.stick_k * np.linalg.norm(u[pred.platen[~s]][:, lat_], axis=1)
    assert np.all(spring <= pred.mu * rn[~s] * (1 + 1e-8))


def test_friction_runs_stay_exact_against_a_fresh_solve():
    """After events the factor's solution with the friction forces is that of the current
    system assembled from scratch (springs of the sticking particles, friction load)."""
    pred = predictor(cube())
    for _ in range(60):
        pred.step()
    assert any(op == OP_SLIP for op, _ in pred.state.ops) and pred.state.max_residual < 1e-8
    u, _ = pred.solve_drift()
    fresh = spla.spsolve(pred.current_k_ff().tocsc(), pred.state.rhs + pred._load)
    got = u.ravel()[pred.dofmap.free]
    assert np.max(np.abs(got - fresh)) <= 1e-8 * np.max(np.abs(fresh))


def test_friction_lies_between_the_limits_and_rises_with_mu():
    """The strength of a 2D cube rises from the frictionless platens' with mu, to about the fixed
    platens' (a brittle lattice's peak is not strictly monotonic in the restraint: 2 %)."""
    p = prepare(scene(cube()))
    peak = {}
    for platens, mu in (("frictionless", None), ("friction", 0.05), ("friction", 0.3), ("fixed", None)):
        peak[(platens, mu)] = run_strength(p.model, p.solid, 0, "compression", platens, 3000, 0.5,
                                           friction=mu)["peak_stress"]
    free, low, high, fixed = peak.values()
    assert free < low < high and low < fixed
    assert high == pytest.approx(fixed, rel=0.02)      # mu = 0.3 holds this cube nearly as fixed


def test_resume_with_friction_is_byte_identical(tmp_path):
    data = cube(max_events=200)
    data["output"]["every"] = 17
    s = run_scene(scene(data), tmp_path / "full")
    run_scene(scene(data), tmp_path / "part", max_events=40)
    r = run_scene(scene(data), tmp_path / "part", resume=True)
    assert s["platen_changes"] > 0 and 0 < s["platen_slipping"] <= s["platen_particles"]
    assert (r["platen_changes"], r["platen_slipping"]) == (s["platen_changes"], s["platen_slipping"])
    full, part = (tmp_path / "full/curve.csv").read_bytes(), (tmp_path / "part/curve.csv").read_bytes()
    assert len(full.splitlines()) > 41 and full == part
    assert_same_run(tmp_path / "full", tmp_path / "part")


@pytest.mark.parametrize("change, message", [
    ({"friction": None}, 'analysis.friction: platens = "friction" needs the friction coefficient'),
    ({"friction": 0.0}, "analysis.friction: must be in (0, 5], got 0.0"),
    ({"friction": 6}, "analysis.friction: must be in (0, 5], got 6"),
    ({"friction": "a"}, "analysis.friction: must be a number"),
    ({"platens": "fixed"}, 'analysis.friction: needs platens = "friction", got 0.15'),
    ({"mode": "tension"}, 'analysis.platens: platens with friction are for mode = "compression"'),
    ({"contact": "axial"}, 'analysis.contact: platens = "friction" runs with contact = "none"'),
    ({"platens": "glued"}, 'analysis.platens: must be "frictionless", "fixed", "friction"'),
])
def test_friction_keys_are_checked(change, message):
    doc = cube()
    for k, v in change.items():
        if v is None:
            doc["analysis"].pop(k)
        else:
            doc["analysis"][k] = v
    with pytest.raises(TdemError) as err:
        scene(doc)
    assert message in str(err.value)


def test_friction_is_a_key_of_uniaxial_tests_only():
    doc = cube()
    doc["analysis"] = {"kind": "fracture", "friction": 0.1}
    with pytest.raises(TdemError, match='analysis.friction: is a key of kind = "uniaxial" only'):
        scene(doc)


def test_a_fragment_turned_by_the_platens_counts_in_the_drift_residual():
    """A C50/60 cube (3D, 5^3 cells of 30 mm, seed 4) between platens with friction 0.1 under the
    paper's criterion shatters into fragments; one of them, a strut of two particles between the
    two platens, is turned by the platens' motion and its slipping particles' weak springs strain
    its beam. K holds that beam, the kernels' forces do not: the residual must add it. Without it
    the drift monitor read 1.46e-6 after a fresh factorization whose solve was exact to 7e-16 and
    the run stopped as ill-conditioned at event 477. It now runs to its force drop, and its
    residual is the one of K u = rhs + friction loads with the fresh K."""
    from pathlib import Path
    from tdem.calibrate import prism_sample
    from tdem.material import _strength_loop
    from tdem.model import BeamState, build_model
    from tdem.scene import load_concrete
    c = load_concrete(Path(__file__).resolve().parents[1] / "scenes" / "concrete" / "c50_3d.toml")
    solid, lat = prism_sample(3, (5, 5, 5), 0.03, 4)
    model = build_model(lat, c)
    setup = uniaxial_setup(model, solid, 0, "compression", "friction")
    pred = FrictionPredictor(model, setup.dofmap, platens="friction", friction=0.1, axis=0)
    rows, reason, _ = _strength_loop(pred, 8000, 0.2)
    assert reason == "force_drop" and len(rows) > 477
    assert pred.state.max_residual <= pred.residual_tol
    assert np.any(pred.state.beam_state == BeamState.FRAGMENT)
    u, ev, res = pred._solve_once()
    k, free = pred.current_k_ff(), pred.dofmap.free
    ref = np.linalg.norm(k @ u.ravel()[free] - pred._load - pred.state.rhs) / np.linalg.norm(pred.state.rhs)
    assert res == pytest.approx(ref, rel=1e-3)


@pytest.mark.parametrize("dim", [2, 3])
def test_the_condensed_settle_follows_the_full_rounds(dim, monkeypatch):
    """The stick/slip set settled on the platens' lateral dofs (the condensed system) is the one
    the rounds of full solves find: the same curve (here equal to 1e-9; asserted to 0.1 % of the
    peak, the settle's near-ties being round-off's to decide), with fewer full solves."""
    from tdem import platens
    from tdem.material import _strength_loop
    runs = {}
    for rows in (platens.CONDENSED_ROWS, 0):          # 0: every round a full solve
        monkeypatch.setattr(platens, "CONDENSED_ROWS", rows)
        pred = predictor(cube(dim=dim))
        solves = [0]
        once = FrictionPredictor._solve_once

        def counted(self, once=once, solves=solves):
            solves[0] += 1
            return once(self)
        monkeypatch.setattr(FrictionPredictor, "_solve_once", counted)
        curve, reason, _ = _strength_loop(pred, 3000, 0.5)
        monkeypatch.setattr(FrictionPredictor, "_solve_once", once)
        runs[rows] = (curve, reason, solves[0] / len(curve), pred)
    (a, ra, sa, pa), (b, rb, sb, pb) = runs.values()
    assert ra == rb and abs(len(a) - len(b)) <= 0.05 * len(b)
    assert a[:, 3].max() == pytest.approx(b[:, 3].max(), rel=1e-3)
    assert pa.slip_changes > 100 and sa < 0.75 * sb        # the settles happened, condensed
    for p in (pa, pb):
        assert p.state.max_residual <= p.residual_tol


def test_a_spring_downdate_lost_in_round_off_refactorizes(monkeypatch):
    """A stiff spring's downdate (a particle starts to slip) that loses positive definiteness in
    round-off is followed by a fresh factorization, as a beam's is: the run goes on, exact."""
    from tdem.solver import Factor, NotPositiveDefinite
    pred = predictor(cube())
    springs = [0]                                     # spring downdates so far
    real = Factor.downdate

    def failing(self, rows, c, delta=None):
        if len(rows) == 1:                            # a 2D spring: one lateral row
            springs[0] += 1
            if springs[0] == 2:
                raise NotPositiveDefinite("made to fail")
        return real(self, rows, c, delta)
    monkeypatch.setattr(Factor, "downdate", failing)
    for _ in range(60):
        pred.step()
    assert springs[0] > 2 and pred.state.refactorizations >= 1
    assert pred.state.max_residual < 1e-8
    u, _ = pred.solve_drift()
    fresh = spla.spsolve(pred.current_k_ff().tocsc(), pred.state.rhs + pred._load)
    assert np.max(np.abs(u.ravel()[pred.dofmap.free] - fresh)) <= 1e-8 * np.max(np.abs(fresh))
