"""Saw-tooth softening (Rots' sequentially linear law, docs/model.md, ``concrete.G_F``): a
concrete beam that reaches its criterion keeps half its stiffness and takes lower thresholds on
the softening line (tdem.model.tooth_strain) until its last tooth, then breaks. The criterion's
beam is the candidate; on a tie with the breaking criterion this law, registered first, takes
it while the beam has teeth left."""
from __future__ import annotations

import numpy as np

from ..model import tooth_strain
from .base import Law, register

OP_SOFTEN = 9


@register
class Sawtooth(Law):
    name = "sawtooth"
    ops = {OP_SOFTEN: "saw-tooth step"}
    beam_ops = (OP_SOFTEN,)

    @classmethod
    def wanted(cls, model, analysis) -> bool:
        return model.soften is not None

    def __init__(self, pred) -> None:
        super().__init__(pred)
        pred.state.add("tooth", np.zeros(pred.model.lattice.beam_count, dtype=np.int64))

    def summary(self) -> dict:
        return {"softened_beams": int(np.sum(self.pred.state.tooth > 0))}

    def candidate(self, pred, ev) -> tuple[float, int]:
        val, idx = ev.minimum
        if idx >= 0 and pred.state.tooth[idx] < pred.model.teeth:
            return val, idx
        return np.inf, -1

    def take(self, pred, item: int, event) -> None:
        self.step(pred, item, True)

    def replay(self, pred, ops: list, k: int, numeric: bool) -> int:
        self.step(pred, ops[k][1], numeric)
        return k + 1

    @staticmethod
    def step(pred, e: int, numeric: bool) -> None:
        """Beam e's next tooth: half of what its element matrix has left goes (a partial
        downdate) and its thresholds follow the softening line."""
        m, st = pred.model, pred.state
        i = int(st.tooth[e])
        pred.downdate_beam(e, numeric, 2.0 ** -(i + 1))
        st.tooth[e] = i + 1
        drop = 2.0 ** -(i + 1)
        st.ea[e], st.ei[e], st.gj[e] = m.ea[e] * drop, m.ei[e] * drop, m.gj[e] * drop
        ratio = 1.0 / float(tooth_strain(np.array([i + 1]), np.array([m.soften[e]]))[0])
        st.inv_eps[e], st.inv_theta[e] = m.inv_eps_cr[e] * ratio, m.inv_theta_cr[e] * ratio
        st.ops.append((OP_SOFTEN, e))
