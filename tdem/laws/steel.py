"""Bilinear steel (``[[rebar]] f_y``, ``E_h``): a steel beam follows its stress-strain curve by
secant steps (tdem.beams.secant_ratio). A step comes when the beam's |axial strain| reaches the
switch strain of its stage (tension or compression); it lowers the beam's EA to the next secant,
a rank-1 downdate of the axial part of its element matrix."""
from __future__ import annotations

import numpy as np

from ..beams import secant_at, switch_factors, yield_switch_strain
from .base import FirstReached, Law, register

OP_YIELD = 3


@register
class Steel(Law):
    name = "steel"
    ops = {OP_YIELD: "steel secant step"}
    beam_ops = (OP_YIELD,)

    @classmethod
    def wanted(cls, model, analysis) -> bool:
        return model.yield_strain is not None and bool(np.isfinite(model.yield_strain).any())

    def __init__(self, pred) -> None:
        super().__init__(pred)
        self.beams = np.flatnonzero(np.isfinite(pred.model.yield_strain))
        pred.state.add("yield_stage", np.zeros(pred.model.lattice.beam_count, dtype=np.int64))
        self._eps_y = pred.model.yield_strain[self.beams]
        self._slot = {int(e): k for k, e in enumerate(self.beams)}   # beam -> its place in beams
        self._target = None     # switch strains of beams at their stages, kept by step
        self._reached = FirstReached(self.beams)     # first_reached over the steel beams
        self._factors: list[float] = []   # switch_factors, extended as the stages grow

    def summary(self) -> dict:
        return {"steel_yielded": int(np.sum(self.pred.state.yield_stage > 0))}

    def candidate(self, pred, ev) -> tuple[float, int]:
        if self._target is None:
            self._target = yield_switch_strain(pred.state.yield_stage[self.beams], self._eps_y)
        return self._reached(self._target, ev.eps)

    def take(self, pred, item: int, event) -> None:
        self.step(pred, item, True)

    def replay(self, pred, ops: list, k: int, numeric: bool) -> int:
        self.step(pred, ops[k][1], numeric)
        return k + 1

    def step(self, pred, e: int, numeric: bool) -> None:
        """Steel beam e takes its next secant: EA from s_k to s_(k+1) times its elastic EA."""
        m, st = pred.model, pred.state
        stage = st.law_arrays["yield_stage"]
        k = int(stage[e])
        if k + 2 > len(self._factors):
            self._factors = switch_factors(2 * k + 64)
        # secant_ratio at stages k and k + 1 and the switch strain of stage k + 1 (the beam's
        # next), in floats: bitwise the elementwise array functions' values
        eps_y, h = float(m.yield_strain[e]), float(m.hardening[e])
        switch = eps_y * self._factors[k + 1]
        s_k = 1.0 if k == 0 else secant_at(eps_y * self._factors[k], eps_y, h)
        s_next = secant_at(switch, eps_y, h)
        d_ea = m.ea[e] * (s_k - s_next)
        stage[e] = k + 1
        st.ea[e] = m.ea[e] * s_next
        st.ops.append((OP_YIELD, e))
        if self._target is not None:
            self._target[self._slot[e]] = switch
        pred.downdate_axial(e, d_ea, numeric)

    @classmethod
    def check_ops(cls, model, ops: np.ndarray) -> bool:
        """Only yielding steel beams take secant steps."""
        beams = np.clip(ops[ops[:, 0] == OP_YIELD, 1], 0, len(model.yield_strain) - 1)
        return bool(np.all(np.isfinite(model.yield_strain[beams])))
