"""The elastic-prediction event loop: one beam (or one batch) broken per solve, fragments pinned,
drift monitored, every step logged so that a checkpoint can be replayed bitwise."""
from __future__ import annotations

import logging
from collections import defaultdict
from dataclasses import dataclass, field, replace
from time import perf_counter

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .assembly import DofMap, assemble, beam_dofs, element_stack, free_mode_basis, free_rigid_modes, \
    rigid_modes
from .beams import secant_ratio, yield_switch_strain
from .errors import NumericalError, TdemError
from .kernels import BeamKernels
from .model import BeamState, Model, tooth_strain
from .scene import SOLVER_DEFAULTS
from .solver import Factor, low_rank_factor

log = logging.getLogger(__name__)

TIE_TOL = 1e-12
OP_BREAK, OP_PIN, OP_REFACTOR, OP_YIELD, OP_SOFTEN = 0, 1, 2, 3, 9
OP_BOND = 10                     # a bond link's secant step (tdem.bond)
BROKEN, FRAGMENT = BeamState.BROKEN, BeamState.FRAGMENT
RESIDUAL_LIMIT = 1e-6            # a fresh factorization's residual beyond it: results meaningless


class IllConditioned(NumericalError):
    """The residual stays above RESIDUAL_LIMIT after a fresh factorization (no event counted)."""


def _first(a_val: float, a_idx: int, b_val: float, b_idx: int) -> bool:
    """Whether candidate a comes first: the smaller load factor, ties within TIE_TOL relative
    to the smaller beam index (docs/model.md, section 4)."""
    if abs(a_val - b_val) <= TIE_TOL * max(abs(a_val), abs(b_val)):
        return a_idx < b_idx
    return a_val < b_val


def _norm(x: np.ndarray) -> float:
    """2-norm without BLAS (a threaded ddot contends with Taichi's threads on the hot path) and
    without a temporary array."""
    return float(np.sqrt(np.einsum("i,i", x, x)))


@dataclass
class EventState:
    """Everything an event changes, with shapes fixed when the Predictor is built: beam states
    (B,), pinned particles and component labels (N,), the free right-hand side (F,), the live
    components, the pinned fragments, the op log that replays the factor, counters, timers."""

    beam_state: np.ndarray                  # (B,) int32 BeamState
    pinned: np.ndarray                      # (N,) bool: inside a pinned fragment
    labels: np.ndarray                      # (N,) connected-component label
    rhs: np.ndarray                         # (F,) free right-hand side of the unit pattern
    live: set                               # labels of loaded, supported, held components
    pin_dof: np.ndarray                     # (F,) bool: free dofs holding a pin's spring
    yield_stage: np.ndarray                 # (B,) secant steps taken by each steel beam
    tooth: np.ndarray | None = None         # (B,) saw-tooth stages taken by each concrete beam
    contact: np.ndarray | None = None       # (B,) bool: broken beam carrying compression (contact.py)
    spring_dof: np.ndarray | None = None    # (F,) bool: free dofs holding a mechanism spring (contact.py)
    bond_stage: np.ndarray | None = None    # (L,) secant steps taken by each bond link (tdem.bond)
    pins: list = field(default_factory=list)     # particle sets whose rigid modes are pinned
    pin_rows: list = field(default_factory=list)  # the free dofs of each pin's springs
    ops: list = field(default_factory=list)      # (kind, beam or pin number), OP_*
    events: int = 0
    max_residual: float = 0.0
    residual_floor: float = 0.0
    refactorizations: int = 0
    since_refactor: int = 0
    timers: dict = field(default_factory=lambda: defaultdict(float))   # seconds per phase

    def checkpoint(self) -> dict[str, np.ndarray]:
        """The state as plain arrays (the checkpoint.npz entries of docs/user-guide.md)."""
        return {"events": self.events, "beam_state": self.beam_state,
                "labels": self.labels.astype(np.int32),
                "rhs": self.rhs, "ops": np.array(self.ops, dtype=np.int64).reshape(-1, 2),
                "live": np.array(sorted(self.live), dtype=np.int64),
                "pin_ptr": np.concatenate([[0], np.cumsum([len(p) for p in self.pins])]).astype(np.int64),
                "pin_parts": np.concatenate(self.pins).astype(np.int64) if self.pins else
                np.zeros(0, dtype=np.int64),
                "counts": np.array([self.refactorizations, self.since_refactor], dtype=np.int64)}


