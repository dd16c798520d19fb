"""The CHOLMOD factor of the free-free stiffness: factor, solve, rank-k up/downdates, refactor."""
from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
from sksparse.cholmod import CholmodNotPositiveDefiniteError, cholesky

from .errors import NumericalError

log = logging.getLogger(__name__)


def low_rank_factor(ke: np.ndarray, tol: float = 1e-13) -> np.ndarray:
    """C with C C^T = K_e for a symmetric positive semi-definite element matrix (m, m).

    Returns (m, r), r = numerical rank (3 in 2D, 6 in 3D for a beam).
    """
    w, v = np.linalg.eigh(ke)
    keep = w > tol * max(w[-1], 1e-300)
    return v[:, keep] * np.sqrt(w[keep])


class Factor:
    """Sparse Cholesky factor of K_ff (n x n, SPD), kept current under beam removals."""

    def __init__(self, k_ff: sp.csc_matrix):
        self.n = k_ff.shape[0]
        self.factorizations = 0
        self.updates = 0
        self._factor = None
        self.refactor(k_ff)

    def refactor(self, k_ff: sp.csc_matrix) -> None:
        """Fresh factorization (the same symbolic ordering is recomputed each time)."""
        try:
            self._factor = cholesky(sp.csc_matrix(k_ff))
        except CholmodNotPositiveDefiniteError as exc:
            raise NumericalError(f"stiffness matrix is not positive definite ({exc}); "
                                 "a part of the lattice is not held by the supports") from None
        self.factorizations += 1

    def solve(self, b: np.ndarray) -> np.ndarray:
        return self._factor(b)

    def _rank_update(self, rows: np.ndarray, c: np.ndarray, subtract: bool) -> None:
        """K <- K -/+ C C^T with C given on the free rows ``rows`` (original ordering)."""
        if len(rows) == 0 or c.shape[1] == 0:
            return
        cols = np.repeat(np.arange(c.shape[1]), len(rows))
        mat = sp.csc_matrix((c.T.ravel(), (np.tile(rows, c.shape[1]), cols)),
                            shape=(self.n, c.shape[1]))
        self._factor.update_inplace(mat, subtract=subtract)
        self.updates += 1

    def downdate(self, rows: np.ndarray, c: np.ndarray) -> None:
        self._rank_update(rows, c, subtract=True)

    def update(self, rows: np.ndarray, c: np.ndarray) -> None:
        self._rank_update(rows, c, subtract=False)
