"""Compression across closed cracks (docs/model.md, section 9, ``[analysis] contact = "axial"``).

A broken beam whose particles come back together, axial gap g = (u_j - u_i) . n < 0, carries its
axial stiffness EA/l again, in compression only. The unit problem (imposed dofs at the unit
pattern) minimises the energy

    Pi(u) = 1/2 u^T K_s u + sum over broken beams of EA / (2 l) min(0, g_e(u))^2,

K_s holding the intact beams and the mechanism springs. Pi is convex, piecewise quadratic and
C^1, and strictly convex on the free dofs, so its minimiser u1 is unique; the loads being imposed
displacements scaled by lambda, the minimiser at lambda is lambda u1. The contact set is thus a
property of u1 alone, each event's critical load factor stays the exact root of the criterion, and
the set only changes when a beam breaks or a steel beam takes a secant step.

After each event the set is settled by a semismooth Newton method with an exact line search
(``Contact._settle``): the factor holds K_A = K_s + sum over the set A of EA/l a a^T; the
Newton point v minimises Pi_A (one solve); if the gaps of v agree with A it is the solution, else
the iterate moves to the minimiser of Pi on the segment towards v (exact_line_search) and A
becomes the iterate's own set, each change a rank-k up/downdate of the factor. Pi decreases
strictly at every step; the directions are Newton directions of a strongly convex C^1 function
with bounded generalized Hessians, so the iterates converge to u1, and once they are near it every
Newton point is u1 itself (each piece active there has its minimiser at u1): the method stops
after finitely many steps. SETTLE_LIMIT guards the loop anyway.

Contacts count as links: a part cut off by broken beams is held by its contacts. So that every
K_A stays positive definite whatever contacts are open, a part cut off with free rigid motions
gets weak springs (SPRING_SHARE x the median diagonal stiffness) on an isostatic set of its dofs
when it is cut off, and keeps them: the energy stays one fixed function during a settle, which the
termination argument needs. They carry a force of order SPRING_SHARE against the contacts; the
largest share of the reaction they take is reported (``spring_share``). The run stops
``disconnected`` when no part that is loaded is also supported through intact beams and contacts.
"""
from __future__ import annotations

import logging
from time import perf_counter

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..assembly import beam_dofs
from ..errors import NumericalError, TdemError
from ..model import BeamState
from .base import OP_BREAK, Law, register

log = logging.getLogger(__name__)

OP_CONTACT_ON, OP_CONTACT_OFF, OP_SPRING_ON, OP_GROUP = 4, 5, 6, 8
SETTLE_LIMIT = 2000        # Newton steps per event before the contact set is declared unsettled
GAP_TOL = 1e-12            # gaps within GAP_TOL x the largest one count as zero
SPRING_SHARE = 1e-6        # stiffness of the weak springs of cut-off parts, x the median diagonal
BROKEN = BeamState.BROKEN
CONTACT_MODES = ("none", "axial")


def exact_line_search(g0: np.ndarray, dg: np.ndarray, k: np.ndarray, s0: float, s1: float) -> float:
    """The step t in [0, 1] that minimises the convex energy along a segment x + t d.

    phi'(t) = (1 - t) s0 + t s1 + sum_e k_e min(0, g0_e + t dg_e) dg_e is continuous, piecewise
    linear and non-decreasing: s0 and s1 are the slopes of the smooth part at the two ends, g0 the
    gaps at x (m), dg their change along d, k the contact stiffnesses (N/m). Returns 1 when
    phi'(1) <= 0, else the root of phi', found on its linear piece between two kinks.
    """
    def slope(t: float) -> float:
        return (1.0 - t) * s0 + t * s1 + float(np.sum(k * np.minimum(0.0, g0 + t * dg) * dg))

    if slope(1.0) <= 0.0:
        return 1.0
    moving = dg != 0
    knots = -g0[moving] / dg[moving]
    pts = np.concatenate([[0.0], np.unique(knots[(knots > 0) & (knots < 1)]), [1.0]])
    lo, hi = 0, len(pts) - 1
    if slope(0.0) >= 0.0:
        return 0.0
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if slope(pts[mid]) < 0.0 else (lo, mid)
    fa, fb = slope(pts[lo]), slope(pts[hi])
    return float(pts[lo] + (pts[hi] - pts[lo]) * (-fa) / (fb - fa))


