"""Bond slip of bars (``[[rebar]] bond = "slip"``, tdem.bond): each bond link between a bar
particle and its steel node follows Model Code 2010's tau(s) by secant steps. A step comes when
the link's slip |(u_node - u_particle) . t| (its beam's axial strain times its length) reaches
the breakpoint of its stage; it lowers the link's axial secant to the next one, a rank-1
downdate of the axial part of its element matrix, as for a steel beam. The link's springs across
the bar and on the rotations, which the kernels do not hold, add their forces here."""
from __future__ import annotations

import numpy as np

from .base import Law, first_reached, register

OP_BOND = 10


@register
class Bond(Law):
    name = "bond"
    ops = {OP_BOND: "bond secant step"}
    beam_ops = (OP_BOND,)

    @classmethod
    def wanted(cls, model, analysis) -> bool:
        return model.bond is not None

    def __init__(self, pred) -> None:
        super().__init__(pred)
        b = pred.model.bond
        self.links = b
        self.link_of = np.full(pred.model.lattice.beam_count, -1)
        self.link_of[b.beams] = np.arange(b.count)
        self.nodes = pred.model.lattice.beam_nodes[b.beams]
        pred.state.add("bond_stage", np.zeros(b.count, dtype=np.int64))

    def summary(self) -> dict:
        return {"bond_links": int(self.links.count),
                "bond_steps": int(np.sum(self.pred.state.bond_stage))}

    def candidate(self, pred, ev) -> tuple[float, int]:
        """The smallest s_k / |slip per unit load factor| over the links (the kernels' strain of
        a link is its slip over its length)."""
        b = self.links
        slip = np.abs(ev.eps[b.beams]) * b.length
        return first_reached(b.target(pred.state.bond_stage), slip, b.beams)

    def take(self, pred, item: int, event) -> None:
        self.step(pred, item, True)

    def replay(self, pred, ops: list, k: int, numeric: bool) -> int:
        self.step(pred, ops[k][1], numeric)
        return k + 1

    def step(self, pred, e: int, numeric: bool) -> None:
        """Bond link (beam) e takes its next secant: EA from stage k's to stage k + 1's."""
        st, link = pred.state, int(self.link_of[e])
        st.bond_stage[link] += 1
        new = self.links.axial_of(link, int(st.bond_stage[link])) * float(self.links.length[link])
        d_ea = float(st.ea[e]) - new
        st.ea[e] = new
        st.ops.append((OP_BOND, e))
        pred.downdate_axial(e, d_ea, numeric)

    def add_forces(self, pred, ev) -> None:
        """K u of the links' springs across the bar and on the rotations."""
        f = self.links.forces(pred.evaluated_u, self.nodes)
        np.add.at(ev.forces, self.nodes[:, 1], -f)
        np.add.at(ev.forces, self.nodes[:, 0], f)

    @classmethod
    def check_ops(cls, model, ops: np.ndarray) -> bool:
        """Only bond links take bond steps."""
        if model.bond is None:
            return not np.any(ops[:, 0] == OP_BOND)
        return bool(np.all(np.isin(ops[ops[:, 0] == OP_BOND, 1], model.bond.beams)))
