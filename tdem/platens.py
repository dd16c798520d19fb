"""Platens with Coulomb friction for uniaxial compression tests (``[analysis] platens =
"friction"``, ``friction = MU``; docs/model.md, "Platens").

Each particle of the held and the driven layer is held along the axis as with the other
platens, and against the platen laterally by a stiff spring (STICK_SHARE x the median diagonal
stiffness of those dofs: stick). A particle slips when the spring's lateral force exceeds mu times its normal
reaction, |F_t| > mu |R_n|; its spring is then taken out of the factor (a rank-(dim - 1)
downdate) but for a weak one (SLIP_SHARE x the median diagonal: so that no rigid motion is ever
free and no pin is needed, a force of that relative order) and replaced by the friction force
-mu |R_n| d on its lateral dofs, d the direction of its lateral displacement. Both R_n and F_t of the unit solution scale with the load factor
(imposed displacements x lambda, friction forces x lambda), so the stick/slip set is a property
of the unit solution alone, as the contact set of closed cracks is (tdem/contact.py): each
event's critical load factor stays the exact root of the criterion for the settled set.

The friction law is holonomic (a deformation theory): the set is that of the current state under
proportional loading, not the history of slips; a slipping particle keeps the direction of the
stick force it slipped under (in 3D too) and sticks again when its lateral displacement turns
against that direction.

Settling, at the start of every event (``FrictionPredictor._solve``): for a fixed set, the
friction forces depend on the normal reactions, which depend on the friction forces: a
fixed point (one extra solve and one force evaluation per step, Anderson-accelerated) to
FIXED_TOL; then every stick
particle beyond its cone slips and every slipping particle whose displacement reversed sticks
again, each change one up/downdate of the factor logged in the op log (OP_SLIP, OP_STICK: the
replay of a checkpoint repeats them bitwise), until no particle changes. All violations change
at once, until a particle has changed FLIP_LIMIT times (the rounds cycle) or ONE_AT_A_TIME rounds
passed; then one a round, the worst first, and a particle that changes FLIP_LIMIT times more sits
at its cone's edge (stuck its force is just beyond the cone, slipping its friction just reverses
it, each through the other particles' reactions): it stays stuck for that settle
(``held_at_edge`` counts them, with the particles whose friction forces found no fixed point in
FIXED_LIMIT steps, which lock: stuck for that settle).
"""
from __future__ import annotations

import logging
from time import perf_counter

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .errors import NumericalError, TdemError
from .laws.friction import OP_SLIP, OP_STICK
from .prediction import FRAGMENT, Predictor
from .solver import NotPositiveDefinite

log = logging.getLogger(__name__)

STICK_SHARE = 1e4               # stick springs' stiffness, x the median diagonal of K_ff on
                                # the platen particles' lateral dofs
SLIP_SHARE = 1e-6               # the weak spring a slipping particle keeps (no rigid motion is free)
SLIP_TOL = 1e-9                 # |F_t| beyond mu |R_n| (1 + SLIP_TOL) slips
FIXED_TOL = 1e-11               # the fixed point's relative change of the friction forces (the
                                # solves' round-off with the stiff springs is about 1e-13)
FIXED_LIMIT = 200               # fixed-point steps per solve
ANDERSON = 30                   # iterates Anderson's method combines
SETTLE_LIMIT = 500              # set changes per event
ONE_AT_A_TIME = 50              # after this many rounds, change only the worst particle a round
FLIP_LIMIT = 4                  # changes of one particle that make the rounds one at a time, and
                                # then that leave it stuck
CONDENSED_AFTER = 0.125         # the condensed settle starts after a round of changes, once the
                                # settle's fixed-point solves reach this share of the condensed
                                # system's m solves (each carries a force evaluation, several
                                # times a plain solve)
CONDENSED_ROWS = 3000           # at most this many platen lateral dofs settle on the condensed
                                # system (one solve each per settle); more settle by full rounds
