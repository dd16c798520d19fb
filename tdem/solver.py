"""The CHOLMOD factor of the free-free stiffness: factor, solve, rank-k up/downdates, refactor.

All of tdem's CHOLMOD access goes through this module. The factor lives in a thin C shim over
the system libcholmod (``tdem/_cholmod.c``, built by ``tools/setup.sh``, loaded with ctypes),
because scikit-sparse does not reach ``cholmod_updown_solve``: with a tracked right-hand side b,
every up/downdate also updates the forward solution x of L x = P b (and applies a sparse change
of b) in the same pass over the columns of L that it touches, so that the solution of K u = b
needs only the back solve u = P' (D L')^-1 x (``cholmod_solve2`` with ``CHOLMOD_DLt``).

A tracked factor's updates go by default through the shim's own one-pass rank-k update of the
simplicial L D L' (``method="onepass"``), which reads and writes each column of the update's
path once and carries x in the same pass; CHOLMOD's ``cholmod_updown_solve`` reads those columns
twice more for x. The one pass is CHOLMOD's own method (Gill, Golub, Murray and Saunders' C1) and
runs only where the update needs no new entries of L; otherwise, and with
``method="cholmod"``, CHOLMOD does the update. Its row loop runs in SIMD (AVX2, four rows at
a time, or AVX-512, eight) where the CPU has it, bitwise the scalar loop (``Factor.simd``).
Several updates in turn (``downdate_many``: the beams of a batch) go to the shim in one call,
one after another or in passes over the union of their paths (``Factor.batch_groups``),
bitwise the same either way.
"""
from __future__ import annotations

import ctypes
import logging
import os
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from .errors import NumericalError

log = logging.getLogger(__name__)

SHIM = Path(__file__).with_name("_cholmod.so")
# In the environment, "1": every factor's back solve and one-pass update on one thread (the sweep
# sets it for its workers where they fill the cores); "2": the second thread whatever the load;
# unset: the second thread where a core is free for it. The results are bitwise the same.
SOLVER_THREADS_VAR = "TDEM_SOLVER_THREADS"
BAD_ARG = -100                 # the shim refused an argument before CHOLMOD saw it
SMALL_ROWS = 64                # an update of at most this many rows is checked without a sort
NOT_POSDEF, DSMALL = 1, 2      # CHOLMOD's warnings
STATUS = {-1: "method not installed", -2: "out of memory", -3: "integer overflow",
          -4: "invalid input", -5: "GPU problem", NOT_POSDEF: "matrix not positive definite",
          DSMALL: "tiny diagonal entry", BAD_ARG: "argument refused by the shim"}
_LIB: ctypes.CDLL | None = None


class NotPositiveDefinite(NumericalError):
    """CHOLMOD found a pivot that is not positive: a factorization of a matrix that is not
    positive definite, or an update that would leave one (the factor is then partly changed:
    refactor it, or stop)."""


def low_rank_factor(ke: np.ndarray, tol: float = 1e-13) -> np.ndarray:
    """C with C C^T = K_e for a symmetric positive semi-definite element matrix (m, m).

    Returns (m, r), r = numerical rank (3 in 2D, 6 in 3D for a beam).
    """
    w, v = _eigh(ke)
    # the eigenvalues come in increasing order: those above the threshold are the last ones
    first = int(w.searchsorted(tol * max(w.item(-1), 1e-300), side="right"))
    return v[:, first:] * np.sqrt(w[first:])


try:                       # numpy's own gufunc of np.linalg.eigh, without its Python around it
    from numpy.linalg._umath_linalg import eigh_lo as _EIGH_LO
except ImportError:        # pragma: no cover - another numpy layout
    _EIGH_LO = None