@register
class Contact(Law):
    """Compression across closed cracks (module docstring). The contact set (``state.contact``,
    (B,) bool) and the mechanism springs (``state.spring_dof``, (F,) bool) are part of the event
    state; every change of them is logged in the op log for a bitwise replay. The law takes over
    the predictor's ``fragments``: a break never stops the run here, and cut-off parts are held
    by weak springs instead of pins."""

    name = "contact"
    ops = {OP_CONTACT_ON: "contact closed", OP_CONTACT_OFF: "contact opened",
           OP_SPRING_ON: "weak spring", OP_GROUP: "group of the next ops"}
    beam_ops = (OP_CONTACT_ON, OP_CONTACT_OFF)
    dof_ops = (OP_SPRING_ON,)
    group_ops = (OP_GROUP,)

    @classmethod
    def wanted(cls, model, settings) -> bool:
        return settings.get("contact", "none") == "axial"

    def __init__(self, pred) -> None:
        super().__init__(pred)
        model = pred.model
        pred.state.add("contact", np.zeros(model.lattice.beam_count, dtype=bool))
        pred.state.add("spring_dof", np.zeros(len(pred.dofmap.free), dtype=bool))
        pred.fragments = self
        self.contact_k = model.ea / model.lattice.beam_length       # (B,) EA/l, N/m
        self.spring_k = SPRING_SHARE * pred.pin_stiffness
        self._parts_changed, self._last_cut = False, None
        self.spring_share = 0.0         # largest |spring forces| / |reactions| of a settled state
        self.settle_steps = 0

    def summary(self) -> dict:
        return {"contact": "axial", "contacts": int(np.sum(self.pred.state.contact)),
                "contact_settle_steps": self.settle_steps, "spring_share": self.spring_share}

    # ------------------------------------------------------------------ forces and terms
    def add_forces(self, pred, ev) -> None:
        """Add EA/l g a of every contact to the intact beams' forces (the linear K_A u)."""
        act = np.flatnonzero(pred.state.contact)
        if not len(act):
            return
        lat, dim = pred.model.lattice, pred.model.dim
        push = (self.contact_k[act] * ev.eps[act] * lat.beam_length[act])[:, None] * lat.beam_normal[act]
        np.add.at(ev.forces[:, :dim], lat.beam_nodes[act, 1], push)
        np.add.at(ev.forces[:, :dim], lat.beam_nodes[act, 0], -push)

    def k_terms(self, pred) -> list:
        act = np.flatnonzero(pred.state.contact)
        if not len(act):
            return []
        rows, c, _ = self._axial_columns(act)
        return [(rows, c)]

    # ------------------------------------------------------------------ fragments: weak springs
    def has_pin_forces(self) -> bool:
        return True

    def pin_forces(self, u_free: np.ndarray) -> np.ndarray:
        """The weak springs' forces on the free dofs."""
        out = np.zeros_like(u_free)
        rows = self.pred.state.spring_dof
        out[rows] = self.spring_k * u_free[rows]
        return out

    def pin_terms(self):
        rows = np.flatnonzero(self.pred.state.spring_dof)
        return [(rows, self._springs(len(rows)))] if len(rows) else []

    def held(self, parts: np.ndarray) -> np.ndarray:
        """Dofs held by a support, a load or a weak spring."""
        pred = self.pred
        nd = pred.dofmap.nd
        loc = pred.free_index[(parts[:, None] * nd + np.arange(nd)).ravel()]
        return pred._constrained(parts) | ((loc >= 0) & pred.state.spring_dof[np.maximum(loc, 0)])

    def _springs(self, count: int) -> np.ndarray:
        return np.eye(count) * np.sqrt(self.spring_k)

    def remove(self, e: int) -> bool:
        """Break beam e; closed at the event (eps < 0), it stays in contact. The split, if any,
        is settled with the contacts (never a stop here: see after_step)."""
        eps = self.pred.last_eval.eps if self.pred.last_eval is not None else None
        closed = eps is not None and eps[e] < 0
        self._change(on=[e] if closed else [], breaks=[e])
        return False

    # ------------------------------------------------------------------ events
    def after_step(self, pred, event) -> None:
        """The contact set settled for the new state; an event after which nothing loaded is
        supported any more is marked disconnected."""
        t = perf_counter()
        cut = self._settle()
        pred.state.timers["contact"] += perf_counter() - t
        if cut is not None:
            event.disconnected, event.cut = True, cut

    def _change(self, on=(), breaks=(), off=()) -> None:
        """Contacts closed (``on``), beams broken, contacts opened (``off``), in an order that
        keeps K SPD: additions (contacts, the weak springs of new parts), then removals."""
        pred = self.pred
        if len(on):
            self._flip(OP_CONTACT_ON, on)
            self._parts_changed = True
        springs = []
        for e in breaks:
            pred.state.beam_state[e] = BROKEN
            springs.append(self._split(int(e)))
        add = np.unique(np.concatenate(springs)) if springs else np.zeros(0, dtype=np.int64)
        if len(add):
            self._flip(OP_SPRING_ON, add)
        for e in breaks:
            pred.downdate_beam(int(e))
            pred.state.ops.append((OP_BREAK, int(e)))
        if len(off):
            self._flip(OP_CONTACT_OFF, off)
            self._parts_changed = True
        pred.cached = None

    def _flip(self, kind: int, args, numeric: bool = True, log_op: bool = True) -> None:
        """One rank-k up/downdate: contacts closed or opened, springs added or removed
        (``numeric`` False: the state and the rhs only, for a replay)."""
        pred, st = self.pred, self.pred.state
        args = np.asarray(args, dtype=np.int64)
        grow = kind in (OP_CONTACT_ON, OP_SPRING_ON)
        if kind in (OP_CONTACT_ON, OP_CONTACT_OFF):
            st.contact[args] = grow
            rows, c, delta = self._axial_columns(args, rhs_sign=-1.0 if grow else 1.0)
        else:
            st.spring_dof[args] = grow
            rows, c, delta = args, self._springs(len(args)), None
        if log_op:
            st.ops.append((OP_GROUP, len(args)))
            st.ops.extend((kind, int(a)) for a in args)
        if not numeric:
            if delta is not None:
                st.rhs[rows] += delta
            return
        t = perf_counter()
        factor = pred.tracked_factor()
        (factor.update if grow else factor.downdate)(rows, c, delta)
        st.timers["downdate"] += perf_counter() - t

    def _axial_columns(self, beams: np.ndarray, rhs_sign: float = 0.0) -> tuple:
        """(rows, C, delta): C C^T = sum of EA/l a a^T over ``beams`` on the free rows, a = (-n, +n)
        on the translations; delta: the change of the right-hand side on those rows for the
        imposed dofs they touch, rhs_sign -1 (added) or +1 (removed); None when none is touched."""
        dofs = beam_dofs(self.pred.model, beams)
        nd, dim = self.pred.dofmap.nd, self.pred.model.dim
        n = self.pred.model.lattice.beam_normal[beams]
        a = np.zeros((len(beams), 2 * nd))
        a[:, :dim], a[:, nd:nd + dim] = -n, n
        a *= np.sqrt(self.contact_k[beams])[:, None]
        loc = self.pred.free_index[dofs]
        free = loc >= 0
        rows = np.unique(loc[free])
        pos = np.searchsorted(rows, loc[free])
        c = np.zeros((len(rows), len(beams)))
        col = np.broadcast_to(np.arange(len(beams))[:, None], loc.shape)
        np.add.at(c, (pos, col[free]), a[free])
        delta = None
        if rhs_sign and not np.all(free):
            w = np.sum(a * np.where(free, 0.0, self.pred.dofmap.pattern[dofs]), axis=1)
            delta = np.zeros(len(rows))
            np.add.at(delta, pos, rhs_sign * (a * w[:, None])[free])
        return rows, c, delta

    # ------------------------------------------------------------------ parts
    def _split(self, e: int) -> np.ndarray:
        """After beam e broke: relabel the part it cut off (intact beams only); returns the free
        dofs of new weak springs, an isostatic set for the rigid motions of either side that
        neither a constraint nor an earlier spring holds (Predictor.pin_rows)."""
        pred, st = self.pred, self.pred.state
        i, j = (int(x) for x in pred.model.lattice.beam_nodes[e])
        t = perf_counter()
        side = pred.side(i, j)
        st.timers["connectivity"] += perf_counter() - t
        if side is None:
            return np.zeros(0, dtype=np.int64)
        old = st.labels[i]
        rest = np.flatnonzero(st.labels == old)
        rest = rest[~np.isin(rest, side)]
        st.labels[side] = int(st.labels.max()) + 1
        self._parts_changed = True
        rows = [pred.pin_rows(part) for part in (side, rest) if pred._free_modes(part)]
        return np.unique(np.concatenate(rows)) if rows else np.zeros(0, dtype=np.int64)

    def _cut(self) -> np.ndarray | None:
        """None while a loaded part is supported through intact beams and contacts; else the
        particles of the smallest part."""
        if not self._parts_changed:
            return self._last_cut
        self._parts_changed = False
        labs, inv = np.unique(self.pred.state.labels, return_inverse=True)
        ends = inv[self.pred.model.lattice.beam_nodes[np.flatnonzero(self.pred.state.contact)]]
        n = len(labs)
        graph = sp.csr_matrix((np.ones(len(ends)), (ends[:, 0], ends[:, 1])), shape=(n, n))
        _, cluster = connected_components(graph, directed=False)
        of = cluster[inv]
        if np.intersect1d(of[self.pred.dofmap.load_particles], of[self.pred.dofmap.support_particles]).size:
            self._last_cut = None
            return None
        sizes = np.bincount(of)
        self._last_cut = np.flatnonzero(of == int(np.argmin(np.where(sizes > 0, sizes, of.size + 1))))
        return self._last_cut

    # ------------------------------------------------------------------ the contact set
    def _settle(self) -> np.ndarray | None:
        """Settle the contact set of the current state (module docstring); returns _cut(). The
        first solve is the next event's (kernels and drift check); the Newton steps after it
        solve and take the gaps of the broken beams alone, and the settled state is evaluated
        once more by the kernels."""
        broken = np.flatnonzero(self.pred.state.beam_state == BROKEN)
        if not len(broken):
            return None
        k = self.contact_k[broken]
        u, ev = self.pred.fresh_solve()
        g_v = ev.eps[broken] * self.pred.model.lattice.beam_length[broken]
        x = None
        for _ in range(SETTLE_LIMIT):
            act = self.pred.state.contact[broken]
            tol = GAP_TOL * max(float(np.max(np.abs(g_v))), 1e-300)
            if not np.any((act & (g_v > tol)) | (~act & (g_v < -tol))):
                u, ev = (u, ev) if ev is not None else self._evaluated(u)
                self.pred.cached = (u, ev)
                self._note_spring_share(u, ev)
                return self._cut()
            self.settle_steps += 1
            v = (u.ravel()[self.pred.dofmap.free], g_v, self._smooth_forces(broken[act], g_v[act]))
            x = v if x is None else self._line_step(x, v, k)
            want = np.where(x[1] < -tol, True, np.where(x[1] > tol, False, g_v < 0))
            on, off = broken[want & ~act], broken[~want & act]
            if len(on) or len(off):
                self._change(on=on, off=off)
                u, ev = self._newton_point(), None
                g_v = self._gaps(u, broken)
        raise NumericalError(f"the contact set did not settle in {SETTLE_LIMIT} Newton steps at "
                             f"event {self.pred.state.events}")

    def _newton_point(self) -> np.ndarray:
        """u (N, nd) of the factor's system: a solve without the kernels."""
        t = perf_counter()
        u_free = self.pred.tracked_factor().solution()
        self.pred.state.timers["solve"] += perf_counter() - t
        if not np.all(np.isfinite(u_free)):
            raise NumericalError(f"non-finite displacement at event {self.pred.state.events}")
        return self.pred.dofmap.scatter(u_free)

    def _gaps(self, u: np.ndarray, beams: np.ndarray) -> np.ndarray:
        """Axial gaps (u_j - u_i) . n of the given beams (m)."""
        lat, dim = self.pred.model.lattice, self.pred.model.dim
        nodes = lat.beam_nodes[beams]
        return np.sum((u[nodes[:, 1], :dim] - u[nodes[:, 0], :dim]) * lat.beam_normal[beams], axis=1)

    def _smooth_forces(self, closed: np.ndarray, gaps: np.ndarray) -> np.ndarray:
        """K_s v on the free dofs at a Newton point v of the set ``closed``: minus the contacts'
        forces EA/l g a there (equilibrium of K_A v = b), no kernel needed."""
        lat, dim, nd = self.pred.model.lattice, self.pred.model.dim, self.pred.dofmap.nd
        f = np.zeros((lat.particle_count, nd))
        push = (self.contact_k[closed] * gaps)[:, None] * lat.beam_normal[closed]
        np.add.at(f[:, :dim], lat.beam_nodes[closed, 1], push)
        np.add.at(f[:, :dim], lat.beam_nodes[closed, 0], -push)
        return -f.ravel()[self.pred.dofmap.free]

    def _evaluated(self, u: np.ndarray):
        """(u, Evaluation) of a settled Newton point: the kernels and the drift check (a fresh
        solve through Predictor._solve when the residual is above the tolerance)."""
        t = perf_counter()
        ev = self.pred.evaluate(u)
        self.pred.state.timers["kernels"] += perf_counter() - t
        res = self.pred.residual(ev.forces, u)
        if res > max(self.pred.residual_tol, 2.0 * self.pred.state.residual_floor):
            return self.pred.fresh_solve()
        self.pred.state.max_residual = max(self.pred.state.max_residual, res)
        return u, ev

    def _note_spring_share(self, u: np.ndarray, ev) -> None:
        if not np.any(self.pred.state.spring_dof):
            return
        spring = np.sum(np.abs(self.pin_forces(u.ravel()[self.pred.dofmap.free])))
        reaction = np.sum(np.abs(ev.forces.ravel()[self.pred.dofmap.fixed]))
        self.spring_share = max(self.spring_share, float(spring / max(reaction, 1e-300)))

    def _line_step(self, x: tuple, v: tuple, k: np.ndarray) -> tuple:
        """The minimiser of the energy on the segment from x to the Newton point v; each is
        (free displacements, gaps of the broken beams, K_s u on the free dofs)."""
        d = v[0] - x[0]
        s0, s1 = float(d @ x[2]), float(d @ v[2])
        t = exact_line_search(x[1], v[1] - x[1], k, s0, s1)
        return tuple(a + t * (b - a) for a, b in zip(x, v))

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self) -> dict[str, np.ndarray]:
        """The settle counters summary.json reports."""
        return {"contact_stats": np.array([self.settle_steps, self.spring_share], float)}

    def restore(self, ck: dict) -> None:
        stats = np.asarray(ck.get("contact_stats", np.zeros(2)), dtype=float)
        if stats.shape != (2,) or not np.all(np.isfinite(stats)):
            raise TdemError("checkpoint.npz", "contact_stats", "corrupt checkpoint: want f8 (2,)",
                            f"{stats.dtype} {stats.shape}")
        self.settle_steps, self.spring_share = int(stats[0]), float(stats[1])
        self._parts_changed, self.pred.cached = True, None

    def replay(self, pred, ops: list, k: int, numeric: bool) -> int:
        """A contact or spring group, one rank-k call as in the run."""
        kind, arg = ops[k]
        if kind != OP_GROUP:
            raise ValueError(f"op {kind} outside a group")
        group = ops[k + 1:k + 1 + arg]
        self._flip(group[0][0], [a for _, a in group], numeric, log_op=False)
        return k + 1 + arg
