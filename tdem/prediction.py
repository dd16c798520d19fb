"""The elastic-prediction event loop: one beam (or one batch) broken per solve, fragments pinned,
drift monitored, every step logged so that a checkpoint can be replayed bitwise."""
from __future__ import annotations

import logging
import math
from collections import defaultdict
from dataclasses import dataclass, field, fields, is_dataclass, replace
from time import perf_counter

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .assembly import DofMap, assemble, beam_dofs, element_stack, free_mode_basis, free_rigid_modes, \
    rigid_modes
from . import laws
from .errors import NumericalError, TdemError
from .kernels import P_EA, P_EI, P_GJ, P_INV_EPS, P_INV_THETA, BeamKernels
from .laws import OP_BREAK, OP_PIN, OP_REFACTOR  # noqa: F401 - OP_BREAK: the tools' name for it
from .laws.base import TIE_TOL
from .model import BeamState, Model
from .scene import SOLVER_DEFAULTS
from .solver import Factor, NotPositiveDefinite, low_rank_factor

log = logging.getLogger(__name__)

try:                       # np.einsum's own call (its default, optimize=False), without its wrapper
    from numpy._core.multiarray import c_einsum
except ImportError:        # pragma: no cover - another numpy layout
    c_einsum = np.einsum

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


def _overrides(law, hook: str) -> bool:
    """Whether a law does something of its own in ``hook`` (not the base class's method)."""
    return getattr(type(law), hook) is not getattr(laws.Law, hook) or hook in vars(law)


_NO_BEAMS = np.zeros(0, dtype=np.int64)     # an event that breaks no beam (read-only)
_NO_BEAMS.flags.writeable = False
_BROKEN = int(BROKEN)                       # plain ints: numpy takes them without the enum's lookups


def residual_weights(model: Model, nd: int) -> np.ndarray:
    """(N nd,) squared weights of the drift monitor's norm: 1 on translations, 1 / L^2 on
    rotations, L the mean beam length (a moment over L is a force)."""
    lengths = model.lattice.beam_length
    scale = float(np.mean(lengths)) if len(lengths) else 1.0
    per = np.ones(nd)
    per[model.dim:] = 1.0 / (scale * scale)
    return np.tile(per, model.lattice.particle_count)