def _eigh(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """np.linalg.eigh of one real symmetric matrix, bitwise (the same LAPACK call); a failure to
    converge (NaN from the gufunc) goes through np.linalg.eigh, which raises."""
    if _EIGH_LO is None or a.dtype != np.float64 or a.ndim != 2:
        return np.linalg.eigh(a)
    w, v = _EIGH_LO(a)                  # float64: the gufunc's "d->dd" loop
    first = w.item(0)
    if not first == first:
        return np.linalg.eigh(a)
    return w, v


def _declare(lib: ctypes.CDLL) -> ctypes.CDLL:
    """Argument and result types of the shim's functions (tdem/_cholmod.c)."""
    p, i = ctypes.c_void_p, ctypes.c_int
    lib.tdem_new.restype = p
    lib.tdem_new.argtypes = []
    lib.tdem_free.restype = None
    lib.tdem_free.argtypes = [p]
    lib.tdem_factorize.argtypes = [p, i, p, p, p]
    lib.tdem_track.argtypes = [p, p]
    lib.tdem_updown.argtypes = [p, i, i, p, i, p, p]
    lib.tdem_updown_many.argtypes = [p, i, i, p, p, p, p, p]
    lib.tdem_simd.argtypes = [p, i]
    lib.tdem_batch_groups.argtypes = [p, i]
    lib.tdem_solve.argtypes = [p, p, p]
    lib.tdem_back.argtypes = [p, p]
    lib.tdem_back_cholmod.argtypes = [p, p]
    lib.tdem_back_into.argtypes = [p, p, ctypes.c_long, p, ctypes.POINTER(ctypes.c_int)]
    lib.tdem_back_threads.argtypes = [p, i, i]
    lib.tdem_forward.argtypes = [p, p]
    lib.tdem_method.argtypes = [p, i]
    lib.tdem_info.restype = ctypes.c_long
    lib.tdem_info.argtypes = [p, i]
    return lib


def shim() -> ctypes.CDLL:
    """The loaded shim (loaded once per process)."""
    global _LIB
    if _LIB is None:
        if not SHIM.is_file():
            raise NumericalError(f"the CHOLMOD shim {SHIM} is missing: run tools/setup.sh")
        _LIB = _declare(ctypes.CDLL(str(SHIM)))
    return _LIB


def _ptr(a: np.ndarray) -> ctypes.c_void_p:
    """The address of an array's first byte: through the buffer protocol where the array is
    writeable, contiguous and not empty (about half of ``ndarray.ctypes``'s cost)."""
    if a.flags.f_contiguous and not a.flags.c_contiguous:
        a = a.T                             # the same first byte, C-contiguous
    if a.flags.writeable and a.flags.c_contiguous and a.nbytes:
        return ctypes.c_void_p(ctypes.addressof(ctypes.c_char.from_buffer(a)))
    return ctypes.c_void_p(a.ctypes.data)


def _vector(b: np.ndarray, n: int, what: str) -> np.ndarray:
    """b as a contiguous float64 (n,) array, or a ValueError naming what is wrong."""
    b = np.ascontiguousarray(b, dtype=np.float64)
    if b.shape != (n,):
        raise ValueError(f"{what} has shape {b.shape}, the factor needs ({n},)")
    return b


class Factor:
    """Sparse Cholesky factor of K_ff (n x n, SPD), kept current under rank updates.

    Parameters
    ----------
    k_ff : (n, n) sparse SPD matrix (its lower triangle is read, as scikit-sparse does).
    rhs : optional (n,) float64 array to track (see ``track``).
    method : "onepass" (default): a tracked factor's updates by the shim's one pass where it
        applies, else by CHOLMOD; "cholmod": every update by ``cholmod_updown(_solve)``.

    Notes
    -----
    ``free()`` (or garbage collection) releases the CHOLMOD memory; any later call raises
    ValueError, and so does any call but ``refactor`` after a failed factorization. Wrong sizes, rows out of range or repeated raise ValueError before CHOLMOD
    sees them.
    """

    METHODS = ("onepass", "cholmod")

    def __init__(self, k_ff: sp.spmatrix, rhs: np.ndarray | None = None,
                 method: str = "onepass"):
        if method not in self.METHODS:
            raise ValueError(f"update method {method!r}: one of {', '.join(self.METHODS)}")
        self.n = k_ff.shape[0]
        self.factorizations = 0
        self.updates = 0
        self._lib = shim()
        self._h = self._lib.tdem_new()
        if not self._h:
            raise NumericalError("CHOLMOD: out of memory for a new factor")
        self._rhs: np.ndarray | None = None
        self.rhs_version = 0           # counts the changes of the tracked rhs that go through here
        self._failed = False
        self._dest = (None, None)      # solution_into's last dest array and its address
        self.method = method
        self._check(self._lib.tdem_method(self._h, self.METHODS.index(method)), "method")
        self.threads = (2, False)      # back_threads' arguments: what the factor uses now
        setting = os.environ.get(SOLVER_THREADS_VAR, "").strip()
        if setting in ("1", "2"):
            self.back_threads(int(setting), any_load=setting == "2")
        self.refactor(k_ff)
        if rhs is not None:
            self.track(rhs)

    def __del__(self):
        self.free()

    def free(self) -> None:
        """Release the factor's memory (idempotent)."""
        if getattr(self, "_h", None):
            self._lib.tdem_free(self._h)
            self._h = None

    def _handle(self) -> int:
        if not self._h:
            raise ValueError("CHOLMOD factor used after free()")
        if self._failed:
            raise ValueError("CHOLMOD factor used after a failed factorization")
        return self._h

    def _check(self, code: int, what: str) -> None:
        """Raise on a shim or CHOLMOD failure; log a warning for CHOLMOD's other warnings."""
        if code == 0:
            return
        if code == NOT_POSDEF:
            raise NotPositiveDefinite("stiffness matrix is not positive definite (CHOLMOD: "
                                      f"{STATUS[code]}); a part of the lattice is not held by "
                                      "the supports")
        if code > 0:
            log.warning("CHOLMOD %s: %s", what, STATUS.get(code, f"status {code}"))
            return
        if code == BAD_ARG:
            raise ValueError(f"CHOLMOD {what}: {STATUS[code]}")
        raise NumericalError(f"CHOLMOD {what} failed: {STATUS.get(code, f'status {code}')}")

    def refactor(self, k_ff: sp.spmatrix) -> None:
        """Fresh factorization (the symbolic ordering is recomputed each time); a tracked
        right-hand side is forward-solved again."""
        if k_ff.shape != (self.n, self.n):
            raise ValueError(f"matrix of shape {k_ff.shape}, the factor is {self.n} x {self.n}")
        a = sp.csc_matrix(k_ff, dtype=np.float64)
        a.sort_indices()
        if a.nnz >= 2 ** 31:
            raise NumericalError(f"K_ff has {a.nnz} entries: beyond the 32-bit CHOLMOD interface")
        ap = np.ascontiguousarray(a.indptr, dtype=np.int32)     # no copy where int32 already
        ai = np.ascontiguousarray(a.indices, dtype=np.int32)
        ax = np.ascontiguousarray(a.data)
        self._failed = False
        code = self._lib.tdem_factorize(self._handle(), self.n, _ptr(ap), _ptr(ai), _ptr(ax))
        self._failed = code < 0 or code == NOT_POSDEF
        self._check(code, "factorization")
        self.factorizations += 1
        if self._rhs is not None:
            self._track()

    def track(self, rhs: np.ndarray) -> None:
        """Track ``rhs`` (a float64 (n,) array, held by reference): its forward solution is
        carried through every later update, ``delta`` changes of those calls are added to it,
        and ``solution()`` gives K^-1 rhs by the back solve alone. Who changes ``rhs`` in any
        other way calls ``track`` again (``rhs_version`` counts the changes made here and the
        calls of ``track``: a value computed from rhs holds while it stays the same)."""
        if not isinstance(rhs, np.ndarray) or rhs.dtype != np.float64 or \
                rhs.shape != (self.n,) or not rhs.flags.c_contiguous:
            raise ValueError(f"tracked right-hand side must be a contiguous float64 ({self.n},) "
                             f"array, got {getattr(rhs, 'dtype', type(rhs))} {np.shape(rhs)}")
        self._rhs = rhs
        self._track()

    def tracks(self, rhs: np.ndarray) -> bool:
        """Whether ``rhs`` is the very array this factor tracks."""
        return self._rhs is rhs

    def _track(self) -> None:
        self.rhs_version += 1
        self._check(self._lib.tdem_track(self._handle(), _ptr(self._rhs)), "forward solve")

    def solve(self, b: np.ndarray) -> np.ndarray:
        """K^-1 b, the full solve, for any b of shape (n,) or (n, k)."""
        b = np.asarray(b, dtype=np.float64)
        if b.ndim == 2:
            return np.column_stack([self.solve(col) for col in b.T]) if b.shape[1] else b.copy()
        b = _vector(b, self.n, "right-hand side")
        out = np.empty(self.n)
        self._check(self._lib.tdem_solve(self._handle(), _ptr(b), _ptr(out)), "solve")
        return out

    def _tracked_out(self, call, what: str) -> np.ndarray:
        """A fresh (n,) array filled by the shim's ``call(handle, out)`` on the tracked rhs."""
        if self._rhs is None:
            raise ValueError("no tracked right-hand side: call track(rhs) first")
        out = np.empty(self.n)
        self._check(call(self._handle(), _ptr(out)), what)
        return out

    def solution(self) -> np.ndarray:
        """K^-1 rhs for the tracked rhs: the back solve P' (D L')^-1 x only."""
        return self._tracked_out(self._lib.tdem_back, "back solve")

    def solution_into(self, out: np.ndarray, dest: np.ndarray) -> int:
        """``solution()`` written into ``out`` at the positions ``dest`` (out[dest] = K^-1 rhs;
        the rest of out as it was: a full displacement around its imposed values), in the same
        pass as the shim's permutation. Returns how many of the values are not finite.

        out: float64, 1-D, C-contiguous; dest: int32 (n,) of distinct positions in out (only
        their range is checked)."""
        if self._rhs is None:
            raise ValueError("no tracked right-hand side: call track(rhs) first")
        if not (isinstance(out, np.ndarray) and out.dtype == np.float64 and out.ndim == 1 and
                out.flags.c_contiguous and out.flags.writeable):
            raise ValueError("out must be a writeable contiguous 1-D float64 array")
        if not (isinstance(dest, np.ndarray) and dest.dtype == np.int32 and
                dest.shape == (self.n,) and dest.flags.c_contiguous):
            raise ValueError(f"dest must be a contiguous int32 array of {self.n} positions")
        bad = ctypes.c_int(0)
        if self._dest[0] is not dest:           # the caller's persistent index array: its address once
            self._dest = (dest, _ptr(dest))
        code = self._lib.tdem_back_into(self._handle(), _ptr(out), len(out), self._dest[1],
                                        ctypes.byref(bad))
        if code == BAD_ARG:
            raise ValueError(f"dest holds a position outside [0, {len(out)})")
        self._check(code, "back solve")
        return bad.value

    def solution_by_cholmod(self) -> np.ndarray:
        """``solution()`` by CHOLMOD's own back solve (cholmod_solve2, CHOLMOD_DLt): the
        reference that the shim's one- or two-thread back solve matches bitwise."""
        return self._tracked_out(self._lib.tdem_back_cholmod, "back solve")

    def forward(self) -> np.ndarray:
        """The tracked forward solution x = L^-1 P rhs (permuted ordering), a copy."""
        return self._tracked_out(self._lib.tdem_forward, "forward copy")

    def back_threads(self, threads: int, any_load: bool = False) -> None:
        """At most this many threads (1 or 2) for the back solve of ``solution()`` and the long
        paths of one-pass updates; 2 by default, used where L has BACK_PARALLEL_MIN entries (a
        path PATH_PARALLEL_MIN), the split pays and a core is free for the second thread (fewer
        runnable threads on the machine than cores), or whatever the load with ``any_load``.
        The first thread never waits on the second for more than one claimed unit of work: it
        does itself whatever the second has not claimed. Bitwise the same result either way."""
        if threads not in (1, 2):
            raise ValueError(f"back solve threads: 1 or 2, got {threads!r}")
        self._check(self._lib.tdem_back_threads(self._handle(), threads, int(any_load)),
                    "back threads")
        self.threads = (threads, bool(any_load))

    SIMD_LEVELS = ("scalar", "AVX2", "AVX-512")

    def simd(self, level: int = 2) -> int:
        """The one pass's row loop: 0 scalar, 1 AVX2 (4 rows at once), 2 AVX-512 (8 rows), or
        the widest below ``level`` that the CPU has (by default the widest it has); bitwise the
        same factor and forward solution at every level. Returns the level now used."""
        if level not in (0, 1, 2):
            raise ValueError(f"SIMD level: 0 (scalar), 1 (AVX2) or 2 (AVX-512), got {level!r}")
        return int(self._lib.tdem_simd(self._handle(), level))

    def batch_groups(self, groups: int) -> None:
        """At most ``groups`` (1-8) updates of ``downdate_many`` in one pass over the union of
        their paths; 1 (the default): one after another. On one solver thread the pass is the
        faster on the 3D lattices measured (docs/performance.md), but it never splits a path
        between two threads as a single update does. Bitwise the same factor either way."""
        if groups not in range(1, 9):
            raise ValueError(f"updates per batched pass: 1 to 8, got {groups!r}")
        self._check(self._lib.tdem_batch_groups(self._handle(), groups), "batch groups")

    def info(self) -> dict[str, int]:
        """n, the entries stored for L, whether it is supernodal and whether LL' (else LDL'),
        how many updates the one pass and CHOLMOD did, and the threads of the back solve
        (``back_threads``: 2 from BACK_PARALLEL_MIN entries of L where the split helps, 1 else,
        0 before the first back solve since the pattern of L last changed), and since then: the
        one-pass paths split between the two threads (``split_paths``: those of PATH_PARALLEL_MIN
        entries or more where the split pays, once that thread runs), the path columns whose
        share the second thread did (``helper_columns``; the first thread does whatever the
        second has not claimed in time, so this depends on the scheduler) and the jobs not given
        to the second thread because it was still leaving its last one (``helper_busy``) or
        because no core was free for it (``helper_loaded``); and the one pass's row loop
        (``simd``: 0 scalar, 1 AVX2, 2 AVX-512)."""
        h = self._handle()
        names = ("n", "l_entries", "is_super", "is_ll", "minor", "onepass_updates",
                 "cholmod_updates", "back_threads", "split_paths", "helper_columns", "helper_busy",
                 "helper_loaded", "simd")
        return {k: int(self._lib.tdem_info(h, w)) for w, k in enumerate(names) if k != "minor"}

    def _checked(self, rows: np.ndarray, c: np.ndarray, delta: np.ndarray | None) -> tuple:
        """(rows, C, delta) of an update as int64, float64 and float64 (or None) arrays, or a
        ValueError before anything changes (see ``_rank_update``)."""
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        c = np.asarray(c, dtype=np.float64)
        if rows.ndim != 1 or c.ndim != 2 or c.shape[0] != len(rows):
            raise ValueError(f"update of rows {rows.shape} with C {c.shape}: C needs one row per row")
        if len(rows) <= SMALL_ROWS:         # a beam's or a few beams' rows: a set, no sort
            listed = rows.tolist()
            bad = bool(listed) and (min(listed) < 0 or max(listed) >= self.n or
                                    len(set(listed)) != len(listed))
        else:
            srt = np.sort(rows)
            bad = srt[0] < 0 or srt[-1] >= self.n or bool((srt[1:] == srt[:-1]).any())
        if bad:
            raise ValueError(f"update rows must be distinct and in [0, {self.n}), got {rows.tolist()}")
        if delta is not None:
            if self._rhs is None:
                raise ValueError("a change of the right-hand side needs a tracked rhs (track)")
            delta = _vector(delta, len(rows), "change of the right-hand side")
        return rows, c, delta

    def _rank_update(self, rows: np.ndarray, c: np.ndarray, delta: np.ndarray | None,
                     update: bool) -> None:
        """K <- K +/- C C^T with C (m, r) on the distinct free rows ``rows`` (m,) (original
        ordering); ``delta`` (m,): the change of the tracked rhs on those rows, or None."""
        rows, c, delta = self._checked(rows, c, delta)
        if delta is not None:
            self._rhs[rows] += delta
            self.rhs_version += 1
        if len(rows) == 0 or c.shape[1] == 0:
            return
        r32, cf = rows.astype(np.int32), np.asfortranarray(c)
        code = self._lib.tdem_updown(self._handle(), int(update), len(rows), _ptr(r32),
                                     c.shape[1], _ptr(cf), None if delta is None else _ptr(delta))
        self._check(code, "update" if update else "downdate")
        self.updates += 1

    def _rank_updates(self, terms: list, update: bool) -> None:
        """K <- K +/- C_g C_g^T for each (rows, C, delta) of ``terms`` in turn (as
        ``_rank_update``; all checked before any is done), in one call of the shim: one by one,
        or with ``batch_groups`` above 1 in passes over the union of their paths where the one
        pass applies to them all; bitwise the same either way."""
        terms = [self._checked(*term) for term in terms]
        for rows, _, delta in terms:
            if delta is not None:
                self._rhs[rows] += delta
                self.rhs_version += 1
        kept = [t for t in terms if len(t[0]) and t[1].shape[1]]
        if not kept:
            return
        nrows = np.array([len(r) for r, _, _ in kept], dtype=np.int32)
        ncol = np.array([c.shape[1] for _, c, _ in kept], dtype=np.int32)
        rows = np.concatenate([r for r, _, _ in kept]).astype(np.int32)
        cs = np.concatenate([c.ravel(order="F") for _, c, _ in kept])
        db = None
        if any(d is not None for _, _, d in kept):
            db = np.concatenate([np.zeros(len(r)) if d is None else d for r, _, d in kept])
        code = self._lib.tdem_updown_many(self._handle(), int(update), len(kept), _ptr(nrows),
                                          _ptr(rows), _ptr(ncol), _ptr(cs),
                                          None if db is None else _ptr(db))
        self._check(code, "update" if update else "downdate")
        self.updates += len(kept)

    def downdate(self, rows: np.ndarray, c: np.ndarray, delta: np.ndarray | None = None) -> None:
        """K <- K - C C^T (see ``_rank_update``)."""
        self._rank_update(rows, c, delta, update=False)

    def update(self, rows: np.ndarray, c: np.ndarray, delta: np.ndarray | None = None) -> None:
        """K <- K + C C^T (see ``_rank_update``)."""
        self._rank_update(rows, c, delta, update=True)

    def downdate_many(self, terms: list) -> None:
        """K <- K - C C^T for each (rows, C, delta) of ``terms`` in turn, in one call (see
        ``_rank_updates``): bitwise ``downdate(rows, C, delta)`` for each in turn."""
        self._rank_updates(terms, update=False)

    def update_many(self, terms: list) -> None:
        """K <- K + C C^T for each (rows, C, delta) of ``terms`` in turn (``downdate_many``'s
        counterpart)."""
        self._rank_updates(terms, update=True)
