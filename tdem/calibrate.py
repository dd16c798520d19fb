"""Identification (docs/model.md, section 7): alpha from nu by a 1D root find, then E_b by scaling."""
from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from .errors import TdemError
from .geometry import Solid
from .homogenize import homogenize
from .lattice import build_lattice
from .model import build_model
from .scene import Concrete, LatticeSpec

ALPHA_RANGE = (0.02, 5.0)
MAX_SEEDS = 1000                 # specimens of one fit (--seeds)
# Memory of one specimen's lattice per cell (a 128^2 lattice 6 MB, a 15^3 one 4.6 MB: 380 and
# 1,400 bytes per cell), held for every seed during the fit
SAMPLE_BYTES_PER_CELL = {2: 0.5e3, 3: 2e3}


class _Sample:
    """Unit-box lattices (one per seed) used as the virtual specimen."""

    def __init__(self, dim: int, cells: int, seeds: list[int]):
        self.solid = Solid(dim, np.zeros(dim), np.ones(dim))
        self.lattices = [build_lattice(LatticeSpec((cells,) * dim, 1.0), self.solid, seed=seed,
                                       file="calibrate") for seed in seeds]

    def measure(self, e_b: float, alpha: float) -> np.ndarray:
        """(E, nu) of each seed's lattice, (seeds, 2), each the mean over the axes."""
        c = Concrete(E_b=e_b, alpha=alpha, eps_cr=1.0, theta_cr=1.0, nu_b=0.2)
        out = []
        for lat in self.lattices:
            r = homogenize(build_model(lat, c), self.solid)
            out.append([np.mean([r[f"E_{a}"] for a in "xyz"[:lat.dim]]),
                        np.mean([r[f"nu_{a}"] for a in "xyz"[:lat.dim]])])
        return np.array(out)


def _tell(progress, text: str) -> None:
    if progress is not None:
        progress(text)


def calibrate(dim: int, e_target: float, nu_target: float, cells: int, seeds: list[int],
              progress=None) -> dict:
    """E_b and alpha that give (e_target, nu_target) as the mean over the seeds' cells^dim unit
    samples; E and nu measured with them (mean and sample sd over the seeds). ``progress``:
    called with one line of text after each virtual test."""
    sample = _Sample(dim, cells, list(seeds))
    e_b0 = 1e9
    nu_of = {}

    def f(alpha):
        nu_of[alpha] = sample.measure(e_b0, alpha).mean(axis=0)
        _tell(progress, f"elastic fit: alpha = {alpha:.5g}: nu = {nu_of[alpha][1]:.4f} "
                        f"(target {nu_target:g})")
        return nu_of[alpha][1] - nu_target

    lo, hi = ALPHA_RANGE
    f_lo, f_hi = f(lo), f(hi)
    if f_lo * f_hi > 0:
        raise TdemError("command line", "--nu", f"out of reach: this lattice gives nu from "
                        f"{nu_of[hi][1]:.4f} to {nu_of[lo][1]:.4f} for alpha in {list(ALPHA_RANGE)}",
                        nu_target)
    alpha = brentq(f, lo, hi, xtol=1e-6, rtol=1e-10)
    e0 = nu_of[alpha][0] if alpha in nu_of else sample.measure(e_b0, alpha).mean(axis=0)[0]
    e_b = e_target * e_b0 / e0
    measured = sample.measure(e_b, alpha)
    return {"dim": dim, "cells": cells, "seeds": len(seeds), "seed_numbers": list(seeds),
            "E_b": e_b, "alpha": alpha,
            "E": _stats(measured[:, 0]), "nu": _stats(measured[:, 1])}


# ---------------------------------------------------------------- strengths (eps_cr, theta_cr)
RATIO_RANGE = (0.25, 4000.0)     # theta_cr / eps_cr searched
RATIO_START, RATIO_STEP = 10.0, 4.0   # the bracket grows from 10 by factors of 4
STRENGTH_CELLS = {2: 20, 3: 8}   # cells across the default strength prism (2n x n (x n))
# stop once the envelope falls below this fraction of the peak: tension runs on (its fracture
# energy is reported), compression only needs its peak
STRENGTH_DROP = {"tension": 0.3, "compression": 0.8}
STRENGTH_EVENTS = {2: 3000, 3: 8000}