STATE_FIELDS = ("beam_state", "pinned", "labels", "rhs", "live", "pin_dof", "yield_stage",
                "tooth", "contact", "spring_dof", "bond_stage", "pins", "pin_rows", "ops", "events",
                "max_residual", "residual_floor", "refactorizations", "since_refactor", "timers")


@dataclass
class Event:
    """One recorded point of the saw-tooth curve (before its beams are removed)."""

    index: int                   # 1-based
    load_factor: float
    displacement: float          # lambda * max |imposed pattern|, m
    force: float                 # work-conjugate reaction of the imposed pattern, N
    beam: int                    # the critical beam (the first of a batch)
    beams: np.ndarray = field(repr=False)   # every beam broken by this event
    u1: np.ndarray = field(repr=False)      # (N, nd) unit solution at this point
    disconnected: bool = False
    cut: np.ndarray | None = field(default=None, repr=False)   # the smaller part of that last split
    yielded: bool = False        # a secant step of steel beam ``beam`` (nothing broken)
    softened: bool = False       # a saw-tooth step of concrete beam ``beam`` (nothing broken)
    slipped: bool = False        # a secant step of bond link ``beam`` (nothing broken; tdem.bond)
    eps: np.ndarray | None = field(default=None, repr=False)   # (B,) per unit load factor
    dth: np.ndarray | None = field(default=None, repr=False)   # (B,) per unit load factor


KNOBS = dict(SOLVER_DEFAULTS)   # the scene's defaults (tdem.scene.SOLVER_DEFAULTS)
# (contact.make_predictor also takes contact = "none" | "axial")


def split_side(a: int, b: int, neighbours) -> np.ndarray | None:
    """None if particles a and b are linked, else the particles of the smaller side (sorted):
    a bidirectional breadth-first search that grows the smaller frontier. ``neighbours(p)``
    gives the particles linked to p, in a fixed order."""
    seen = ({a}, {b})
    queues = ([a], [b])
    heads = [0, 0]
    while True:
        s = 0 if len(queues[0]) - heads[0] <= len(queues[1]) - heads[1] else 1
        if heads[s] == len(queues[s]):
            return np.array(sorted(seen[s]))
        p = queues[s][heads[s]]
        heads[s] += 1
        mine, other = seen[s], seen[1 - s]
        for q in neighbours(p):
            if q in other:
                return None
            if q not in mine:
                mine.add(q)
                queues[s].append(q)