PREDICT_TOL = 1e-8              # the condensed fixed point's relative error it may keep
SIGN_TRIES = 4                  # sign patterns of the normal reactions the direct solve tries
CONDENSED_ENTRIES = 25_000_000  # and its solves (free dofs x lateral dofs) at most this many
                                # floats (200 MB)


class _Locked(Exception):
    """The friction forces' fixed point did not settle: the slipping platen particle whose
    magnitude moved most in the last step (its friction feeds its own normal reaction, a
    self-locking wedge) sticks for the rest of the settle."""

    def __init__(self, particle: int):
        super().__init__(particle)
        self.particle = particle


class _Unsettled(Exception):
    """The condensed system cannot settle a set (its friction magnitudes found by no sign
    pattern, or too inexact to tell): the full rounds take over."""


def predictor(model, dofmap, analysis=None, file: str = "scene", **knobs) -> Predictor:
    """The event loop a scene asks for: FrictionPredictor with ``platens = "friction"``, else
    tdem.prediction.Predictor."""
    platens = knobs.get("platens", getattr(analysis, "platens", "frictionless"))
    cls = FrictionPredictor if platens == "friction" else Predictor
    return cls(model, dofmap, analysis, file, **knobs)


class FrictionPredictor(Predictor):
    """The event loop of a uniaxial test between platens with friction (module docstring).

    The settings (the analysis table, or knobs) give ``axis`` and ``friction`` (mu); the dof map
    is the uniaxial test's with friction (tdem.material.uniaxial_setup: the held layer its
    supports, the driven layer its loads, along the axis only). The slip set ``slip`` (P,) and
    the slip directions ``slip_dir`` (P, dim - 1) of the platen particles P (the held layer,
    then the driven one) are replayed from the op log and checkpointed by the law
    tdem.laws.friction."""

    def __init__(self, model, dofmap, analysis=None, file: str = "scene", **knobs):
        from .prediction import settings
        kn = settings(analysis, **knobs)
        if kn.get("friction") is None:
            raise TdemError(file, "analysis.friction", 'platens = "friction" needs the friction '
                            "coefficient", has_value=False)
        self.mu, self.axis = float(kn["friction"]), int(kn.get("axis", 0))
        nd, dim = dofmap.nd, model.dim
        self.platen = np.concatenate([dofmap.support_particles, dofmap.load_particles]).astype(np.int64)
        self.lateral = np.array([b for b in range(dim) if b != self.axis])
        self._platen_dofs = (self.platen[:, None] * nd + self.lateral[None, :]).ravel()
        self.platen_rows = dofmap.free_index[self._platen_dofs].reshape(len(self.platen), dim - 1)
        if np.any(self.platen_rows < 0):
            raise TdemError(file, "analysis.platens", "a platen particle's lateral dof is imposed",
                            "friction")
        self.platen_of_row = {int(r): k for k, r in enumerate(self.platen_rows[:, 0])}
        self.slip = np.zeros(len(self.platen), dtype=bool)
        self.slip_dir = np.zeros((len(self.platen), dim - 1))
        self.slip_changes = 0                  # set changes over the run (summary)
        self.held_at_edge = 0                  # most particles one settle kept stuck at their cone
        self.full_solves = 0                   # the friction fixed points' solves with the factor
        self._load = np.zeros(len(dofmap.free))     # the friction forces of the last solve
        super().__init__(model, dofmap, analysis, file, **(knobs | {"platens": "friction"}))

    def _first_k_ff(self, k_ff):
        """K_ff with every platen particle's stick springs (all stick at the start)."""
        rows = self.platen_rows.ravel()
        base = float(np.median(k_ff.diagonal()[rows]))   # lateral translations' stiffness
        self.stick_k, self.slip_k = STICK_SHARE * base, SLIP_SHARE * base
        return sp.csc_matrix(k_ff + sp.csc_matrix((np.full(len(rows), self.stick_k), (rows, rows)),
                                                  shape=k_ff.shape))

    # ------------------------------------------------------------------ springs
    def _initial_components(self) -> np.ndarray:
        """As Predictor's, the platens' lateral springs holding their particles' lateral dofs."""
        count, labels = connected_components(self._graph(np.ones(self.model.lattice.beam_count, bool)),
                                             directed=False)
        held = self._with_springs(self._constrained)
        for c in range(count):
            parts = np.flatnonzero(labels == c)
            if self._free_modes(parts, held(parts)):
                raise TdemError(self.file, "support", "a part of the lattice is not held against "
                                "rigid motion by the platens", f"{len(parts)} particles")
        return labels

    def _with_springs(self, held_of):
        nd = self.dofmap.nd
        spring = np.zeros(self.dofmap.total, dtype=bool)
        spring[self._platen_dofs] = True
        return lambda parts: held_of(parts) | spring[(parts[:, None] * nd + np.arange(nd)).ravel()]

    def held(self, parts: np.ndarray) -> np.ndarray:
        """Dofs held by a support, a load, a pin's spring or a platen's spring (always there:
        stiff while the particle sticks, weak while it slips)."""
        return self._with_springs(super().held)(parts)

    def _spring_term(self, k: np.ndarray, stiffness: float) -> tuple[np.ndarray, np.ndarray]:
        rows = self.platen_rows[k].ravel()
        order = np.argsort(rows)
        return rows[order], np.eye(len(rows)) * np.sqrt(stiffness)

    def platen_spring_k(self) -> np.ndarray:
        """(P, dim - 1) the platen springs' stiffness on each lateral row."""
        k = np.where(self.slip, self.slip_k, self.stick_k)
        return np.repeat(k[:, None], len(self.lateral), axis=1)

    def has_pin_forces(self) -> bool:
        return True

    def pin_forces(self, u_free: np.ndarray) -> np.ndarray:
        """Pins, platen springs, less the friction forces (equilibrium: f_free + this = 0)."""
        out = super().pin_forces(u_free) - self._load
        rows = self.platen_rows.ravel()
        out[rows] += self.platen_spring_k().ravel() * u_free[rows]
        return out

    def platen_flip(self, kind: int, k: int, numeric: bool = True, log_op: bool = True) -> None:
        """Particle k of the platens starts to slip (its stiff spring out but a weak one) or
        sticks again (the stiff one back); logged with its first lateral dof's free row."""
        st = self.state
        self.slip[k] = kind == OP_SLIP
        if log_op:
            st.ops.append((kind, int(self.platen_rows[k, 0])))
        if not numeric:
            return
        t = perf_counter()
        factor = self.tracked_factor()
        term = self._spring_term(np.array([k]), self.stick_k - self.slip_k)
        try:
            (factor.downdate if kind == OP_SLIP else factor.update)(*term)
        except NotPositiveDefinite:    # the stiff spring's downdate, in round-off: K afresh
            self._refactor_after_failed_downdate()
        st.timers["downdate"] += perf_counter() - t

    # ------------------------------------------------------------------ solves
    def _solve_once(self):
        """The unit solution of the current set with its friction forces settled: the magnitudes
        m = mu |R_n(u(m))| of the slipping particles, a fixed point of a piecewise-linear map,
        found by Anderson acceleration (for a linear map the GMRES iterates: it converges where
        the plain iteration's contraction, mu times the coupling of a particle's lateral load to
        the normal reactions, exceeds one, as at a particle nearly cut off)."""
        t = perf_counter()
        ub = self.dofmap.pattern.copy()
        if self.tracked_factor().solution_into(ub, self._free32):
            raise NumericalError(f"non-finite displacement at event {self.state.events + 1}")
        self.state.timers["solve"] += perf_counter() - t
        ub = ub.reshape(-1, self.dofmap.nd)
        u, ev = ub, self._evaluate(ub)
        s = np.flatnonzero(self.slip)
        self._load = np.zeros(len(self.dofmap.free))
        if not len(s):
            return u, ev, self.residual(ev.forces, u)
        d = self.slip_dir[s]
        x = self.mu * np.abs(ev.forces[self.platen[s], self.axis])
        xs, gs = [], []
        for _ in range(FIXED_LIMIT):
            self.full_solves += 1
            load = np.zeros(len(self.dofmap.free))
            load[self.platen_rows[s].ravel()] = (-x[:, None] * d).ravel()
            t = perf_counter()
            ut = self.factor.solve(load)
            self.state.timers["solve"] += perf_counter() - t
            u = ub + self.dofmap.scatter(ut, 0.0)
            ev = self._evaluate(u)
            self._load = load
            g = self.mu * np.abs(ev.forces[self.platen[s], self.axis])
            if np.max(np.abs(g - x)) <= FIXED_TOL * max(float(np.max(g)), 1e-300):
                return u, ev, self.residual(ev.forces, u)
            xs, gs = (xs + [x])[-ANDERSON:], (gs + [g])[-ANDERSON:]
            x = self._anderson(xs, gs)
        raise _Locked(int(s[np.argmax(np.abs(g - x))]))

    @staticmethod
    def _anderson(xs: list, gs: list) -> np.ndarray:
        """The next iterate of Anderson's method (type II) from the iterates xs and their images
        gs: g_k less the combination of the images' differences that best cancels the residual
        f_k = g_k - x_k by the residuals' differences (least squares)."""
        f = [g - x for x, g in zip(xs, gs)]
        if len(f) == 1:
            return gs[-1]
        df = np.column_stack([b - a for a, b in zip(f[:-1], f[1:])])
        dg = np.column_stack([b - a for a, b in zip(gs[:-1], gs[1:])])
        gamma = np.linalg.lstsq(df, f[-1], rcond=None)[0]
        return np.maximum(gs[-1] - dg @ gamma, 0.0)

    def _evaluate(self, u: np.ndarray):
        t = perf_counter()
        ev = self.evaluate(u)
        self.state.timers["kernels"] += perf_counter() - t
        return ev

    def fresh_solve(self):
        """The unit solution with the stick/slip set settled (module docstring). Once the rounds
        of a settle have made changes and taken CONDENSED_AFTER x m fixed-point solves, the set
        settles on the condensed system of the platens' m lateral dofs (``_condensed_settle``);
        the factor then takes only the net changes, and the rounds here go on from that set
        until a full solve confirms it."""
        settle = _Settle(len(self.platen))
        condensed, start = False, self.full_solves
        while settle.round < SETTLE_LIMIT:
            try:
                u, ev = super().fresh_solve()
            except _Locked as exc:     # its friction feeds its own normal reaction: it locks
                settle.locked[exc.particle] = True
                self.platen_flip(OP_STICK, exc.particle)
                self.slip_changes += 1
                settle.round += 1
                continue
            slip, stick = settle.wanted(*self._violations(u, ev))
            if not len(slip) and not len(stick):
                self.held_at_edge = max(self.held_at_edge, settle.held())
                return u, ev
            if not condensed and settle.round >= 1 and \
                    self.full_solves - start >= CONDENSED_AFTER * self.platen_rows.size:
                condensed = True       # settle on the platens' dofs, then confirm it here
                if self._condensed_settle(u, ev, settle):
                    continue
            slip, stick = settle.step(slip, stick)
            for k in stick:
                self.platen_flip(OP_STICK, int(k))
            for k in slip:
                self.platen_flip(OP_SLIP, int(k))
            settle.count(slip, stick)
            self.slip_changes += len(slip) + len(stick)
        raise NumericalError(f"the platens' stick/slip set did not settle in {SETTLE_LIMIT} rounds "
                             f"at event {self.state.events + 1}")

    # ------------------------------------------------------------------ the condensed settle
    def _condensed_settle(self, u: np.ndarray, ev, settle: "_Settle") -> bool:
        """Settle the stick/slip set on the platens' lateral dofs alone, from the solution u of
        the current set S0 (whose factor K0 holds S0's springs), then hand the factor the net
        changes (each one up/downdate, logged as the rounds log theirs). With Z = K0^-1 E (E:
        the unit vectors of the m lateral rows), C = E^T Z and N = K_nf Z (the platens' normal
        reactions per unit lateral load, K_nf the rows of their normal dofs), a set S differs
        from S0 by the springs of the particles that changed, taken as loads: its lateral
        displacements v solve (I - Delta C Sigma) v = v_b + C l, its normal reactions are
        r_b + N (l + Delta Sigma v), l the friction loads, Delta the stick spring less the slip
        one, Sigma +1 on rows whose particle slips now and stuck in S0, -1 the other way round.
        The rounds, their one-at-a-time phase, the locks and the friction's fixed point are
        those of fresh_solve, on m unknowns instead of a solve each. False, and nothing
        changed, where the condensed rounds do not settle."""
        influence = self._influence()
        if influence is None:
            return False
        c, n = influence
        rows = self.platen_rows.ravel()
        l0 = self._load[rows]
        v_b = u[self.platen][:, self.lateral].ravel() - c @ l0
        r_b = ev.forces[self.platen, self.axis] - n @ l0
        sys = _Condensed(self, c, n, v_b, r_b)
        slip0, slip, dirs = self.slip.copy(), self.slip.copy(), self.slip_dir.copy()
        trial = settle.copy()
        changes = 0
        while trial.round < SETTLE_LIMIT:
            try:
                v, rn = sys.solve(slip, dirs, slip0)
            except _Unsettled:         # the full rounds go on from the set as it was
                return False
            over, back = self._violations_of(v.reshape(len(self.platen), -1), rn, slip, dirs)
            s_on, s_off = trial.wanted(over, back)
            if not len(s_on) and not len(s_off):
                break
            s_on, s_off = trial.step(s_on, s_off)
            slip[s_off] = False
            slip[s_on] = True
            trial.count(s_on, s_off)
            changes += len(s_on) + len(s_off)
        else:
            return False
        for k in np.flatnonzero(slip0 & ~slip):
            self.platen_flip(OP_STICK, int(k))
        for k in np.flatnonzero(~slip0 & slip):
            self.platen_flip(OP_SLIP, int(k))
        self.slip_dir[:] = dirs
        self.slip_changes += changes
        settle.take(trial)
        return True

    def _influence(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(C, N) of the current factor: the lateral displacements (m, m) and the normal
        reactions (P, m) per unit lateral load on each of the platens' m lateral rows (one
        solve a row), kept while the factor stays as it is (the op log's length and the
        factor's identity); None where the platens have more rows than the condensed system
        takes (CONDENSED_ROWS, CONDENSED_ENTRIES)."""
        m = self.platen_rows.size
        if m > CONDENSED_ROWS or m * len(self.dofmap.free) > CONDENSED_ENTRIES:
            return None
        key = (id(self.factor), len(self.state.ops))
        if self._influence_of[0] == key:
            return self._influence_of[1]
        t = perf_counter()
        rows = self.platen_rows.ravel()
        e = np.zeros((len(self.dofmap.free), m))
        e[rows, np.arange(m)] = 1.0
        z = self.tracked_factor().solve(e)
        self.state.timers["solve"] += perf_counter() - t
        self._influence_of = (key, (z[rows], self._normal_rows() @ z))
        return self._influence_of[1]

    _influence_of: tuple = (None, None)

    def _normal_rows(self) -> sp.csr_matrix:
        """K_nf: the rows of K at the platen particles' normal dofs on the free dofs (their
        normal reactions are K_nf u_f + their imposed part), from the beams the kernels' forces
        count (intact ones at the platen particles)."""
        from .assembly import assemble
        lat, nd = self.model.lattice, self.dofmap.nd
        at = np.zeros(lat.particle_count, dtype=bool)
        at[self.platen] = True
        beams = (self.state.beam_state == 0) & at[lat.beam_nodes].any(axis=1)
        k = assemble(self.current_model(), beams).tocsr()
        return k[self.platen * nd + self.axis][:, self.dofmap.free]

    def _violations_of(self, lat: np.ndarray, rn: np.ndarray, slip: np.ndarray,
                       dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """_violations of a set given by ``slip`` and ``dirs`` (the latter updated for the
        particles that slip), from lateral displacements ``lat`` (P, dim - 1) and normal
        reactions ``rn`` (P,)."""
        rn = np.abs(rn)
        ft = self.stick_k * np.linalg.norm(lat, axis=1)
        over = ~slip & (ft > self.mu * rn * (1.0 + SLIP_TOL))
        excess = ft - self.mu * rn
        s = np.flatnonzero(over)
        s = s[np.lexsort((s, -excess[s]))]
        back = np.flatnonzero(slip & (np.sum(lat * dirs, axis=1) < 0))
        for k in s:
            dirs[k] = lat[k] / np.linalg.norm(lat[k])
        return s, back

    def residual(self, forces: np.ndarray, u: np.ndarray) -> float:
        """As Predictor's, with the forces of the fragments' beams added to the kernels' (which
        leave those beams out). A pinned fragment elsewhere stays at rest or moves rigidly, so
        its beams carry nothing; one lying on a platen is held laterally by its particles'
        springs as well as by its pins, and when the platens' motion turns it (a strut between
        the two platens) the weak springs of its slipping particles strain it a little: its
        beams then carry those springs' forces, which K holds and the residual must count."""
        frag = self.state.beam_state == FRAGMENT
        if np.any(frag):
            forces = forces + (self._fragment_k(frag) @ u.ravel()).reshape(forces.shape)
        return super().residual(forces, u)

    _fragment_cache: tuple = (b"", None)

    def _fragment_k(self, frag: np.ndarray) -> sp.csr_matrix:
        """K of the fragments' beams on every dof (their sections as the state has them), kept
        while the set of fragment beams stays the same."""
        from .assembly import assemble
        key = np.flatnonzero(frag).tobytes()
        if self._fragment_cache[0] != key:
            k = assemble(self.current_model(), frag)
            self._fragment_cache = (key, sp.csr_matrix(k))
        return self._fragment_cache[1]

    def _violations(self, u: np.ndarray, ev) -> tuple[np.ndarray, np.ndarray]:
        """(stick particles beyond their cone, worst first; slipping particles whose lateral
        displacement turned against their slip direction)."""
        return self._violations_of(u[self.platen][:, self.lateral],
                                   ev.forces[self.platen, self.axis], self.slip, self.slip_dir)