class _Prism:
    """The virtual strength specimen: a (2n, n[, n])-cell prism of cell size h, per seed."""

    def __init__(self, dim: int, n: int, h: float, seeds: list[int]):
        self.dim, self.seeds = dim, seeds
        cells = (2 * n,) + (n,) * (dim - 1)
        self.samples = [prism_sample(dim, cells, h, seed) for seed in seeds]

    def tests(self, concrete: Concrete, events: int) -> list[tuple[dict, dict]]:
        """(tension, compression) strength summaries per seed, frictionless platens along x."""
        from .material import run_strength
        out = []
        for solid, lat in self.samples:
            model = build_model(lat, concrete)
            out.append(tuple(run_strength(model, solid, 0, mode, "frictionless", events,
                                          STRENGTH_DROP[mode]) for mode in ("tension", "compression")))
        return out


def prism_sample(dim: int, cells: tuple[int, ...], h: float, seed: int) -> tuple[Solid, object]:
    """(solid, lattice) of a box of ``cells`` grid cells of size h (m), randomness 1."""
    solid = Solid(dim, np.zeros(dim), np.array(cells, dtype=float) * h)
    return solid, build_lattice(LatticeSpec(tuple(cells), 1.0), solid, seed=seed, file="calibrate")


def _stats(values) -> dict:
    v = np.asarray(values, float)
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if len(v) > 1 else None}   # as sweep.json


def _fit_elastic(prism: _Prism, e_target: float, nu_target: float,
                 progress=None) -> tuple[float, float]:
    """alpha from nu (root find), then E_b by scaling: the intact prisms in tension along x with
    frictionless platens, the test that then measures E and nu (mean over the seeds)."""
    from .material import elastic_constants, uniaxial_setup
    e_b0 = 1e9

    def measure(alpha):
        c = Concrete(E_b=e_b0, alpha=alpha, eps_cr=1.0, theta_cr=1.0, nu_b=0.2)
        en = [elastic_constants(m, uniaxial_setup(m, solid, 0, "tension", "frictionless"))
              for m, solid in ((build_model(lat, c), solid) for solid, lat in prism.samples)]
        got = tuple(np.mean(en, axis=0))
        _tell(progress, f"elastic fit: alpha = {alpha:.5g}: nu = {got[1]:.4f} (target {nu_target:g})")
        return got

    lo, hi = ALPHA_RANGE
    nu_lo, nu_hi = measure(lo)[1], measure(hi)[1]
    if (nu_lo - nu_target) * (nu_hi - nu_target) > 0:
        raise TdemError("command line", "--nu", f"out of reach: this lattice gives nu from {nu_hi:.4f} "
                        f"to {nu_lo:.4f} for alpha in {list(ALPHA_RANGE)}", nu_target)
    alpha = brentq(lambda a: measure(a)[1] - nu_target, lo, hi, xtol=1e-6, rtol=1e-10)
    return float(e_target * e_b0 / measure(alpha)[0]), float(alpha)


def calibrate_strength(dim: int, e_target: float, nu_target: float, ft: float, fc: float,
                       h: float, n: int | None = None, seeds: int = 3, progress=None) -> dict:
    """All four parameters from E, nu, f_t and f_c at cell size h (m), docs/model.md, section 7.

    alpha from nu and E_b from E (homogenization of the prism); then the exact invariance of the
    criterion, P(s eps_cr, s theta_cr) giving every critical load factor times s, leaves one root
    find on the ratio r = theta_cr / eps_cr for f_c / f_t, and eps_cr = s eps_cr0 for f_t.
    """
    n = n or STRENGTH_CELLS[dim]
    prism = _Prism(dim, n, h, list(range(1, seeds + 1)))
    e_b, alpha = _fit_elastic(prism, e_target, nu_target, progress)
    _tell(progress, f"elastic fit done: alpha = {alpha:.5g}, E_b = {e_b / 1e9:.5g} GPa")
    events = STRENGTH_EVENTS[dim]
    eps0 = 1e-4
    cache: dict[float, tuple[float, float]] = {}

    def strengths(r):
        if r not in cache:
            c = Concrete(E_b=e_b, alpha=alpha, eps_cr=eps0, theta_cr=r * eps0, nu_b=0.2)
            res = prism.tests(c, events)
            cache[r] = (float(np.mean([t["peak_stress"] for t, _ in res])),
                        float(np.mean([k["peak_stress"] for _, k in res])))
            t, c = cache[r]
            _tell(progress, f"strength test {len(cache)}: theta_cr / eps_cr = {r:.4g}: f_t "
                            f"{t / 1e6:.4g} MPa, f_c {c / 1e6:.4g} MPa, f_c / f_t {c / t:.4g} "
                            f"(target {fc / ft:.4g})")
        return cache[r]

    target = fc / ft

    def excess(log_r):
        t, c = strengths(float(np.exp(log_r)))
        return c / t - target

    lo, hi = _bracket(excess, ft, fc)
    r = float(np.exp(brentq(excess, lo, hi, xtol=1e-3)))
    s = ft / strengths(r)[0]
    fitted = Concrete(E_b=e_b, alpha=alpha, eps_cr=s * eps0, theta_cr=s * r * eps0, nu_b=0.2)
    _tell(progress, f"strength fit done: eps_cr = {fitted.eps_cr:.4g}, theta_cr = "
                    f"{fitted.theta_cr:.4g}; final tests with the fitted values")
    return _measured(prism, fitted, events, h, n, seeds)


