"""The law registry: a law is one module registered once, and the event loop runs it without
knowing it. A toy law registered here (a fuse: one chosen beam loses half its axial stiffness
once, when its axial strain reaches half the cracking strain) runs through an event, a fresh
factorization and a resume like the shipped laws."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from helpers import assert_same_run, plate, scene
from tdem import laws
from tdem.laws.base import Law
from tdem.prediction import Predictor
from tdem.run import prepare, run_scene

OP_FUSE = 70


class Fuse(Law):
    """Beam ``beam`` (the first to break under the plain criterion) blows once: its EA halves
    (a rank-1 axial downdate) when |eps| reaches eps_cr / 2."""

    name = "toy_fuse"
    ops = {OP_FUSE: "toy fuse blown"}
    beam_ops = (OP_FUSE,)
    beam = -1
    share = 0.5          # of eps_cr at which it blows

    @classmethod
    def wanted(cls, model, settings) -> bool:
        return True

    def __init__(self, pred) -> None:
        super().__init__(pred)
        pred.state.add("blown", np.zeros(pred.model.lattice.beam_count, dtype=bool))

    def candidate(self, pred, ev):
        b = Fuse.beam
        if pred.state.blown[b] or ev.eps[b] == 0:
            return np.inf, -1
        return Fuse.share / (pred.model.inv_eps_cr[b] * abs(ev.eps[b])), b

    def take(self, pred, item, event) -> None:
        self.blow(pred, item, True)

    def replay(self, pred, ops, k, numeric) -> int:
        self.blow(pred, ops[k][1], numeric)
        return k + 1

    @staticmethod
    def blow(pred, e: int, numeric: bool) -> None:
        pred.state.blown[e] = True
        pred.state.ea[e] = 0.5 * pred.model.ea[e]
        pred.state.ops.append((OP_FUSE, e))
        pred.downdate_axial(e, 0.5 * pred.model.ea[e], numeric)


@pytest.fixture
def fuse():
    data = plate(cells=(12, 6), max_events=12)
    p = prepare(scene(data))
    Fuse.beam = Predictor(p.model, p.dofmap).step().beam      # the plain loop's first break
    laws.register(Fuse)
    yield data, p
    laws.unregister(Fuse)


def test_a_law_cannot_take_codes_or_a_name_already_taken():
    class Clash(Law):
        name = "clash"
        ops = {3: "again"}                  # the steel law's secant step
    with pytest.raises(ValueError, match="already taken"):
        laws.register(Clash)
    assert Clash not in laws.REGISTRY


def test_a_registered_toy_law_runs_an_exact_event(fuse):
    data, p = fuse
    pred = Predictor(p.model, p.dofmap)
    assert [law.name for law in pred.laws] == ["strain", "toy_fuse"]
    u, ev0 = pred.solve_drift()
    pred.cached = (u, ev0)
    ev = pred.step()
    b = Fuse.beam
    assert ev.kind == "toy_fuse" and ev.beam == b and not len(ev.beams)
    # exact: at that load factor the beam's strain is half its cracking strain
    assert ev.load_factor * abs(ev0.eps[b]) == pytest.approx(0.5 / p.model.inv_eps_cr[b], rel=1e-14)
    assert ev.load_factor < ev0.minimum[0]            # before the first break, which it delays
    # the downdated factor solves the system with half that beam's EA, assembled fresh
    u1, _ = pred.solve_drift()
    k_ff = pred.current_k_ff()
    ref = spla.spsolve(k_ff, pred.state.rhs)
    assert np.max(np.abs(u1.ravel()[p.dofmap.free] - ref)) <= 1e-9 * np.max(np.abs(ref))
    assert pred.state.ea[b] == 0.5 * p.model.ea[b]
    before = Predictor(p.model, p.dofmap)
    before.laws = [law for law in before.laws if law.name == "strain"]
    assert np.max(np.abs(before.solve()[0] - u1)) > 1e-6 * np.max(np.abs(u1))   # it changed K


def test_the_first_event_of_all_laws_is_taken(fuse):
    """A fuse set past its beam's breaking strain never comes first: the plain criterion's
    break does (whatever the order the laws are asked in)."""
    data, p = fuse
    Fuse.share = 2.0
    try:
        pred = Predictor(p.model, p.dofmap)
        ev = pred.step()
    finally:
        Fuse.share = 0.5
    assert ev.kind == "strain" and ev.beam == Fuse.beam and list(ev.beams) == [Fuse.beam]


def test_a_toy_law_resumes_bitwise(fuse, tmp_path):
    data, _ = fuse
    full = run_scene(scene(data), tmp_path / "full")
    run_scene(scene(data), tmp_path / "part", max_events=4)
    resumed = run_scene(scene(data), tmp_path / "part", resume=True)
    assert full["events"] == resumed["events"] == 12
    ops = np.load(tmp_path / "part" / "checkpoint.npz")["ops"]
    assert ops[:, 0].tolist().count(OP_FUSE) == 1                # the fuse blew, and once
    assert_same_run(tmp_path / "full", tmp_path / "part")