class _Settle:
    """The bookkeeping of one settle's rounds: changes per particle, the locked particles, the
    one-at-a-time phase, the rounds so far."""

    def __init__(self, count: int) -> None:
        self.flips = np.zeros(count, dtype=np.int64)      # changes per particle
        self.locked = np.zeros(count, dtype=bool)          # stuck for this settle
        self.single = False            # one change a round (after the simultaneous rounds cycled)
        self.round = 0

    def copy(self) -> "_Settle":
        out = _Settle(len(self.flips))
        out.take(self)
        return out

    def take(self, other: "_Settle") -> None:
        self.flips, self.locked = other.flips.copy(), other.locked.copy()
        self.single, self.round = other.single, other.round

    def wanted(self, slip: np.ndarray, stick: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The violations found that may change: none of a locked particle's slips, none of
        one at its cone's edge once one at a time (nothing changes here)."""
        slip = slip[~self.locked[slip]]
        if self.single:                # cycling at its cone's edge: a particle stays stuck
            slip = slip[self.flips[slip] < FLIP_LIMIT]
        return slip, stick

    def step(self, slip: np.ndarray, stick: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The changes this round makes of the wanted ones (not none): all at once, or after
        the rounds cycled one at a time, the worst first; the round counted."""
        if not self.single and (self.round >= ONE_AT_A_TIME or np.any(self.flips >= FLIP_LIMIT)):
            self.single, self.flips[:] = True, 0
        if self.single:                # the worst first, one at a time
            slip, stick = (slip[:1], stick[:0]) if len(slip) else (slip, stick[:1])
        self.round += 1
        return slip, stick

    def count(self, slip: np.ndarray, stick: np.ndarray) -> None:
        self.flips[slip] += 1
        self.flips[stick] += 1

    def held(self) -> int:
        """Particles this settle kept stuck at their cone's edge or locked."""
        edge = (self.flips >= FLIP_LIMIT) if self.single else np.zeros_like(self.locked)
        return int(np.sum(edge | self.locked))


class _Condensed:
    """The stick/slip problem on the platens' lateral dofs (FrictionPredictor._condensed_settle):
    lateral displacements and normal reactions of a set, its friction magnitudes the fixed point
    m = mu |R_n| as one linear solve (``_direct``); _Unsettled where that cannot be had."""

    def __init__(self, pred: FrictionPredictor, c, n, v_b, r_b) -> None:
        self.pred, self.c, self.n, self.v_b, self.r_b = pred, c, n, v_b, r_b
        self.delta = pred.stick_k - pred.slip_k
        self.per = len(pred.lateral)

    def solve(self, slip: np.ndarray, dirs: np.ndarray, slip0: np.ndarray):
        """(v (m,), R_n (P,)) of the set ``slip`` with directions ``dirs``."""
        import scipy.linalg as sla
        p = self.pred
        sigma = np.repeat(slip.astype(float) - slip0.astype(float), self.per)
        a = np.eye(len(sigma)) - self.delta * self.c * sigma[None, :]
        lu = sla.lu_factor(a, check_finite=False)
        s = np.flatnonzero(slip)

        def state(x):
            load = np.zeros(len(sigma))
            load.reshape(-1, self.per)[s] = -x[:, None] * dirs[s]
            v = sla.lu_solve(lu, self.v_b + self.c @ load, check_finite=False)
            rn = self.r_b + self.n @ (load + self.delta * sigma * v)
            return v, rn

        v, rn = state(np.zeros(len(s)))
        if not len(s):
            return v, rn
        x = p.mu * np.abs(rn[s])
        direct = self._direct(lu, sigma, s, dirs, rn, x)
        if direct is None:
            raise _Unsettled
        v, rn = state(direct)
        g = p.mu * np.abs(rn[s])
        if np.max(np.abs(g - direct)) > PREDICT_TOL * max(float(np.max(g)), 1e-300):
            raise _Unsettled       # the springs' changes cancel too much of C to say
        return v, rn

    def _direct(self, lu, sigma, s, dirs, rn0, x0):
        """The friction magnitudes of the slipping particles s as one linear solve: with the
        normal reactions' signs held, x = mu |r(x)| is affine (r(x) = rn0 + M x); the signs
        of r at the solution must be those assumed (up to SIGN_TRIES guesses), else None."""
        import scipy.linalg as sla
        m, k = len(sigma), len(s)
        cols = np.zeros((m, k))             # the lateral load of a unit magnitude at each of s
        cols.reshape(-1, self.per, k)[s, :, np.arange(k)] = -dirs[s]
        v = sla.lu_solve(lu, self.c @ cols, check_finite=False)
        big = (self.n @ (cols + self.delta * sigma[:, None] * v))[s]     # (k, k): d r_s / d x
        sign = np.sign(rn0[s] + big @ x0)
        for _ in range(SIGN_TRIES):
            sign[sign == 0] = 1.0
            a = np.eye(k) - self.pred.mu * sign[:, None] * big
            try:
                x = np.linalg.solve(a, self.pred.mu * sign * rn0[s])
            except np.linalg.LinAlgError:
                return None
            r = rn0[s] + big @ x
            now = np.sign(r)
            if np.all((now == sign) | (r == 0)) and np.all(x >= 0):
                return x
            sign = now
        return None