class EventState:
    """Everything an event changes, in one object passed explicitly: beam states (B,), pinned
    particles and component labels (N,), the free right-hand side (F,), the live components,
    the pinned fragments, the current sections and thresholds of every beam (``props``, the
    event kernel's packed (B, dim + 6) array: what secant and saw-tooth steps change), the op
    log that replays the factor, counters, timers, and the arrays each law adds (``add``: read
    as attributes, e.g. ``state.yield_stage``)."""

    def __init__(self, beam_state, pinned, labels, rhs, live, pin_dof, props, dim):
        self.beam_state: np.ndarray = beam_state     # (B,) int32 BeamState
        self.pinned: np.ndarray = pinned             # (N,) bool: inside a pinned fragment
        self.labels: np.ndarray = labels             # (N,) connected-component label
        self.rhs: np.ndarray = rhs                   # (F,) free right-hand side of the unit pattern
        self.live: set = live                        # labels of loaded, supported, held components
        self.pin_dof: np.ndarray = pin_dof           # (F,) bool: free dofs holding a pin's spring
        self.props: np.ndarray = props               # (B, dim + 6) the kernels' per-beam array
        self.dim = dim
        self.pins: list = []                         # particle sets whose rigid modes are pinned
        self.pin_rows: list = []                     # the free dofs of each pin's springs
        self.ops: list = []                          # (op code, argument): the replay log
        self.events = 0
        self.max_residual = 0.0
        self.residual_floor = 0.0
        self.refactorizations = 0
        self.since_refactor = 0
        self.timers = defaultdict(float)             # seconds per phase
        self.law_arrays: dict[str, np.ndarray] = {}

    def add(self, name: str, array: np.ndarray) -> None:
        """A law's state array, readable as ``state.<name>``."""
        if name in self.law_arrays or name in self.__dict__:
            raise ValueError(f"event state already has {name!r}")
        self.law_arrays[name] = array

    def __getattr__(self, name: str):
        arrays = self.__dict__.get("law_arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(name)

    def _column(k):
        def get(self):
            return self.props[:, self.dim + k]

        def put(self, values):
            self.props[:, self.dim + k] = values
        return property(get, put)

    # the current sections and thresholds: views of ``props`` (writing into them is what the
    # kernels see and what a refactorization assembles)
    ea, ei, gj = _column(P_EA), _column(P_EI), _column(P_GJ)
    inv_eps, inv_theta = _column(P_INV_EPS), _column(P_INV_THETA)
    del _column

    def checkpoint(self) -> dict[str, np.ndarray]:
        """The state as plain arrays (the checkpoint.npz entries of docs/user-guide.md); law
        arrays and sections are rebuilt by replaying ``ops``."""
        return {"events": self.events, "beam_state": self.beam_state,
                "labels": self.labels.astype(np.int32),
                "rhs": self.rhs, "ops": np.array(self.ops, dtype=np.int64).reshape(-1, 2),
                "live": np.array(sorted(self.live), dtype=np.int64),
                "pin_ptr": np.concatenate([[0], np.cumsum([len(p) for p in self.pins])]).astype(np.int64),
                "pin_parts": np.concatenate(self.pins).astype(np.int64) if self.pins else
                np.zeros(0, dtype=np.int64),
                "counts": np.array([self.refactorizations, self.since_refactor], dtype=np.int64)}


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
    kind: str = ""               # the name of the law whose event it is (tdem.laws)
    disconnected: bool = False
    cut: np.ndarray | None = field(default=None, repr=False)   # the smaller part of that last split
    eps: np.ndarray | None = field(default=None, repr=False)   # (B,) per unit load factor
    dth: np.ndarray | None = field(default=None, repr=False)   # (B,) per unit load factor
    lam: np.ndarray | None = field(default=None, repr=False)   # (B,) critical factors of the criterion


KNOBS = dict(SOLVER_DEFAULTS)   # the scene's defaults (tdem.scene.SOLVER_DEFAULTS)


def settings(analysis=None, **knobs) -> dict:
    """The loop's settings, which the laws read too: every field of the analysis table (KNOBS'
    defaults without one), then ``knobs`` over them."""
    kn = dict(KNOBS)
    if analysis is not None:
        names = [f.name for f in fields(analysis)] if is_dataclass(analysis) else list(KNOBS)
        kn.update((k, getattr(analysis, k)) for k in names if hasattr(analysis, k))
    kn.update(knobs)
    return kn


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
    """The event loop over a frozen Model and DofMap. Everything it changes is ``self.state``
    (an EventState); every material law is a module of tdem.laws, asked for its next event.

    Parameters
    ----------
    analysis : the scene's Analysis (criterion "exact" or "inverse-P"; residual_tol:
        refactorize when ||K u - f|| / ||f|| exceeds it; refactor_every: also every N events,
        0 never; batch_tolerance: break every beam with lambda <= lambda_min (1 + delta) in one
        event; and the laws' own keys). None: the defaults of KNOBS.
    file : the scene file, named by the errors.
    knobs : any of KNOBS (or a law's key, e.g. ``contact``), overriding the analysis.
    """

    def __init__(self, model: Model, dofmap: DofMap, analysis=None, file: str = "scene", **knobs):
        self.settings = kn = settings(analysis, **knobs)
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
        self._beam_free = (self._beam_loc >= 0).all(axis=1).tolist()   # no end dof imposed
        self._beam_ends = model.lattice.beam_nodes.tolist()          # (i, j) of each beam
        self._ea_column = model.dim + P_EA                           # the props column of EA
        self._axial: dict[int, np.ndarray] = {}      # downdate_axial's unit vectors, by beam
        self._incidences: list | None = None          # side's, made at its first call
        self._free32 = dofmap.free.astype(np.int32)         # where the solve writes into u
        # the drift monitor's weights (squared) on f = K u: 1 on the free translations, 1 / L^2 on
        # the free rotations (L the mean beam length: moments over L are forces, so the residual
        # has one unit and does not change with the specimen's size), 0 on the imposed dofs
        self._free_mask = np.zeros(dofmap.pattern.size)
        self._free_mask[dofmap.free] = residual_weights(model, dofmap.nd)[dofmap.free]
        self._rhs_weights = self._free_mask[dofmap.free].copy()      # the same on the rhs (F,)
        k_free = assemble(model, ke=self.ke)[dofmap.free]     # the free rows, taken once
        self._k_fc = k_free[:, dofmap.fixed]
        k_ff = k_free[:, dofmap.free]
        del k_free
        diag = k_ff.diagonal()
        self.pin_stiffness = float(np.median(diag)) if len(diag) else 1.0
        self.state = self._initial_state()
        self.factor = Factor(self._first_k_ff(k_ff), rhs=self.state.rhs)   # tracked: the fused forward solve
        self.pattern_scale = float(np.abs(dofmap.pattern).max()) or 1.0
        self._pattern_fixed = dofmap.pattern[dofmap.fixed]   # the imposed values, for the force
        self._rhs_norm = (None, -1, 0.0)    # (factor, its rhs_version, |rhs|) of the last residual
        self.cut: np.ndarray | None = None        # the smaller part of a split that stopped the run
        self.cached = None          # (u, Evaluation) a law settled for the next event, or None
        self.last_eval = None       # the Evaluation of the latest solve
        self.fragments = self       # what breaks a beam and holds cut-off parts (a law may take it)
        self.laws = [cls(self) for cls in laws.wanted_laws(model, kn)]
        self._ops = {code: law for law in self.laws for code in law.ops}
        # the laws that have something to do in each hook of an event (the others inherit the
        # base class's empty one)
        self._hooked = {hook: [law for law in self.laws if _overrides(law, hook)]
                        for hook in ("add_forces", "revise", "after_step")}

    def _first_k_ff(self, k_ff: sp.spmatrix) -> sp.spmatrix:
        """The matrix of the first factorization: K_ff (a subclass adds its springs)."""
        return k_ff

    def _initial_state(self) -> EventState:
        lat, dm = self.model.lattice, self.dofmap
        labels = self._initial_components()
        live = {int(c) for c in np.unique(labels[dm.load_particles])
                if self._carries_load(np.flatnonzero(labels == c))}
        return EventState(np.zeros(lat.beam_count, dtype=np.int32),
                          np.zeros(lat.particle_count, dtype=bool), labels,
                          -(self._k_fc @ dm.pattern[dm.fixed]), live,
                          np.zeros(len(dm.free), dtype=bool), self.kernels.props.copy(), self.model.dim)

    def law(self, name: str):
        """The scene's law of that name, or None."""
        return next((law for law in self.laws if law.name == name), None)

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
                why = (f": the lattice falls into {count} pieces (a part of the solid thinner "
                       "than a cell, which more cells resolve, or a separate solid)"
                       if count > 1 else "")
                raise TdemError(self.file, "support", "a part of the lattice is not held against "
                                f"rigid motion by the supports and loads{why}",
                                f"{len(parts)} particles")
        return labels

    def _free_modes(self, parts: np.ndarray, held: np.ndarray | None = None) -> int:
        held = self.fragments.held(parts) if held is None else held
        return free_rigid_modes(self.model.lattice.points[parts], self.model.dim, held)

    def _constrained(self, parts: np.ndarray) -> np.ndarray:
        """(len(parts) nd,) bool: dofs held by a support or a load."""
        nd = self.dofmap.nd
        return self.dofmap.constrained[(parts[:, None] * nd + np.arange(nd)).ravel()]

    def held(self, parts: np.ndarray) -> np.ndarray:
        """(len(parts) nd,) bool: dofs held by a support, a load or an earlier pin's spring."""
        nd = self.dofmap.nd
        loc = self.free_index[(parts[:, None] * nd + np.arange(nd)).ravel()]
        return self._constrained(parts) | ((loc >= 0) & self.state.pin_dof[np.maximum(loc, 0)])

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

    def side(self, a: int, b: int) -> np.ndarray | None:
        """After a removal: None if a and b are still linked, else the smaller side's particles
        (``split_side`` over the intact beams)."""
        if self._incidences is None:
            self._incidences = self._incident_pairs()
        pairs, item = self._incidences, self.state.beam_state.item

        def neighbours(p: int) -> list:
            return [q for q, e in pairs[p] if item(e) != _BROKEN]   # intact, incidence order
        near = set(neighbours(a))
        if b in near or not near.isdisjoint(neighbours(b)):
            return None                 # linked by another beam or through a common neighbour
        return split_side(a, b, neighbours)

    def _incident_pairs(self) -> list[list[tuple[int, int]]]:
        """Per particle, (the other particle, the beam) of each beam at it, in incidence order."""
        k = self.kernels
        pairs = list(zip(k.other.tolist(), k.incident.tolist()))
        ptr = k.ptr_list
        return [pairs[lo:hi] for lo, hi in zip(ptr[:-1], ptr[1:])]

    # ------------------------------------------------------------------ one event
    def solve(self) -> tuple[np.ndarray, np.ndarray]:
        """Unit solution u1 (N, nd) and its internal forces, refactorizing on drift."""
        u, ev = self.solve_drift()
        return u, ev.forces

    def solve_drift(self):
        """(u1, its Evaluation): a law's settled solution if it left one, else a solve,
        refactorizing on drift."""
        if self.cached is not None:
            (u, ev), self.cached = self.cached, None
        else:
            u, ev = self.fresh_solve()
        self.last_eval = ev
        return u, ev

    def fresh_solve(self):
        """(u1, its Evaluation) of the factor, refactorizing on drift."""
        st = self.state
        if self.refactor_every and st.since_refactor >= self.refactor_every:
            self.refactor()
        u, ev, res = self._solve_once()
        if res > max(self.residual_tol, 2.0 * st.residual_floor):
            log.info("residual %.3g above tolerance: refactorizing", res)
            self.refactor()
            u, ev, res = self._solve_once()
            if res > RESIDUAL_LIMIT:
                st.max_residual = max(st.max_residual, res)
                raise IllConditioned(f"residual {res:.3g} after a fresh factorization at event "
                                     f"{st.events + 1} (limit {RESIDUAL_LIMIT:g})")
            if res > self.residual_tol:
                log.warning("residual %.3g after a fresh factorization exceeds the tolerance %.3g: "
                            "taken as the floor of this system", res, self.residual_tol)
                st.residual_floor = res
        st.max_residual = max(st.max_residual, res)
        return u, ev

    def _solve_once(self):
        st = self.state
        timers = st.timers
        t = perf_counter()
        u = self.dofmap.pattern.copy()           # the imposed unit values; the solve fills the rest
        if self.tracked_factor().solution_into(u, self._free32):
            raise NumericalError(f"non-finite displacement at event {st.events + 1}")
        t1 = perf_counter()
        timers["solve"] += t1 - t
        u = u.reshape(-1, self.dofmap.nd)
        ev = self.evaluate(u)
        timers["kernels"] += perf_counter() - t1
        return u, ev, self.residual(ev.forces, u)

    def evaluate(self, u: np.ndarray):
        """The kernels' Evaluation of a unit solution u (N, nd) on the current state, with the
        laws' own forces added."""
        ev = self.kernels.evaluate(u, self.state.beam_state, self.inverse_p, TIE_TOL, self.state.props)
        self.evaluated_u = u                # what a law's add_forces may read (tdem.laws.bond)
        hooked = self._hooked
        for law in hooked["add_forces"]:
            law.add_forces(self, ev)
        for law in hooked["revise"]:
            ev = law.revise(self, u, ev)
        return ev

    def residual(self, forces: np.ndarray, u: np.ndarray) -> float:
        """|f_free + pin forces| / |rhs|: the drift monitor's residual of the unit solution u
        (N, nd)."""
        factor, version, norm = self._rhs_norm
        if factor is not self.factor or version != self.factor.rhs_version or \
                not self.factor.tracks(self.state.rhs):
            norm = self.free_norm(self.state.rhs) or 1.0     # the rhs changed since the last one
            if self.factor.tracks(self.state.rhs):
                self._rhs_norm = (self.factor, self.factor.rhs_version, norm)
        f = forces.ravel()
        if self.fragments.has_pin_forces():
            u_free = u.ravel()[self.dofmap.free]
            return self.free_norm(f[self.dofmap.free] + self.fragments.pin_forces(u_free)) / norm
        return math.sqrt(c_einsum("i,i,i", f, f, self._free_mask)) / norm

    def free_norm(self, x: np.ndarray) -> float:
        """The drift monitor's norm of a vector on the free dofs (F,): moments over the mean beam
        length (residual_weights); without BLAS (a threaded ddot contends with Taichi's threads
        on the hot path) and without a temporary array."""
        return math.sqrt(c_einsum("i,i,i", x, x, self._rhs_weights))

    def tracked_factor(self) -> Factor:
        """The factor, tracking the state's rhs array (again, if that array was replaced), with
        a batch's breaks so far downdated."""
        if self._deferred:
            self._flush(go_on=True)
        if not self.factor.tracks(self.state.rhs):
            self.factor.track(self.state.rhs)
        return self.factor

    def has_pin_forces(self) -> bool:
        """Whether pin_forces can be nonzero (pins of fragments)."""
        return bool(self.state.pins)

    def pin_forces(self, u_free: np.ndarray) -> np.ndarray:
        out = np.zeros_like(u_free)
        if not self.state.pins:
            return out
        for rows, c in self.pin_terms():
            out[rows] += c @ (c.T @ u_free[rows])
        return out

    def step(self) -> Event:
        """Solve, ask every law for its next event, take the first (the smaller load factor,
        ties to the smaller item, then to the earlier law), record it and let its law take
        its step. Returns the recorded Event."""
        u, evaluation = self.solve_drift()
        best, val, idx = None, np.inf, -1
        for law in self.laws:
            c_val, c_idx = law.candidate(self, evaluation)
            if c_idx >= 0 and (idx < 0 or _first(c_val, c_idx, val, idx)):
                best, val, idx = law, c_val, c_idx
        if best is None:
            raise StopIteration("no breakable beam left")
        st = self.state
        st.events += 1
        st.since_refactor += 1
        # (np.add.reduce: what ndarray.sum calls, without its Python wrapper)
        force1 = float(np.add.reduce(evaluation.forces.ravel()[self.dofmap.fixed] *
                                     self._pattern_fixed)) / self.pattern_scale
        ev = Event(st.events, val, val * self.pattern_scale, val * force1, idx, _NO_BEAMS, u,
                   kind=best.name, eps=evaluation.eps, dth=evaluation.dth, lam=evaluation.lam)
        try:
            best.take(self, idx, ev)
        except NotPositiveDefinite:         # K after the step, factorized afresh, is not either
            st.events -= 1
            st.since_refactor -= 1
            raise IllConditioned(
                f"the stiffness matrix after event {st.events + 1} is not positive definite, "
                "downdated or factorized afresh: a part of the lattice is held only by beams many "
                "decades weaker than the rest (sliver facets, as in a lattice with randomness "
                "near 0); no event counted") from None
        for law in self._hooked["after_step"]:
            law.after_step(self, ev)
        return ev

    def batch(self, lam: np.ndarray, val: float, idx: int) -> np.ndarray:
        """The beams one break event removes: the critical one, or with batch_tolerance every
        beam within it of the minimum, by load factor then index."""
        if self.batch_tolerance <= 0:
            return np.array([idx])
        cand = np.flatnonzero(lam <= val * (1.0 + self.batch_tolerance))
        order = np.lexsort((cand, lam[cand]))
        return cand[order]

    def break_beams(self, beams: np.ndarray, event) -> None:
        """Break the event's beams in order; a break after which nothing loaded is supported
        ends the list there (the event is marked disconnected)."""
        event.beams = beams
        if len(beams) == 1:
            self._deferred = None
            if self.fragments.remove(int(beams[0])):
                event.disconnected, event.cut = True, self.cut
            return
        self._deferred = []                                 # a batch: its breaks in one call
        for e in beams:
            if self.fragments.remove(int(e)):
                event.disconnected, event.cut = True, self.cut
                event.beams = beams[: int(np.flatnonzero(beams == e)[0]) + 1]
                break
        self._flush()

    def downdate_axial(self, e: int, d_ea: float, numeric: bool = True) -> None:
        """K <- K - (d_ea / l) a a^T of beam e, a = (-n, +n) on its translations."""
        a = self._axial.get(e)
        if a is None:                       # the beam's (-n, +n), made at its first step
            nd, dim = self.dofmap.nd, self.model.dim
            a = self._axial[e] = np.zeros(2 * nd)
            n = self.model.lattice.beam_normal[e]
            a[:dim], a[nd:nd + dim] = -n, n
        self.downdate_along(e, a * math.sqrt(d_ea / self.model.lattice.beam_length[e]), numeric)

    def downdate_along(self, e: int, a: np.ndarray, numeric: bool = True) -> None:
        """K <- K - a a^T, a (2 nd) on the end dofs of beam e."""
        loc = self._beam_loc[e]
        if self._beam_free[e]:                              # no end dof imposed
            self.apply_downdate(loc, a[:, None], None, numeric)
            return
        dofs = beam_dofs(self.model, np.array([e]))[0]
        free, fixed = loc >= 0, loc < 0
        delta = a[free] * (a[fixed] @ self.dofmap.pattern[dofs[fixed]]) if np.any(fixed) else None
        self.apply_downdate(loc[free], a[free][:, None], delta, numeric)

    def apply_downdate(self, rows: np.ndarray, c: np.ndarray, delta: np.ndarray | None,
                       numeric: bool) -> None:
        """K <- K - C C^T on the free rows, the rhs changed by ``delta`` (a break or a secant
        step touching an imposed dof) in the same CHOLMOD pass; ``numeric`` False: the rhs only
        (a replay before its last refactorization)."""
        if not numeric:
            if delta is not None:
                self.state.rhs[rows] += delta
            return
        if self._deferred is not None:
            self._deferred.append((rows, c, delta))
            return
        t = perf_counter()
        try:
            self.tracked_factor().downdate(rows, c, delta)
        except NotPositiveDefinite:
            self._refactor_after_failed_downdate()
        self.state.timers["downdate"] += perf_counter() - t

    # the breaks of a batch, downdated at its end (or before any other change of the factor)
    # in one call, bitwise as one after another (Factor.downdate_many)
    _deferred: list | None = None

    def _flush(self, go_on: bool = False) -> None:
        terms, self._deferred = self._deferred, [] if go_on else None
        if terms:
            t = perf_counter()
            try:
                self.tracked_factor().downdate_many(terms)
            except NotPositiveDefinite:
                self._refactor_after_failed_downdate()
            self.state.timers["downdate"] += perf_counter() - t

    def _refactor_after_failed_downdate(self) -> None:
        """A downdate whose pivot went non-positive in round-off (the factor then partly
        changed; its right-hand side already holds the change): K after it, factorized afresh.
        What is left of a lattice whose beams differ in stiffness by many decades (a sliver
        facet holding a particle) is positive definite while a downdate of it is not; where K
        itself is not (a part truly cut loose that the connectivity check missed), the fresh
        factorization raises NotPositiveDefinite and the run stops. The refactorization is in
        the op log after the step's own op, so a resume replays it bitwise."""
        log.info("a downdate at event %d lost positive definiteness in round-off: refactorizing",
                 self.state.events)
        self.refactor()

    def remove(self, e: int) -> bool:
        """Break beam e. Returns True when no part of the lattice is left that is loaded and
        supported (the specimen is broken through, or its supports were cut off); the factor is
        left untouched then, and ``cut`` is the smaller part of the split.

        A removal that splits a component pins each new part that its constraints do not hold
        against every rigid motion (_pin: isostatic springs that carry no force).
        """
        st = self.state
        i, j = self._beam_ends[e]
        st.beam_state[e] = _BROKEN
        t = perf_counter()
        side = self.side(i, j)
        st.timers["connectivity"] += perf_counter() - t
        if side is not None:
            old = st.labels[i]
            rest = np.flatnonzero(st.labels == old)
            rest = rest[~np.isin(rest, side)]
            free = [self._free_modes(part) for part in (side, rest)]
            live = [self._carries_load(part) for part in (side, rest)]
            if not any(live) and st.live == {old}:
                st.beam_state[e] = 0
                self.cut = side
                return True
            new = st.labels.max() + 1
            st.labels[side] = new
            st.live.discard(old)
            st.live.update(lab for lab, ok in zip((new, old), live) if ok)
            for part, f in zip((side, rest), free):
                if f:
                    self._pin(part)
        st.ops.append((OP_BREAK, e))       # before its downdate: a refactorization it may need
        self.downdate_beam(e)              # (_refactor_after_failed_downdate) comes after it
        return False

    def beam_term(self, e: int, numeric: bool = True, share: float | None = None) -> tuple:
        """(rows, C, delta) of taking ``share`` of beam e's element matrix out of K (all it has
        left by default: saw-tooth stages halve it): its free rows, C with C C^T = share K_e on
        them (None when not ``numeric``), and the change of the rhs on those rows (None when no
        end dof of the beam is imposed)."""
        loc = self._beam_loc[e]
        share = share if share is not None else self._left(e)
        ke = self.ke[e] if share == 1.0 else self.ke[e] * share     # (times 1.0: the same bits)
        c = low_rank_factor(ke) if numeric else None
        if self._beam_free[e]:                              # no end dof imposed
            return loc, c, None
        free, fixed = loc >= 0, loc < 0
        dofs = beam_dofs(self.model, np.array([e]))[0]
        delta = ke[np.ix_(free, fixed)] @ self.dofmap.pattern[dofs[fixed]]
        return loc[free], (c[free] if numeric else None), delta

    def downdate_beam(self, e: int, numeric: bool = True, share: float | None = None) -> None:
        self.apply_downdate(*self.beam_term(e, numeric, share), numeric)

    def _left(self, e: int) -> float:
        """The share of its element matrix beam e still has (its stiffness now over its
        elastic one: saw-tooth stages halve it; 0 for a beam without stiffness)."""
        ea, now = self.model.ea[e], self.state.props[e, self._ea_column]
        return float(now / ea) if ea and now != ea else 1.0

    def _pin(self, parts: np.ndarray) -> None:
        """Hold a part's free rigid motions by an isostatic set of springs (_register_pin)."""
        if self._deferred:
            self._flush(go_on=True)
        self.factor.update(*self._register_pin(parts))
        self.state.ops.append((OP_PIN, len(self.state.pins) - 1))
        log.info("part of %d particles left with a free rigid motion: pinned", len(parts))

    def _register_pin(self, parts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Record a pin and return its springs (rows, C). A part that is not both loaded and
        supported is a fragment: it carries no load, its beams are set aside (never critical)
        and its particles are marked pinned."""
        st = self.state
        rows = self.pin_rows(parts)
        st.pins.append(parts)
        st.pin_rows.append(rows)
        st.pin_dof[rows] = True
        if not self._carries_load(parts):
            lat = self.model.lattice
            st.pinned[parts] = True
            members = np.zeros(lat.particle_count, dtype=bool)
            members[parts] = True
            inner = members[lat.beam_nodes[:, 0]] & members[lat.beam_nodes[:, 1]]
            st.beam_state[inner & (st.beam_state == BeamState.INTACT)] = FRAGMENT
        return rows, self.springs(len(rows))

    def pin_rows(self, parts: np.ndarray) -> np.ndarray:
        """f free dofs of the part whose springs hold exactly its f free rigid motions (held by
        neither a constraint nor an earlier spring): an isostatic set, the rows of the free modes
        picked by a QR with column pivoting. Imposed displacements do no work on a free rigid
        motion, so such springs carry no force: a loaded part keeps carrying its load, a
        load-free fragment stays at rest."""
        nd = self.dofmap.nd
        dofs = (parts[:, None] * nd + np.arange(nd)).ravel()
        loc = self.free_index[dofs]
        basis = free_mode_basis(self.model.lattice.points[parts], self.model.dim,
                                self.fragments.held(parts))[loc >= 0]
        _, _, piv = scipy.linalg.qr(basis.T, mode="economic", pivoting=True)
        return np.sort(loc[loc >= 0][piv[: basis.shape[1]]])

    def springs(self, count: int) -> np.ndarray:
        return np.eye(count) * np.sqrt(self.pin_stiffness)

    def pin_terms(self):
        return [(rows, self.springs(len(rows))) for rows in self.state.pin_rows]

    def current_model(self) -> Model:
        """The model with the state's sections (and its bond links' stages)."""
        st = self.state
        model = replace(self.model, ea=st.ea, ei=st.ei, gj=st.gj)
        if model.bond is not None:
            model = replace(model, bond=model.bond.at(st.bond_stage))
        return model

    def current_k_ff(self) -> sp.csc_matrix:
        """K_ff of the current state (intact and fragment beams with their current sections,
        the pins, the laws' own terms), assembled fresh."""
        st = self.state
        k = assemble(self.current_model(), st.beam_state != BROKEN)
        k_ff = k[self.dofmap.free][:, self.dofmap.free]
        n = k_ff.shape[0]
        terms = list(self.fragments.pin_terms())
        for law in self.laws:
            terms += law.k_terms(self)
        for rows, c in terms:
            r = np.repeat(rows, len(rows))
            col = np.tile(rows, len(rows))
            k_ff = k_ff + sp.csc_matrix(((c @ c.T).ravel(), (r, col)), shape=(n, n))
        return sp.csc_matrix(k_ff)

    def refactor(self) -> None:
        st = self.state
        t = perf_counter()
        self.factor.refactor(self.current_k_ff())
        st.timers["refactor"] += perf_counter() - t
        st.refactorizations += 1
        st.since_refactor = 0
        st.ops.append((OP_REFACTOR, st.events))

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self) -> dict[str, np.ndarray]:
        """The event state as arrays for checkpoint.npz (EventState.checkpoint), with the laws'
        own members."""
        out = self.state.checkpoint()
        for law in self.laws:
            out |= law.checkpoint()
        return out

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
        for law in self.laws:
            law.restore(ck)

    def replay(self, ops: list, pins: list[np.ndarray]) -> None:
        """Rebuild the factor of a checkpointed state bitwise: the same refactorization, then the
        same up/downdates in the same order as the interrupted run (before the last
        refactorization only the state and the rhs)."""
        last = max((k for k, (kind, _) in enumerate(ops) if kind == OP_REFACTOR), default=-1)
        k = 0
        while k < len(ops):
            k = self._replay_op(ops, k, k > last, k == last, pins)
        self.state.ops = [tuple(o) for o in ops]

    def _replay_op(self, ops: list, k: int, numeric: bool, refactor: bool, pins: list) -> int:
        """Replay op k of the log; returns the index of the next op."""
        kind, arg = ops[k]
        if kind in self._ops:
            return self._ops[kind].replay(self, ops, k, numeric)
        if kind == OP_BREAK:
            self.state.beam_state[arg] = BROKEN
            self.downdate_beam(arg, numeric)
        elif kind == OP_PIN:
            nxt = next(a for kk, a in ops[k:] if kk == OP_BREAK)
            self.state.beam_state[nxt] = BROKEN
            term = self._register_pin(pins[arg])
            if numeric:
                self.factor.update(*term)
        elif refactor:
            self.factor.refactor(self.current_k_ff())
        return k + 1