class Predictor:
    """The event loop over a frozen Model and DofMap; everything it changes is ``self.state``
    (an EventState, whose fields are also readable and settable as attributes of the Predictor).

    Parameters
    ----------
    analysis : the scene's Analysis (criterion "exact" or "inverse-P"; residual_tol:
        refactorize when ||K u - f|| / ||f|| exceeds it; refactor_every: also every N events,
        0 never; batch_tolerance: break every beam with lambda <= lambda_min (1 + delta) in one
        event). None: the defaults of KNOBS.
    file : the scene file, named by the errors.
    knobs : any of KNOBS, overriding the analysis.
    """

    def __init__(self, model: Model, dofmap: DofMap, analysis=None, file: str = "scene", **knobs):
        kn = {k: getattr(analysis, k) if analysis is not None else v for k, v in KNOBS.items()}
        kn.update(knobs)
        self.model, self.dofmap, self.file = model, dofmap, file
        self.inverse_p = kn["criterion"] == "inverse-P"
        self.residual_tol, self.refactor_every = kn["residual_tol"], kn["refactor_every"]
        self.batch_tolerance = kn["batch_tolerance"]
        self.kernels = BeamKernels(model)
        self.ke = element_stack(model)
        self.free_index = dofmap.free_index
        # (B, 2 nd) each beam's end dofs among the free ones, -1 where imposed
        self._beam_loc = self.free_index[beam_dofs(model, np.arange(model.lattice.beam_count))]
        self._beam_loc.flags.writeable = False              # beam_term hands out its rows
        self._free32 = dofmap.free.astype(np.int32)         # where the solve writes into u
        self._free_mask = np.zeros(dofmap.pattern.size)     # 1.0 on the free dofs
        self._free_mask[dofmap.free] = 1.0
        k = assemble(model, ke=self.ke)
        self._k_fc = k[dofmap.free][:, dofmap.fixed]
        k_ff = k[dofmap.free][:, dofmap.free]
        diag = k_ff.diagonal()
        self.pin_stiffness = float(np.median(diag)) if len(diag) else 1.0
        self.state = self._initial_state()
        self.factor = Factor(k_ff, rhs=self.state.rhs)   # tracked: the fused forward solve
        self.pattern_scale = float(np.abs(dofmap.pattern).max()) or 1.0
        self.cut: np.ndarray | None = None        # the smaller part of a split that stopped the run
        self.yielding = (np.flatnonzero(np.isfinite(model.yield_strain))
                         if model.yield_strain is not None else np.zeros(0, dtype=np.int64))
        if len(self.yielding):
            self.kernels.ea = self.kernels.ea.copy()      # the secant EA of each steel beam
        self.softening = model.soften is not None
        if self.softening:                                # each beam's saw-tooth stage
            k = self.kernels
            k.ea, k.ei, k.gj = k.ea.copy(), k.ei.copy(), k.gj.copy()
            k.inv_eps, k.inv_theta = k.inv_eps.copy(), k.inv_theta.copy()
        self.bond = model.bond                            # bond links (tdem.bond) or None
        if self.bond is not None:
            self.bond_k = self.bond.current().copy()      # each link's secant axial stiffness
            self._bond_link = np.full(model.lattice.beam_count, -1)
            self._bond_link[self.bond.beams] = np.arange(self.bond.count)
            self._bond_nodes = model.lattice.beam_nodes[self.bond.beams]

    def _initial_state(self) -> EventState:
        lat, dm = self.model.lattice, self.dofmap
        labels = self._initial_components()
        live = {int(c) for c in np.unique(labels[dm.load_particles])
                if self._carries_load(np.flatnonzero(labels == c))}
        bond = self.model.bond
        return EventState(np.zeros(lat.beam_count, dtype=np.int32),
                          np.zeros(lat.particle_count, dtype=bool), labels,
                          -(self._k_fc @ dm.pattern[dm.fixed]), live,
                          np.zeros(len(dm.free), dtype=bool), np.zeros(lat.beam_count, dtype=np.int64),
                          np.zeros(lat.beam_count, dtype=np.int64),
                          np.zeros(lat.beam_count, dtype=bool), np.zeros(len(dm.free), dtype=bool),
                          np.zeros(bond.count, dtype=np.int64) if bond is not None else None)

    # ------------------------------------------------------------------ connectivity
    def _graph(self, active: np.ndarray) -> sp.csr_matrix:
        lat = self.model.lattice
        nodes = lat.beam_nodes[active]
        n = lat.particle_count
        return sp.csr_matrix((np.ones(len(nodes)), (nodes[:, 0], nodes[:, 1])), shape=(n, n))

    def _initial_components(self) -> np.ndarray:
        count, labels = connected_components(self._graph(np.ones(self.model.lattice.beam_count, bool)),
                                             directed=False)
        for c in range(count):
            parts = np.flatnonzero(labels == c)
            if self._free_modes(parts, self._constrained(parts)):
                raise TdemError(self.file, "support", "a part of the lattice is not held against "
                                "rigid motion by the supports and loads (isolated particles, a "
                                "separate solid?)", f"{len(parts)} particles")
        return labels

    def _free_modes(self, parts: np.ndarray, held: np.ndarray | None = None) -> int:
        held = self._held(parts) if held is None else held
        return free_rigid_modes(self.model.lattice.points[parts], self.model.dim, held)

    def _constrained(self, parts: np.ndarray) -> np.ndarray:
        """(len(parts) nd,) bool: dofs held by a support or a load."""
        nd = self.dofmap.nd
        return self.dofmap.constrained[(parts[:, None] * nd + np.arange(nd)).ravel()]

    def _held(self, parts: np.ndarray) -> np.ndarray:
        """(len(parts) nd,) bool: dofs held by a support, a load or an earlier pin's spring."""
        nd = self.dofmap.nd
        loc = self.free_index[(parts[:, None] * nd + np.arange(nd)).ravel()]
        return self._constrained(parts) | ((loc >= 0) & self.pin_dof[np.maximum(loc, 0)])

    def _loaded(self, parts: np.ndarray) -> bool:
        return bool(np.any(self.dofmap.pattern.reshape(-1, self.dofmap.nd)[parts] != 0))

    def _carries_load(self, parts: np.ndarray) -> bool:
        """Whether a part is in the load path: loaded, supported, and its imposed values (the
        loads' and the supports' zeros) not met by a rigid motion of it alone. A piece that
        holds a load and only supports that the load's motion does not strain (a uy support
        beside a ux load, a zero-valued load dof) is broken off: it carries no force."""
        if not (self._loaded(parts) and self._supported(parts)):
            return False
        held = self._constrained(parts)
        values = self.dofmap.pattern.reshape(-1, self.dofmap.nd)[parts].ravel()[held]
        modes = rigid_modes(self.model.lattice.points[parts], self.model.dim)[held]
        coef = np.linalg.lstsq(modes, values, rcond=None)[0]
        return bool(np.linalg.norm(modes @ coef - values) > 1e-9 * np.linalg.norm(values))

    def _supported(self, parts: np.ndarray) -> bool:
        return bool(np.any(np.isin(parts, self.dofmap.support_particles)))

    def _side(self, a: int, b: int) -> np.ndarray | None:
        """After a removal: None if a and b are still linked, else the smaller side's particles
        (``split_side`` over the intact beams)."""
        k, state = self.kernels, self.beam_state
        ptr, inc, other = k.ptr_list, k.incident, k.other
        broken = int(BROKEN)          # a plain int: comparing with the enum costs numpy lookups

        def neighbours(p: int) -> list:
            lo, hi = ptr[p], ptr[p + 1]
            return other[lo:hi][state[inc[lo:hi]] != broken].tolist()   # intact, incidence order
        return split_side(a, b, neighbours)

    # ------------------------------------------------------------------ one event
    def solve(self) -> tuple[np.ndarray, np.ndarray]:
        """Unit solution u1 (N, nd) and its internal forces, refactorizing on drift."""
        u, ev = self._solve()
        return u, ev.forces

    def _solve(self):
        """(u1, its Evaluation), refactorizing on drift."""
        if self.refactor_every and self.since_refactor >= self.refactor_every:
            self.refactor()
        u, ev, res = self._solve_once()
        if res > max(self.residual_tol, 2.0 * self.residual_floor):
            log.info("residual %.3g above tolerance: refactorizing", res)
            self.refactor()
            u, ev, res = self._solve_once()
            if res > RESIDUAL_LIMIT:
                self.max_residual = max(self.max_residual, res)
                raise IllConditioned(f"residual {res:.3g} after a fresh factorization at event "
                                     f"{self.events + 1} (limit {RESIDUAL_LIMIT:g})")
            if res > self.residual_tol:
                log.warning("residual %.3g after a fresh factorization exceeds the tolerance %.3g: "
                            "taken as the floor of this system", res, self.residual_tol)
                self.residual_floor = res
        self.max_residual = max(self.max_residual, res)
        return u, ev

    def _solve_once(self):
        t = perf_counter()
        u = self.dofmap.pattern.copy()           # the imposed unit values; the solve fills the rest
        if self._tracked_factor().solution_into(u, self._free32):
            raise NumericalError(f"non-finite displacement at event {self.events + 1}")
        self.timers["solve"] += perf_counter() - t
        u = u.reshape(-1, self.dofmap.nd)
        t = perf_counter()
        ev = self.kernels.evaluate(u, self.beam_state, self.inverse_p, TIE_TOL)
        self._add_contact_forces(ev)
        if self.bond is not None:
            self._add_bond_forces(ev, u)
        self.timers["kernels"] += perf_counter() - t
        return u, ev, self._residual(ev.forces, u)

    def _residual(self, forces: np.ndarray, u: np.ndarray) -> float:
        """|f_free + pin forces| / |rhs|: the drift monitor's residual of the unit solution u
        (N, nd)."""
        norm = _norm(self.rhs) or 1.0
        f = forces.ravel()
        if self._has_pin_forces():
            u_free = u.ravel()[self.dofmap.free]
            return _norm(f[self.dofmap.free] + self._pin_forces(u_free)) / norm
        return float(np.sqrt(np.einsum("i,i,i", f, f, self._free_mask))) / norm

    def _add_contact_forces(self, ev) -> None:
        """Add the forces of closed cracks to ev.forces (none here: contact.ContactPredictor)."""

    def _add_bond_forces(self, ev, u: np.ndarray) -> None:
        """Add the bond links' forces (zero-length springs, tdem.bond; the kernels give them none)
        to ev.forces."""
        f = self.bond.forces(u, self._bond_nodes, self.bond_k)
        np.add.at(ev.forces, self._bond_nodes[:, 1], -f)        # K u: minus the link's pull
        np.add.at(ev.forces, self._bond_nodes[:, 0], f)

    def _tracked_factor(self) -> Factor:
        """The factor, tracking the state's rhs array (again, if that array was replaced)."""
        if not self.factor.tracks(self.rhs):
            self.factor.track(self.rhs)
        return self.factor

    def _has_pin_forces(self) -> bool:
        """Whether _pin_forces can be nonzero (pins of fragments)."""
        return bool(self.pins)

    def _pin_forces(self, u_free: np.ndarray) -> np.ndarray:
        out = np.zeros_like(u_free)
        if not self.pins:
            return out
        for rows, c in self._pin_terms():
            out[rows] += c @ (c.T @ u_free[rows])
        return out

    def step(self) -> Event:
        """Solve, find the critical beam(s), record, remove them (or take the secant step of a
        yielding steel beam). Returns the recorded Event."""
        u, evaluation = self._solve()
        f, lam = evaluation.forces, evaluation.lam
        val, idx = evaluation.minimum
        y_val, y_idx = self._yield_candidate(evaluation.eps)
        s_val, s_idx = self._bond_candidate(evaluation.eps)
        if idx < 0 and y_idx < 0 and s_idx < 0:
            raise StopIteration("no breakable beam left")
        self.events += 1
        self.since_refactor += 1
        fixed = self.dofmap.fixed
        force1 = float(np.sum(f.ravel()[fixed] * self.dofmap.pattern[fixed])) / self.pattern_scale
        if s_idx >= 0 and (idx < 0 or _first(s_val, s_idx, val, idx)) and \
                (y_idx < 0 or _first(s_val, s_idx, y_val, y_idx)):
            ev = Event(self.events, s_val, s_val * self.pattern_scale, s_val * force1, s_idx,
                       np.zeros(0, dtype=np.int64), u, slipped=True, eps=evaluation.eps,
                       dth=evaluation.dth)
            self.bond_step(s_idx)
            return ev
        if y_idx >= 0 and (idx < 0 or _first(y_val, y_idx, val, idx)):
            ev = Event(self.events, y_val, y_val * self.pattern_scale, y_val * force1, y_idx,
                       np.zeros(0, dtype=np.int64), u, yielded=True, eps=evaluation.eps,
                       dth=evaluation.dth)
            self.yield_step(y_idx)
            return ev
        if self.softening and self.tooth[idx] < self.model.teeth:
            self.soften_step(idx)
            return Event(self.events, val, val * self.pattern_scale, val * force1, idx,
                         np.zeros(0, dtype=np.int64), u, softened=True, eps=evaluation.eps,
                         dth=evaluation.dth)
        beams = self._batch(lam, val, idx)
        ev = Event(self.events, val, val * self.pattern_scale, val * force1, idx, beams, u,
                   eps=evaluation.eps, dth=evaluation.dth)
        for e in beams:
            if self.remove(int(e)):
                ev.disconnected, ev.cut = True, self.cut
                ev.beams = beams[: int(np.flatnonzero(beams == e)[0]) + 1]
                break
        return ev

    def _yield_candidate(self, eps1: np.ndarray) -> tuple[float, int]:
        """(lambda, beam) of the next secant step of a yielding steel beam: |eps| reaching the
        switch strain of its stage (tension or compression); (inf, -1) when none can."""
        if not len(self.yielding):
            return np.inf, -1
        b = self.yielding
        eps = np.abs(eps1[b])
        target = yield_switch_strain(self.yield_stage[b], self.model.yield_strain[b])
        lam = np.divide(target, eps, out=np.full(len(b), np.inf), where=eps > 0)
        k = int(np.argmin(lam))
        if not np.isfinite(lam[k]):
            return np.inf, -1
        ties = np.flatnonzero(lam <= lam[k] * (1.0 + TIE_TOL))
        return float(lam[k]), int(b[ties].min())

    def _bond_candidate(self, eps1: np.ndarray) -> tuple[float, int]:
        """(lambda, beam) of the next secant step of a bond link: its slip |eps l| (the kernels'
        strain of a bond link is its slip over the bar length it carries) reaching the slip of
        its stage's breakpoint; (inf, -1) when none can."""
        if self.bond is None:
            return np.inf, -1
        b = self.bond
        slip = np.abs(eps1[b.beams]) * b.length
        lam = np.divide(b.target(self.bond_stage), slip, out=np.full(b.count, np.inf), where=slip > 0)
        k = int(np.argmin(lam))
        if not np.isfinite(lam[k]):
            return np.inf, -1
        ties = np.flatnonzero(lam <= lam[k] * (1.0 + TIE_TOL))
        return float(lam[k]), int(b.beams[ties].min())

    def bond_step(self, e: int, numeric: bool = True) -> None:
        """Bond link (beam) e takes its next secant: axial stiffness from stage k's to stage
        k + 1's, a rank-1 downdate dk a a^T, a = (-t, +t) on the translations (``numeric``
        False: the state only, for a replay before a refactorization)."""
        link = int(self._bond_link[e])
        self.bond_stage[link] += 1
        new = self.bond.axial_of(link, int(self.bond_stage[link]))
        d_k = self.bond_k[link] - new
        self.bond_k[link] = new
        self.ops.append((OP_BOND, e))
        nd, dim = self.dofmap.nd, self.model.dim
        a = np.zeros(2 * nd)
        t = self.bond.tangent[link]
        a[:dim], a[nd:nd + dim] = -t, t
        a *= np.sqrt(d_k)
        self._downdate_vector(e, a, numeric)

    def _downdate_vector(self, e: int, a: np.ndarray, numeric: bool = True) -> None:
        """K <- K - a a^T on beam e's end dofs (a: (2 nd,)), the rhs changed where they are imposed."""
        dofs = beam_dofs(self.model, np.array([e]))[0]
        loc = self.free_index[dofs]
        free, fixed = loc >= 0, loc < 0
        delta = a[free] * (a[fixed] @ self.dofmap.pattern[dofs[fixed]]) if np.any(fixed) else None
        self._apply_downdate(loc[free], a[free][:, None], delta, numeric)

    def yield_step(self, e: int, numeric: bool = True) -> None:
        """Steel beam e takes its next secant: EA from s_k to s_(k+1) times its elastic EA, a
        rank-1 downdate of the axial part (EA/l) a a^T, a = (-n, +n) on the translations
        (``numeric`` False: the state only, for a replay before a refactorization)."""
        m, k = self.model, int(self.yield_stage[e])
        ratios = secant_ratio(np.array([k, k + 1]), m.yield_strain[e], m.hardening[e])
        d_ea = m.ea[e] * (ratios[0] - ratios[1])
        self.yield_stage[e] = k + 1
        self.kernels.ea[e] = m.ea[e] * ratios[1]
        self.ops.append((OP_YIELD, e))
        self._downdate_axial(e, d_ea, numeric)

    def soften_step(self, e: int, numeric: bool = True) -> None:
        """Concrete beam e takes its next saw-tooth: half its stiffness goes (a partial rank-3/6
        downdate of the element matrix) and its thresholds follow the softening line
        (beams.tooth_strain); ``numeric`` False: the state only, for a replay."""
        m, i = self.model, int(self.tooth[e])
        self._downdate(e, numeric, 2.0 ** -(i + 1))
        self.tooth[e] = i + 1
        k, drop = self.kernels, 2.0 ** -(i + 1)
        k.ea[e], k.ei[e], k.gj[e] = m.ea[e] * drop, m.ei[e] * drop, m.gj[e] * drop
        ratio = 1.0 / float(tooth_strain(np.array([i + 1]), np.array([m.soften[e]]))[0])
        k.inv_eps[e], k.inv_theta[e] = m.inv_eps_cr[e] * ratio, m.inv_theta_cr[e] * ratio
        self.ops.append((OP_SOFTEN, e))

    def _downdate_axial(self, e: int, d_ea: float, numeric: bool = True) -> None:
        dofs = beam_dofs(self.model, np.array([e]))[0]
        nd, dim = self.dofmap.nd, self.model.dim
        a = np.zeros(2 * nd)
        n = self.model.lattice.beam_normal[e]
        a[:dim], a[nd:nd + dim] = -n, n
        a *= np.sqrt(d_ea / self.model.lattice.beam_length[e])
        loc = self.free_index[dofs]
        free, fixed = loc >= 0, loc < 0
        delta = a[free] * (a[fixed] @ self.dofmap.pattern[dofs[fixed]]) if np.any(fixed) else None
        self._apply_downdate(loc[free], a[free][:, None], delta, numeric)

    def _apply_downdate(self, rows: np.ndarray, c: np.ndarray, delta: np.ndarray | None,
                        numeric: bool) -> None:
        """K <- K - C C^T on the free rows, the rhs changed by ``delta`` (a break or a secant
        step touching an imposed dof) in the same CHOLMOD pass; ``numeric`` False: the rhs only
        (a replay before its last refactorization)."""
        if not numeric:
            if delta is not None:
                self.rhs[rows] += delta
            return
        t = perf_counter()
        self._tracked_factor().downdate(rows, c, delta)
        self.timers["downdate"] += perf_counter() - t

    def _batch(self, lam: np.ndarray, val: float, idx: int) -> np.ndarray:
        if self.batch_tolerance <= 0:
            return np.array([idx])
        cand = np.flatnonzero(lam <= val * (1.0 + self.batch_tolerance))
        order = np.lexsort((cand, lam[cand]))
        return cand[order]

    def remove(self, e: int) -> bool:
        """Break beam e. Returns True when no part of the lattice is left that is loaded and
        supported (the specimen is broken through, or its supports were cut off); the factor is
        left untouched then, and ``cut`` is the smaller part of the split.

        A removal that splits a component pins each new part that its constraints do not hold
        against every rigid motion (_pin: isostatic springs that carry no force).
        """
        i, j = (int(x) for x in self.model.lattice.beam_nodes[e])
        self.beam_state[e] = BROKEN
        t = perf_counter()
        side = self._side(i, j)
        self.timers["connectivity"] += perf_counter() - t
        if side is not None:
            old = self.labels[i]
            rest = np.flatnonzero(self.labels == old)
            rest = rest[~np.isin(rest, side)]
            free = [self._free_modes(part) for part in (side, rest)]
            live = [self._carries_load(part) for part in (side, rest)]
            if not any(live) and self.live == {old}:
                self.beam_state[e] = 0
                self.cut = side
                return True
            new = self.labels.max() + 1
            self.labels[side] = new
            self.live.discard(old)
            self.live.update(lab for lab, ok in zip((new, old), live) if ok)
            for part, f in zip((side, rest), free):
                if f:
                    self._pin(part)
        self._downdate(e)
        self.ops.append((OP_BREAK, e))
        return False

    def beam_term(self, e: int, numeric: bool = True, share: float | None = None) -> tuple:
        """(rows, C, delta) of taking ``share`` of beam e's element matrix out of K (all it has
        left by default: saw-tooth stages halve it): its free rows, C with C C^T = share K_e on
        them (None when not ``numeric``), and the change of the rhs on those rows (None when no
        end dof of the beam is imposed)."""
        loc = self._beam_loc[e]
        ke = self.ke[e] * (share if share is not None else self._left(e))
        c = low_rank_factor(ke) if numeric else None
        if loc.min() >= 0:                                  # no end dof imposed
            return loc, c, None
        free, fixed = loc >= 0, loc < 0
        dofs = beam_dofs(self.model, np.array([e]))[0]
        delta = ke[np.ix_(free, fixed)] @ self.dofmap.pattern[dofs[fixed]]
        return loc[free], (c[free] if numeric else None), delta

    def _downdate(self, e: int, numeric: bool = True, share: float | None = None) -> None:
        self._apply_downdate(*self.beam_term(e, numeric, share), numeric)

    def _left(self, e: int) -> float:
        """The share of its element matrix beam e still has (saw-tooth stages halve it)."""
        return 2.0 ** -int(self.tooth[e]) if self.softening else 1.0

    def _pin(self, parts: np.ndarray) -> None:
        """Hold a part's free rigid motions by an isostatic set of springs (_register_pin)."""
        self.factor.update(*self._register_pin(parts))
        self.ops.append((OP_PIN, len(self.pins) - 1))
        log.info("part of %d particles left with a free rigid motion: pinned", len(parts))

    def _register_pin(self, parts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Record a pin and return its springs (rows, C). A part that is not both loaded and
        supported is a fragment: it carries no load, its beams are set aside (never critical)
        and its particles are marked pinned."""
        rows = self._pin_rows(parts)
        self.pins.append(parts)
        self.pin_rows.append(rows)
        self.pin_dof[rows] = True
        if not self._carries_load(parts):
            lat = self.model.lattice
            self.pinned[parts] = True
            members = np.zeros(lat.particle_count, dtype=bool)
            members[parts] = True
            inner = members[lat.beam_nodes[:, 0]] & members[lat.beam_nodes[:, 1]]
            self.beam_state[inner & (self.beam_state == BeamState.INTACT)] = FRAGMENT
        return rows, self._springs(len(rows))

    def _pin_rows(self, parts: np.ndarray) -> np.ndarray:
        """f free dofs of the part whose springs hold exactly its f free rigid motions (held by
        neither a constraint nor an earlier spring): an isostatic set, the rows of the free modes
        picked by a QR with column pivoting. Imposed displacements do no work on a free rigid
        motion, so such springs carry no force: a loaded part keeps carrying its load, a
        load-free fragment stays at rest."""
        nd = self.dofmap.nd
        dofs = (parts[:, None] * nd + np.arange(nd)).ravel()
        loc = self.free_index[dofs]
        basis = free_mode_basis(self.model.lattice.points[parts], self.model.dim,
                                self._held(parts))[loc >= 0]
        _, _, piv = scipy.linalg.qr(basis.T, mode="economic", pivoting=True)
        return np.sort(loc[loc >= 0][piv[: basis.shape[1]]])

    def _springs(self, count: int) -> np.ndarray:
        return np.eye(count) * np.sqrt(self.pin_stiffness)

    def _pin_terms(self):
        return [(rows, self._springs(len(rows))) for rows in self.pin_rows]

    def current_k_ff(self) -> sp.csc_matrix:
        """K_ff of the current state (intact and fragment beams plus the pins), assembled fresh."""
        k = self.kernels
        model = self.model if not (len(self.yielding) or self.softening) else \
            replace(self.model, ea=k.ea, ei=k.ei, gj=k.gj)
        if self.bond is not None:
            model = replace(model, bond=self.bond.with_axial(self.bond_k))
        k = assemble(model, self.beam_state != BROKEN)
        k_ff = k[self.dofmap.free][:, self.dofmap.free]
        n = k_ff.shape[0]
        for rows, c in self._pin_terms():
            r = np.repeat(rows, len(rows))
            col = np.tile(rows, len(rows))
            k_ff = k_ff + sp.csc_matrix(((c @ c.T).ravel(), (r, col)), shape=(n, n))
        return sp.csc_matrix(k_ff)

    def refactor(self) -> None:
        t = perf_counter()
        self.factor.refactor(self.current_k_ff())
        self.timers["refactor"] += perf_counter() - t
        self.refactorizations += 1
        self.since_refactor = 0
        self.ops.append((OP_REFACTOR, self.events))

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self) -> dict[str, np.ndarray]:
        """The event state as arrays for checkpoint.npz (EventState.checkpoint)."""
        return self.state.checkpoint()

    def restore(self, ck: dict) -> None:
        """Back to a checkpointed state, bitwise: the factor replayed from the op log, then every
        array and counter of the state. ``ck`` holds the entries of checkpoint() and ``stats``
        (max_residual and residual_floor first)."""
        pins = [ck["pin_parts"][a:b] for a, b in zip(ck["pin_ptr"][:-1], ck["pin_ptr"][1:])]
        self.replay(ck["ops"].tolist(), pins)
        st = self.state
        st.beam_state[:] = ck["beam_state"]
        st.labels[:] = ck["labels"]
        st.live = {int(x) for x in ck["live"]}
        same = np.array_equal(st.rhs, ck["rhs"])
        st.rhs[:] = ck["rhs"]
        if not same:             # the replayed rhs is not the checkpoint's: forward-solve that one
            log.warning("replayed right-hand side differs from the checkpoint's: forward-solved again")
            self.factor.track(st.rhs)
        st.events = int(ck["events"])
        st.max_residual, st.residual_floor = (float(x) for x in ck["stats"][:2])
        st.refactorizations, st.since_refactor = (int(x) for x in ck["counts"])

    def replay(self, ops: list, pins: list[np.ndarray]) -> None:
        """Rebuild the factor of a checkpointed state bitwise: the same refactorization, then the
        same up/downdates in the same order as the interrupted run (before the last
        refactorization only the state and the rhs)."""
        last = max((k for k, (kind, _) in enumerate(ops) if kind == OP_REFACTOR), default=-1)
        k = 0
        while k < len(ops):
            k = self._replay_op(ops, k, k > last, k == last, pins)
        self.ops = [tuple(o) for o in ops]

    def _replay_op(self, ops: list, k: int, numeric: bool, refactor: bool, pins: list) -> int:
        """Replay op k of the log; returns the index of the next op."""
        kind, arg = ops[k]
        if kind == OP_BREAK:
            self.beam_state[arg] = BROKEN
            self._downdate(arg, numeric)
        elif kind == OP_PIN:
            nxt = next(a for kk, a in ops[k:] if kk == OP_BREAK)
            self.beam_state[nxt] = BROKEN
            term = self._register_pin(pins[arg])
            if numeric:
                self.factor.update(*term)
        elif kind == OP_YIELD:
            self.yield_step(arg, numeric)
        elif kind == OP_SOFTEN:
            self.soften_step(arg, numeric)
        elif kind == OP_BOND:
            self.bond_step(arg, numeric)
        elif refactor:
            self.factor.refactor(self.current_k_ff())
        return k + 1

def _forward(name: str) -> property:
    return property(lambda self: getattr(self.state, name),
                    lambda self, value: setattr(self.state, name, value))


for _name in STATE_FIELDS:
    setattr(Predictor, _name, _forward(_name))
