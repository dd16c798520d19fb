"""The Law base class, the registry of laws and the op codes of the event loop itself
(tdem.laws describes them)."""
from __future__ import annotations

import numpy as np

# Op codes of the event loop itself (the topology and the factor, not a law's).
OP_BREAK, OP_PIN, OP_REFACTOR = 0, 1, 2
CORE_OPS = {OP_BREAK: "break", OP_PIN: "pin", OP_REFACTOR: "refactor"}
TIE_TOL = 1e-12      # load factors within this relative distance tie: the smaller item comes first


def first_reached(target: np.ndarray, rate: np.ndarray, items: np.ndarray) -> tuple[float, int]:
    """(lambda, item) of the first of ``items`` whose quantity, ``rate`` per unit load factor
    (>= 0), reaches its ``target``: lambda = target / rate, ties within TIE_TOL to the smallest
    item; (inf, -1) when none can (rate 0 everywhere)."""
    if not len(items):
        return np.inf, -1
    lam = np.divide(target, rate, out=np.full(len(items), np.inf), where=rate > 0)
    low = float(lam[lam.argmin()])
    if not low < np.inf:                        # inf or nan: none can
        return np.inf, -1
    return low, int(items[lam <= low * (1.0 + TIE_TOL)].min())


class FirstReached:
    """``first_reached`` over a fixed array of ``items`` (sorted, distinct) whose rates are the
    absolute values of a per-item quantity taken from a larger array: the same (lambda, item),
    with its scratch arrays kept between calls and fewer numpy calls (the smallest item within
    the tie tolerance is the first one, the items being sorted)."""

    def __init__(self, items: np.ndarray) -> None:
        self.items = items
        self._lam, self._ok = np.empty(len(items)), np.empty(len(items), dtype=bool)

    def __call__(self, target: np.ndarray, values: np.ndarray) -> tuple[float, int]:
        """first_reached(target, |values[items]|, items)."""
        items = self.items
        if not len(items):
            return np.inf, -1
        lam, ok = self._lam, self._ok
        rate = np.absolute(values[items])
        if np.minimum.reduce(rate) > 0.0:           # every rate > 0 (and none nan)
            np.divide(target, rate, out=lam)
        else:
            np.greater(rate, 0.0, out=ok)
            lam.fill(np.inf)
            np.divide(target, rate, out=lam, where=ok)
        k = int(lam.argmin())                       # the first smallest
        low = lam.item(k)
        if not low < np.inf:                        # inf or nan: none can
            return np.inf, -1
        np.less_equal(lam, low * (1.0 + TIE_TOL), out=ok)
        return low, items.item(int(ok.argmax()))


class Law:
    """One law of the event loop (module docstring). Class attributes:

    name : unique; names the law in events (``Event.kind``) and its state arrays' owner.
    ops : {op code: meaning} of the steps it logs; codes are unique over the registry.
    beam_ops : those of its codes whose argument is a beam index (checked on a checkpoint);
    dof_ops : a free dof's index; group_ops : the number of ops that follow as one step; any
        other code's argument is a pin's number.
    """

    name = ""
    ops: dict[int, str] = {}
    beam_ops: tuple[int, ...] = ()
    dof_ops: tuple[int, ...] = ()
    group_ops: tuple[int, ...] = ()

    @classmethod
    def wanted(cls, model, analysis) -> bool:
        """Whether a scene with this model and analysis table uses the law."""
        return False

    def __init__(self, pred) -> None:
        self.pred = pred

    def candidate(self, pred, ev) -> tuple[float, int]:
        """(lambda, item) of the law's next event under the unit solution's Evaluation ``ev``;
        (inf, -1) when none can come."""
        return np.inf, -1

    def take(self, pred, item: int, event) -> None:
        """Apply the event's step (state, factor, op log); may set ``event`` fields."""
        raise NotImplementedError

    def replay(self, pred, ops: list, k: int, numeric: bool) -> int:
        """Redo the logged step ops[k] of the law (``numeric`` False: the state and the rhs
        only, a step before the last refactorization); returns the index of the next op."""
        raise NotImplementedError

    def after_step(self, pred, event) -> None:
        """After an event's step: settle what the law must settle for the new state."""

    # hooks with nothing to do for most laws
    def add_forces(self, pred, ev) -> None:
        """Add the law's own forces to ev.forces (K u of terms the kernels do not hold)."""

    def revise(self, pred, u, ev):
        """The Evaluation of the unit solution u with the law's own critical factors in place of
        the kernels' (a failure criterion other than the strain's: ``lam`` and ``minimum``);
        after every law's add_forces. Most laws return ``ev`` as it is."""
        return ev

    def k_terms(self, pred) -> list:
        """(rows, C) pairs: the law's terms C C^T of the current K_ff that the beams do not hold."""
        return []

    @classmethod
    def check_ops(cls, model, ops: np.ndarray) -> bool:
        """Whether a checkpoint's op log (K, 2), its beam arguments in range, is consistent with
        the model as far as this law's ops go."""
        return True

    def checkpoint(self) -> dict:
        """Extra checkpoint members of the law (counters it reports)."""
        return {}

    def restore(self, ck: dict) -> None:
        """Read back what ``checkpoint`` wrote."""

    def summary(self) -> dict:
        """The law's figures for summary.json."""
        return {}


REGISTRY: list[type[Law]] = []


def register(cls: type[Law]) -> type[Law]:
    """Add a law to the registry (after the ones already there: on a tie of load factor and
    item the earlier law comes first). Its op codes must be new."""
    taken = dict(CORE_OPS)
    for law in REGISTRY:
        taken.update(law.ops)
    clash = set(cls.ops) & set(taken)
    if clash or not cls.name or any(law.name == cls.name for law in REGISTRY):
        raise ValueError(f"law {cls.name!r}: name or op codes {sorted(clash)} already taken")
    REGISTRY.append(cls)
    return cls


def unregister(cls: type[Law]) -> None:
    REGISTRY.remove(cls)


def wanted_laws(model, analysis) -> list[type[Law]]:
    """The registered laws a scene uses, in registry order."""
    return [cls for cls in REGISTRY if cls.wanted(model, analysis)]


def op_codes(laws) -> dict[int, str]:
    """Every op code a checkpoint of a scene with these laws may hold: the core's and theirs."""
    out = dict(CORE_OPS)
    for law in laws:
        out.update(law.ops)
    return out


def arg_limits(laws, ops: np.ndarray, beams: int, free_dofs: int, pins: int) -> np.ndarray:
    """(K,) the bound each op's argument must stay below (a refactorization's, the event count,
    is not bounded here): the beam count, the free dof count, the log's length or the pins'."""
    code = ops[:, 0]
    beam = (OP_BREAK,) + tuple(c for law in laws for c in law.beam_ops)
    dof = tuple(c for law in laws for c in law.dof_ops)
    group = tuple(c for law in laws for c in law.group_ops)
    return np.select([np.isin(code, beam), np.isin(code, dof), np.isin(code, group)],
                     [beams, free_dofs, len(ops)], pins)

