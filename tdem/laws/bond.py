"""Bond slip of bars (``[[rebar]] bond = "slip"``, tdem.bond): each bond link between a
particle and its steel node follows Model Code 2010's tau(s) by secant steps. A step comes when
the link's slip |t . (u_node - u_particle - theta_particle x r)| (r the rigid arm from the
particle to the node) reaches the breakpoint of its stage; it lowers the link's axial secant to
the next one, a rank-1 downdate (k_k - k_(k+1)) a a^T along the slip's gradient a, as for a
steel beam. The kernels hold nothing of a link: its forces are added here, and its slip over its
length is written into the evaluation as its beam's strain."""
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
        self.kinematics = b.kinematics(pred.model.dim)      # (L, nd, 2 nd) each link's B
        self.gradient = b.along(pred.model.dim)             # (L, 2 nd) its a = B^T (t, 0)
        pred.state.add("bond_stage", np.zeros(b.count, dtype=np.int64))

    def summary(self) -> dict:
        return {"bond_links": int(self.links.count),
                "bond_steps": int(np.sum(self.pred.state.bond_stage))}

    def candidate(self, pred, ev) -> tuple[float, int]:
        """The smallest s_k / |slip per unit load factor| over the links (add_forces wrote each
        link's slip over its length as its beam's strain)."""
        b = self.links
        slip = np.abs(ev.eps[b.beams]) * b.length
        return first_reached(b.target(pred.state.bond_stage), slip, b.beams)

    def take(self, pred, item: int, event) -> None:
        self.step(pred, item, True)

    def replay(self, pred, ops: list, k: int, numeric: bool) -> int:
        self.step(pred, ops[k][1], numeric)
        return k + 1

    def step(self, pred, e: int, numeric: bool) -> None:
        """Bond link (beam) e takes its next secant: K - (k_k - k_(k+1)) a a^T, a its slip's
        gradient on its end dofs."""
        st, link = pred.state, int(self.link_of[e])
        k = int(st.bond_stage[link])
        drop = self.links.axial_of(link, k) - self.links.axial_of(link, k + 1)
        st.bond_stage[link] += 1
        st.ops.append((OP_BOND, e))
        if drop > 0:
            pred.downdate_along(e, self.gradient[link] * np.sqrt(drop), numeric)

    def add_forces(self, pred, ev) -> None:
        """K u of the links at their stages, on their particles and steel nodes; each link's slip
        over its length as its beam's strain."""
        b = self.links.at(pred.state.bond_stage)
        slip, f = b.slip_and_forces(pred.evaluated_u, self.nodes, self.kinematics)
        nd = f.shape[1] // 2
        np.add.at(ev.forces, self.nodes[:, 0], f[:, :nd])
        np.add.at(ev.forces, self.nodes[:, 1], f[:, nd:])
        ev.eps[b.beams] = slip / b.length

    @classmethod
    def check_ops(cls, model, ops: np.ndarray) -> bool:
        """Only bond links take bond steps."""
        if model.bond is None:
            return not np.any(ops[:, 0] == OP_BOND)
        return bool(np.all(np.isin(ops[ops[:, 0] == OP_BOND, 1], model.bond.beams)))