def _bracket(excess, ft: float, fc: float) -> tuple[float, float]:
    """log r bracketing the root of excess, grown from RATIO_START by RATIO_STEP within
    RATIO_RANGE; a target outside the reachable range is an exit-2 error naming --fc."""
    a = np.log(RATIO_START)
    fa = excess(a)
    step = np.log(RATIO_STEP) * (1.0 if fa < 0 else -1.0)
    bounds = np.log(RATIO_RANGE)
    while True:
        b = float(np.clip(a + step, *bounds))
        fb = excess(b)
        if fa * fb <= 0:
            return (a, b) if a < b else (b, a)
        if b in bounds:
            reach = (fb + fc / ft) * ft
            side = "at most" if step > 0 else "at least"
            raise TdemError("command line", "--fc", f"out of reach: with f_t = {ft:.4g} Pa this model "
                            f"gives f_c {side} {reach:.4g} Pa (theta_cr / eps_cr = "
                            f"{np.exp(b):.4g}, the end of {list(RATIO_RANGE)})", fc)
        a, fa = b, fb


def _measured(prism: _Prism, c: Concrete, events: int, h: float, n: int, seeds: int) -> dict:
    """The fitted values with E, nu, f_t, f_c and G_F measured with them (mean, sd over seeds)."""
    res = prism.tests(c, events)
    tension = [t for t, _ in res]
    compression = [k for _, k in res]
    return {"dim": prism.dim, "cell": h, "cells": n, "seeds": seeds,
            "E_b": c.E_b, "alpha": c.alpha, "eps_cr": c.eps_cr, "theta_cr": c.theta_cr, "nu_b": c.nu_b,
            "E": _stats([t["E"] for t in tension]), "nu": _stats([t["nu"] for t in tension]),
            "f_t": _stats([t["peak_stress"] for t in tension]),
            "f_c": _stats([k["peak_stress"] for k in compression]),
            "fracture_energy": _stats([t["fracture_energy"] for t in tension]),
            "events": {"tension": _stats([t["events"] for t in tension]),
                       "compression": _stats([k["events"] for k in compression])}}


# The first line of every file `tdem calibrate -o` writes (the command that wrote it follows): with
# a TOML body of one [concrete] table, what makes a file an earlier calibrate output that -o may
# replace without --overwrite.
OUTPUT_HEADER = "# tdem calibrate"
MAX_OUTPUT_BYTES = 64 * 1024       # a calibrate output is under 1 kB; a larger file is something else


def concrete_toml(result: dict, source: str) -> str:
    """One complete [concrete] table for a scene, with where the numbers come from: ``source``
    is the command line, ``tdem calibrate ...`` (the first line, OUTPUT_HEADER and its flags)."""
    keys = ("E_b", "alpha", "eps_cr", "theta_cr", "nu_b")
    lines = [f"# {source}",
             f"# measured: E {result['E']['mean']:.4g} Pa, nu {result['nu']['mean']:.4g}, "
             f"f_t {result['f_t']['mean']:.4g} Pa, f_c {result['f_c']['mean']:.4g} Pa, "
             f"G_F {result['fracture_energy']['mean']:.4g} J/m^2 (mean of {result['seeds']} seeds, cell "
             f"{result['cell']} m, {result.get('seconds', 0.0):.0f} s)",
             "[concrete]"] + [f"{k} = {float(result[k])!r}" for k in keys]
    return "\n".join(lines) + "\n"


def is_calibrate_output(path: str | Path) -> bool:
    """Whether ``path`` is a regular file that `tdem calibrate -o` wrote: its first line starts
    with OUTPUT_HEADER and it holds one [concrete] table and nothing else. Links, devices, FIFOs
    and large files are not (nothing but a regular file is opened)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return False
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_OUTPUT_BYTES:
            return False
        text = os.read(fd, MAX_OUTPUT_BYTES + 1).decode("utf-8")
        return (text.startswith(OUTPUT_HEADER + " ")
                and set(tomllib.loads(text)) == {"concrete"})
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False
    finally:
        os.close(fd)
