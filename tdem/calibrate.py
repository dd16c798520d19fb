"""Identification (MODEL.md section 7): alpha from nu by a 1D root find, then E_b by scaling."""
from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from .errors import TdemError
from .geometry import Solid
from .homogenize import homogenize
from .lattice import build_lattice
from .model import build_model
from .scene import Concrete, LatticeSpec

ALPHA_RANGE = (0.02, 5.0)


class _Sample:
    """A unit-box lattice used as the virtual specimen."""

    def __init__(self, dim: int, cells: int, seed: int):
        self.solid = Solid(dim, np.zeros(dim), np.ones(dim))
        self.lattice = build_lattice(LatticeSpec((cells,) * dim, 1.0), self.solid, seed=seed,
                                     file="calibrate")

    def measure(self, e_b: float, alpha: float) -> tuple[float, float]:
        """(mean E, mean nu) over the axes."""
        c = Concrete(E_b=e_b, alpha=alpha, eps_cr=1.0, theta_cr=1.0, nu_b=0.2)
        r = homogenize(build_model(self.lattice, c), self.solid)
        dim = self.lattice.dim
        return (float(np.mean([r[f"E_{a}"] for a in "xyz"[:dim]])),
                float(np.mean([r[f"nu_{a}"] for a in "xyz"[:dim]])))


def calibrate(dim: int, e_target: float, nu_target: float, cells: int, seed: int) -> dict:
    """E_b and alpha that give (e_target, nu_target) on a cells^dim unit sample."""
    sample = _Sample(dim, cells, seed)
    e_b0 = 1e9
    nu_of = {}

    def f(alpha):
        nu_of[alpha] = sample.measure(e_b0, alpha)
        return nu_of[alpha][1] - nu_target

    lo, hi = ALPHA_RANGE
    f_lo, f_hi = f(lo), f(hi)
    if f_lo * f_hi > 0:
        raise TdemError("calibrate", "--nu", f"out of reach: this lattice gives nu from "
                        f"{nu_of[hi][1]:.4f} to {nu_of[lo][1]:.4f} for alpha in {list(ALPHA_RANGE)}",
                        nu_target)
    alpha = brentq(f, lo, hi, xtol=1e-6, rtol=1e-10)
    e0 = nu_of[alpha][0] if alpha in nu_of else sample.measure(e_b0, alpha)[0]
    e_b = e_target * e_b0 / e0
    e, nu = sample.measure(e_b, alpha)
    return {"dim": dim, "cells": cells, "seed": seed, "E_b": e_b, "alpha": alpha, "E": e, "nu": nu}
