"""Identification (docs/model.md, section 7): alpha from nu by a 1D root find, then E_b by scaling."""
from __future__ import annotations

import dataclasses
import functools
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
from .fracture_test import fracture_cells, run_fracture
from .references import mc2010_crack_opening
from .scene import Concrete, LatticeSpec
from .testcache import cached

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
# The strength fit's own start: near the ratios the calibrated tables hold (theta_cr / eps_cr of
# scenes/concrete/: 86-113 in 2D, 173-196 in 3D), growing by factors of 2: 2-3 tests fewer
RATIO_FIRST, RATIO_FIRST_STEP = {2: 80.0, 3: 120.0}, 2.0
STRENGTH_CELLS = {2: 20, 3: 8}   # cells across the default strength prism (2n x n (x n))
# stop once the envelope falls below this fraction of the peak: tension runs on (its fracture
# energy is reported), compression only needs its peak
STRENGTH_DROP = {"tension": 0.3, "compression": 0.8}
STRENGTH_EVENTS = {2: 3000, 3: 8000}
# The ratio's root find stops at the first test whose f_c / f_t is within this share of the
# target: 0 in 2D (Brent's method to 1e-3 in log r: its tests take seconds); 1 % in 3D, whose
# tests take minutes and whose f_c / f_t under the saw-tooth jumps (C30 at 33 mm cells, three
# seeds: 12.99 at r = 290.6, 15.14 at 290.8), where Brent's refinement only closes on the jump.
RATIO_TOL = {2: 0.0, 3: 0.01}


class _Within(Exception):
    """A test within the root find's tolerance: its log r ends the search."""

    def __init__(self, log_r: float) -> None:
        super().__init__(log_r)
        self.log_r = log_r


class _Prism:
    """The virtual strength specimen: a (2n, n[, n])-cell prism of cell size h, per seed."""

    def __init__(self, dim: int, n: int, h: float, seeds: list[int], fracture: bool = False):
        self.dim, self.n, self.seeds = dim, n, seeds
        cells = (2 * n,) + (n,) * (dim - 1)
        self.samples = [prism_sample(dim, cells, h, seed) for seed in seeds]
        # the fracture-energy specimens of --GF (tdem.fracture_test), the same seeds
        self.fracture_samples = [prism_sample(dim, fracture_cells(dim, n), h, seed)
                                 for seed in seeds] if fracture else []

    def tests(self, concrete: Concrete, events: int, drops: dict | None = None,
              modes: tuple[str, ...] = ("tension", "compression")) -> list[tuple[dict, ...]]:
        """(tension, compression) strength summaries per seed, frictionless platens along x,
        each test stopped at ``drops[mode]`` (default STRENGTH_DROP) of its peak; ``modes``:
        the tests to run (in that order)."""
        from .material import run_strength
        drops = drops or STRENGTH_DROP
        out = []
        for solid, lat in self.samples:
            # the model is built once, and only for a mode the cache does not hold
            model = functools.cache(lambda lat=lat: build_model(lat, concrete, file="calibrate"))
            row = []
            for mode in modes:
                key = test_key(solid, lat, concrete, mode=mode, events=events, drop=drops[mode])
                row.append(cached("strength", key, lambda mode=mode, solid=solid: run_strength(
                    model(), solid, 0, mode, "frictionless", events, drops[mode])))
            out.append(tuple(row))
        return out

    def fracture(self, concrete: Concrete, opening: float, events: int) -> list[dict]:
        """The fracture-energy test (tdem.fracture_test.run_fracture) of each seed's specimen,
        its work of fracture read up to the imposed ``opening`` (m)."""
        return [cached("fracture", test_key(solid, lat, concrete, opening=opening, events=events),
                       lambda: run_fracture(build_model(lat, concrete, file="calibrate"), solid,
                                            opening, events))
                for solid, lat in self.fracture_samples]

    def brittle_energy(self, e_b: float, eps_cr: float) -> float:
        """The largest energy per facet area a brittle concrete beam of the prisms (and fracture
        specimens) dissipates, E_b eps_cr^2 l / 2 (the least saw-tooth G_F:
        tdem.model.softening_ratio)."""
        return max(float(e_b * eps_cr ** 2 * lat.beam_length.max() / 2)
                   for _, lat in self.samples + self.fracture_samples)


def test_key(solid: Solid, lat, concrete: Concrete, **test) -> dict:
    """A virtual test's inputs for tdem.testcache: the specimen (its box and nuclei), the
    concrete and the test's own settings."""
    return {"box": [solid.lo, solid.hi], "points": lat.points,
            "concrete": dataclasses.asdict(concrete), **test}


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


# The fracture energy fit (--GF): the energy is the work of fracture of the fracture-energy test
# (tdem.fracture_test: a short, wide box, read up to MC2010's w_c = 5 G_F / f_t), f_t that of the
# strength prism; every test with up to GF_EVENTS_FACTOR x the strength fit's events (every
# softening beam takes one event a tooth); the ratio and energy fits alternate up to GF_ROUNDS
# times, until the energy is within GF_TOL of the target. GF_DROP: the strength prism's tension
# run to separation (the envelope below 2 % of the peak), the energy measure the fit replaced
# (tools/validate/fracture_energy.py shows its tail beside the test's).
GF_DROP = 0.02
GF_EVENTS_FACTOR = 10
GF_ROUNDS = 3
GF_TOL = 0.03
GF_SPAN = 1e4                    # G_F searched from the least (brittle) beam energy to this x it
GF_INNER = 3                     # G_F tested inside the energy fit's bracket, besides its ends
GF_RATIO_STEP, GF_RATIO_SPAN = 2.0, 8.0   # the ratio's refit: from the last r by factors of 2, within 8x
# The refit's tolerance on f_c / f_t (RATIO_TOL's role, with the saw-tooth): in 3D half the 10 %
# band f_c is held to. Under the saw-tooth the 3D prisms' f_c / f_t over three seeds follows the
# failure path more than r (C30 at 33 mm cells, G_F 62.5 J/m^2 a facet: 12.52 at r = 147.6, 11.54
# at 169.8, 15.41 at 295.1; 12.99 at 290.6 and 15.14 at 290.8 with G_F 62.9): a root find finer
# than that scatter only chases it.
GF_RATIO_TOL = {2: 0.0, 3: 0.05}
FAILURES = ("strain", "traction")


class _StrengthFit:
    """The virtual tests of the strength fit at unit scale eps_cr = EPS0: f_t, f_c and the
    tension tests' fracture energy (means over the seeds) of r = theta_cr / eps_cr and the
    saw-tooth's G_F (None: brittle), cached."""

    EPS0 = 1e-4

    def __init__(self, prism: _Prism, e_b: float, alpha: float, events: int, drops: dict,
                 ft: float, fc: float, progress=None, gf: float | None = None,
                 make=None, label: str = "theta_cr / eps_cr", tol: float = 0.0):
        """``make(r, g, s)``: the concrete of ratio r, unit-scale G_F g and scale s (default
        the strain criterion's, eps_cr = s EPS0 and theta_cr = r eps_cr); ``label``: what r is
        (the progress lines, the errors and warnings); ``tol``: the ratio's root find stops at
        the first test whose f_c / f_t is within this share of the target (0: Brent's method to
        its end)."""
        self.prism, self.e_b, self.alpha, self.events, self.drops = prism, e_b, alpha, events, drops
        self.tol = tol
        self.ft, self.fc, self.progress, self.gf = ft, fc, progress, gf
        self.make, self.label = make, label
        self.cache: dict[tuple, tuple[float, float, float]] = {}
        self.energy_cache: dict[tuple, tuple[float, float]] = {}

    def concrete(self, r: float, g: float | None, s: float = 1.0) -> Concrete:
        if self.make is not None:
            return self.make(r, g, s)
        return Concrete(E_b=self.e_b, alpha=self.alpha, eps_cr=s * self.EPS0,
                        theta_cr=s * r * self.EPS0, nu_b=0.2,
                        G_F=None if g is None else s * s * g)

    def strengths(self, r: float, g: float | None = None) -> tuple[float, float, float]:
        """(f_t, f_c, fracture energy of the tension tests) at unit scale."""
        key = (r, g)
        if key not in self.cache:
            res = self.prism.tests(self.concrete(r, g), self.events, self.drops)
            self.cache[key] = tuple(float(np.mean([x[k]["peak_stress" if i < 2 else "fracture_energy"]
                                                   for x in res]))
                                    for i, k in ((0, 0), (1, 1), (2, 0)))
            t, c, w = self.cache[key]
            _tell(self.progress, f"strength test {len(self.cache)}: {self.label} = {r:.4g}"
                                 + (f", G_F {g:.4g} J/m^2" if g is not None else "") +
                                 f": f_t {t / 1e6:.4g} MPa, f_c {c / 1e6:.4g} MPa, f_c / f_t "
                                 f"{c / t:.4g} (target {self.fc / self.ft:.4g})")
        return self.cache[key]

    def tension(self, r: float, g: float) -> tuple[float, float]:
        """(f_t of the strength prisms' tension tests, work of fracture of the fracture-energy
        tests) at unit scale, both means over the seeds: the energy fit's. The tests read their
        work up to w_c = 5 gf / ft (MC2010) at the scale of f_t: displacements scale with f_t,
        so at unit scale up to w_c f_t(unit) / ft."""
        key = (r, g)
        if key not in self.energy_cache:
            if key in self.cache:
                t = self.cache[key][0]
            else:
                res = self.prism.tests(self.concrete(r, g), self.events, self.drops, ("tension",))
                t = float(np.mean([x[0]["peak_stress"] for x in res]))
            opening = mc2010_crack_opening(self.gf, self.ft) * t / self.ft
            res = self.prism.fracture(self.concrete(r, g), opening, self.events)
            self.energy_cache[key] = (t, float(np.mean([x["work_of_fracture"] for x in res])))
            t, w = self.energy_cache[key]
            _tell(self.progress, f"fracture test {len(self.energy_cache)}: G_F {g:.4g} J/m^2: "
                                 f"f_t {t / 1e6:.4g} MPa, work of fracture {w:.4g} J/m^2 (at "
                                 f"f_t's scale {w * (self.ft / t) ** 2:.4g})")
        return self.energy_cache[key]

    def ratio(self, g: float | None, start: float = RATIO_START, step: float = RATIO_STEP,
              span: tuple = RATIO_RANGE, tol: float | None = None) -> float:
        """r whose f_c / f_t is the target (Brent's method on log r, bracketed within span),
        or the first r tested within ``tol`` (default the fit's) of it."""
        target, tol = self.fc / self.ft, self.tol if tol is None else tol

        def excess(log_r):
            t, c, _ = self.strengths(float(np.exp(log_r)), g)
            if tol and abs(c / t / target - 1.0) <= tol:
                raise _Within(log_r)
            return c / t - target
        try:
            lo, hi = _bracket(excess, self.ft, self.fc, start, step, span, self.label)
            return float(np.exp(brentq(excess, lo, hi, xtol=1e-3)))
        except _Within as hit:
            return float(np.exp(hit.log_r))

    def energy(self, r: float, gf: float) -> float:
        """The saw-tooth G_F (unit scale) whose fracture tests dissipate gf at the scale that
        gives f_t: W / f_t^2 = gf / ft^2 (the scale s multiplies f_t by s and W by s^2). The
        energy of a softening lattice is a noisy function of G_F (a small change moves the
        post-peak path: one seed's energy jumps by half), so no root find on it: bracketed from
        the least G_F upward by factors of 4, the bracket's ends and GF_INNER points between are
        tested and log(W / f_t^2) is fitted by a line in log G_F (least squares over the
        points and seeds' means), solved for the target within the bracket."""
        target = gf / self.ft ** 2
        least = 1.001 * self.prism.brittle_energy(self.e_b, self.concrete(r, None).eps_cr)

        def excess(log_g):
            t, w = self.tension(r, float(np.exp(log_g)))
            return w / t ** 2 - target

        a = np.log(least)
        fa = excess(a)
        if fa > 0:
            t, w = self.tension(r, least)
            raise TdemError("command line", "--GF", "out of reach: at this cell size the lattice "
                            f"dissipates at least {w * (self.ft / t) ** 2:.4g} J/m^2 in tension "
                            "(its brittle beams' energy grows with the cell: a finer --cell "
                            "lowers it)", gf)
        while True:
            b = min(a + np.log(4.0), np.log(least * GF_SPAN))
            fb = excess(b)
            if fb >= 0:
                return self._energy_line(r, a, b, target)
            if b >= np.log(least * GF_SPAN):
                t, w = self.tension(r, float(np.exp(b)))
                raise TdemError("command line", "--GF", f"out of reach: this lattice dissipates at "
                                f"most {w * (self.ft / t) ** 2:.4g} J/m^2 in tension (G_F "
                                f"{GF_SPAN:g} x the least)", gf)
            a, fa = b, fb


    def _energy_line(self, r: float, a: float, b: float, target: float) -> float:
        """G_F on the line through log(W / f_t^2) against log G_F on [a, b] (logs) at the target;
        the tested point nearest the target where the line does not rise."""
        x = a + (b - a) * np.arange(GF_INNER + 2) / (GF_INNER + 1)
        y = np.array([np.log(w / t ** 2) for t, w in (self.tension(r, float(np.exp(v))) for v in x)])
        slope, icpt = np.polyfit(x, y, 1)
        if slope > 0:
            best = float(np.clip((np.log(target) - icpt) / slope, a, b))
        else:
            best = float(x[np.argmin(np.abs(y - np.log(target)))])
        _tell(self.progress, f"energy line: log(W / f_t^2) = {icpt:.4g} + {slope:.4g} log G_F over "
                             f"{len(x)} G_F from {np.exp(a):.4g} to {np.exp(b):.4g} J/m^2: G_F "
                             f"{np.exp(best):.4g} J/m^2")
        return float(np.exp(best))


def calibrate_strength(dim: int, e_target: float, nu_target: float, ft: float, fc: float,
                       h: float, n: int | None = None, seeds: int = 3, progress=None,
                       gf: float | None = None) -> dict:
    """All four parameters from E, nu, f_t and f_c at cell size h (m), docs/model.md, section 7;
    with ``gf`` (J/m^2) also the saw-tooth's G_F, so that the fracture-energy tests
    (tdem.fracture_test) dissipate gf.

    alpha from nu and E_b from E (homogenization of the prism); then the exact invariance of the
    criterion, P(s eps_cr, s theta_cr) giving every critical load factor times s, leaves one root
    find on the ratio r = theta_cr / eps_cr for f_c / f_t, and eps_cr = s eps_cr0 for f_t. The
    saw-tooth keeps that invariance when G_F scales with s^2 (each beam's ductility
    G_F / (E_b eps_cr^2 l / 2) stays): its G_F is then one root find on W / f_t^2 = gf / f_t^2
    (W the fracture-energy tests' work of fracture to w_c, f_t the strength prisms'),
    alternated with the ratio's root find (the
    saw-tooth changes f_c / f_t) until the energy is within GF_TOL.
    """
    n = n or STRENGTH_CELLS[dim]
    prism = _Prism(dim, n, h, list(range(1, seeds + 1)), fracture=gf is not None)
    e_b, alpha = _fit_elastic(prism, e_target, nu_target, progress)
    _tell(progress, f"elastic fit done: alpha = {alpha:.5g}, E_b = {e_b / 1e9:.5g} GPa")
    events = STRENGTH_EVENTS[dim] * (GF_EVENTS_FACTOR if gf is not None else 1)
    drops = STRENGTH_DROP
    fit = _StrengthFit(prism, e_b, alpha, events, drops, ft, fc, progress, gf, tol=RATIO_TOL[dim])
    r, g, warnings = fit.ratio(None, RATIO_FIRST[dim], RATIO_FIRST_STEP), None, []
    if gf is not None:
        r, g, warnings = fit_energy(fit, r)
    s = ft / fit.strengths(r, g)[0]
    fitted = fit.concrete(r, g, s)
    _tell(progress, f"strength fit done: eps_cr = {fitted.eps_cr:.4g}, theta_cr = "
                    f"{fitted.theta_cr:.4g}" + (f", G_F = {fitted.G_F:.4g} J/m^2" if g else "") +
                    "; final tests with the fitted values")
    out = _measured(prism, fitted, events, h, n, seeds, drops)
    if gf is not None:
        out.update(fracture_measured(prism, fitted, gf, ft, events))
    if warnings:
        out["warnings"] = warnings
    return out


def fit_energy(fit: _StrengthFit, r: float) -> tuple[float, float, list[str]]:
    """(r, unit-scale G_F, warnings) of the fracture energy fit from the brittle fit's ratio r:
    the energy fit (``fit.energy``) and the ratio's refit for f_c / f_t (``fit.ratio`` near r)
    alternate up to GF_ROUNDS times, until the energy is within GF_TOL of ``fit.gf``. Both fits
    hold at every scale s (strengths x s, G_F x s^2), so the scale for f_t comes after. Where
    the saw-tooth caps f_c / f_t, r stays and a warning says what f_c is."""
    gf, ft, fc, warnings = fit.gf, fit.ft, fit.fc, []
    name = fit.label.split(" / ")[0]
    tried, miss, rounds = None, 0.0, 0
    for k in range(GF_ROUNDS):
        rounds = k + 1
        g = fit.energy(r, gf)
        _tell(fit.progress, f"energy fit {k + 1}: G_F = {g:.4g} J/m^2 at unit scale; the ratio again")
        try:
            r = fit.ratio(g, start=r, step=GF_RATIO_STEP, span=(r / GF_RATIO_SPAN, r * GF_RATIO_SPAN),
                          tol=GF_RATIO_TOL[fit.prism.dim])
        except TdemError as exc:      # the saw-tooth caps f_c / f_t: keep r, say what f_c is
            t, c, _ = fit.strengths(r, g)
            warnings.append(f"--fc: with the saw-tooth of --GF {gf:g} J/m^2 this lattice gives "
                            f"f_c / f_t of {c / t:.3g} (target {fc / ft:.3g}) and f_c hardly "
                            f"follows {name} ({exc.message}); the table keeps the brittle fit's "
                            f"{fit.label}, and f_c is what `measured` says")
            break
        t, w = fit.tension(r, g)
        miss = w / t ** 2 * ft ** 2 / gf - 1.0
        if abs(miss) <= GF_TOL:
            break
        if (r, g) == tried:             # the refit moved nothing: another round repeats it
            break
        tried = (r, g)
    if not warnings and abs(miss) > GF_TOL:
        fits = f"{rounds} energy fit{'s' if rounds > 1 else ''}"
        warnings.append(f"--GF: after {fits} the fracture-energy tests of the fit's seeds "
                        f"dissipate {gf * (1 + miss):.4g} J/m^2, "
                        f"{100 * miss:+.1f} % of the target {gf:g} (tolerance "
                        f"{100 * GF_TOL:g} %): the energy line and the refit of {fit.label} "
                        "settled there; `fracture_energy` in the JSON is what the table gives")
    return r, g, warnings


def fracture_measured(prism: _Prism, fitted: Concrete, gf: float, ft: float, events: int) -> dict:
    """What a --GF fit adds to the measured values: G_F and its target, the fitted table's work
    of fracture on the fracture-energy tests up to MC2010's w_c = 5 gf / ft (mean, sd over the
    seeds; in place of the strength prism's) and the test's specimen, opening and seeds' work."""
    opening = mc2010_crack_opening(gf, ft)
    work = [x["work_of_fracture"] for x in prism.fracture(fitted, opening, events)]
    return {"G_F": fitted.G_F, "G_F_target": gf, "fracture_energy": _stats(work),
            "fracture_test": {"cells": list(fracture_cells(prism.dim, prism.n)), "opening": opening,
                              "per_seed": work}}


def _bracket(excess, ft: float, fc: float, start: float = RATIO_START,
             step_factor: float = RATIO_STEP, span: tuple = RATIO_RANGE,
             ratio: str = "theta_cr / eps_cr") -> tuple[float, float]:
    """log r bracketing the root of excess, grown from ``start`` by ``step_factor`` (RATIO_START,
    RATIO_STEP) within ``span`` (RATIO_RANGE); a target outside the reachable range is an exit-2
    error naming --fc and the ``ratio`` searched."""
    a = np.log(start)
    fa = excess(a)
    step = np.log(step_factor) * (1.0 if fa < 0 else -1.0)
    bounds = np.log(span)
    while True:
        b = float(np.clip(a + step, *bounds))
        fb = excess(b)
        if fa * fb <= 0:
            return (a, b) if a < b else (b, a)
        if b in bounds:
            reach = (fb + fc / ft) * ft
            side = "at most" if step > 0 else "at least"
            raise TdemError("command line", "--fc", f"out of reach: with f_t = {ft:.4g} Pa this model "
                            f"gives f_c {side} {reach:.4g} Pa ({ratio} = "
                            f"{np.exp(b):.4g}, the end of {[float(f'{x:.4g}') for x in span]})", fc)
        a, fa = b, fb


def _measured(prism: _Prism, c: Concrete, events: int, h: float, n: int, seeds: int,
              drops: dict | None = None) -> dict:
    """The fitted values with E, nu, f_t, f_c and G_F measured with them (mean, sd over seeds),
    the criterion ("strain": the paper's) and, where it is tested at every step, the seconds."""
    res = prism.tests(c, events, drops)
    tension = [t for t, _ in res]
    compression = [k for _, k in res]
    return {"dim": prism.dim, "cell": h, "cells": n, "seeds": seeds, "failure": "strain",
            "E_b": c.E_b, "alpha": c.alpha, "eps_cr": c.eps_cr, "theta_cr": c.theta_cr, "nu_b": c.nu_b,
            "E": _stats([t["E"] for t in tension]), "nu": _stats([t["nu"] for t in tension]),
            "f_t": _stats([t["peak_stress"] for t in tension]),
            "f_c": _stats([k["peak_stress"] for k in compression]),
            "fracture_energy": _stats([t["fracture_energy"] for t in tension]),
            "events": {"tension": _stats([t["events"] for t in tension]),
                       "compression": _stats([k["events"] for k in compression])}}


# ---------------------------------------------------------------- the command's fit and guards
RATIO_BAND = (6.0, 20.0)      # f_c / f_t of normal concretes (MC2010: about 8-16 from C12 to C90)
SPREAD_LIMIT = 0.15           # the seeds' sd of f_c over its mean beyond which the fit warns
TRACTION_KEYS = ("sigma_t", "cohesion", "mu", "sigma_c")   # the facet law's keys of a table


def fit(dim: int, e_target: float, nu_target: float, ft: float, fc: float, h: float,
        n: int | None = None, seeds: int = 3, progress=None, gf: float | None = None) -> dict:
    """``tdem calibrate --ft --fc``'s fit for the paper's criterion (``failure = "strain"``):
    calibrate_strength, with ``gf`` also the saw-tooth's G_F (the facet law's identification is
    tdem.traction_fit.identify)."""
    return {**calibrate_strength(dim, e_target, nu_target, ft, fc, h, n, seeds, progress, gf),
            "failure": "strain"}


def ratio_warning(ft: float, fc: float) -> str | None:
    """A warning when f_c / f_t lies outside RATIO_BAND: the lattice fits it, but no normal
    concrete has it (a typing error, or units)."""
    lo, hi = RATIO_BAND
    if lo <= fc / ft <= hi:
        return None
    return (f"--fc / --ft = {fc / ft:.3g} is outside {lo:g}-{hi:g}, the ratio of normal concretes "
            "(check the values and their units, Pa)")


def spread_warning(result: dict) -> str | None:
    """A warning when the seeds' sd of f_c exceeds SPREAD_LIMIT of its mean: the fitted values
    then depend on the seeds (more --seeds, or a larger prism, --cells)."""
    f_c = result.get("f_c", {})
    if not f_c.get("sd") or not f_c.get("mean"):
        return None
    spread = f_c["sd"] / f_c["mean"]
    if spread <= SPREAD_LIMIT:
        return None
    return (f"the seeds' f_c scatter by {100 * spread:.0f} % (sd over mean, more than "
            f"{100 * SPREAD_LIMIT:.0f} %): the fit depends on the seeds; give more --seeds or a "
            "larger prism (--cells)")


# The first line of every file `tdem calibrate -o` writes (the command that wrote it follows): with
# a TOML body of one [concrete] table, what makes a file an earlier calibrate output that -o may
# replace without --overwrite.
OUTPUT_HEADER = "# tdem calibrate"
MAX_OUTPUT_BYTES = 64 * 1024       # a calibrate output is under 1 kB; a larger file is something else


def concrete_toml(result: dict, source: str) -> str:
    """One complete [concrete] table for a scene, with where the numbers come from: ``source``
    is the command line, ``tdem calibrate ...`` (the first line, OUTPUT_HEADER and its flags)."""
    keys = ("E_b", "alpha", "eps_cr", "theta_cr", "nu_b") + (("G_F",) if result.get("G_F") else ())
    lines = [f"# {source}",
             f"# measured: E {result['E']['mean']:.4g} Pa, nu {result['nu']['mean']:.4g}, "
             f"f_t {result['f_t']['mean']:.4g} Pa, f_c {result['f_c']['mean']:.4g} Pa"
             + _energy_note(result) + f" (mean of {result['seeds']} seeds, cell "
             f"{result['cell']} m, {result.get('seconds', 0.0):.0f} s)",
             "[concrete]"] + [f"{k} = {float(result[k])!r}" + _holds_for(k, result) for k in keys]
    lines += [f'failure = "{result.get("failure", "strain")}"']
    lines += [f"{k} = {float(result[k])!r}" for k in TRACTION_KEYS if k in result]
    lines += [f"rings = {int(result['rings'])}"] if "rings" in result else []
    lines += [f"cell = {float(result['cell'])!r}   # m: the grid cell size the table holds for"]
    return "\n".join(lines) + "\n"


def _energy_note(result: dict) -> str:
    """The header's fracture energy: the fracture-energy test's work with --GF, the strength
    prism's tension test's for the strain criterion; none for the facet law without --GF (its
    prism test runs on along the bridging tail: that energy is no G_F)."""
    if result.get("failure", "strain") != "strain" and "fracture_test" not in result:
        return ""
    return f", G_F {result['fracture_energy']['mean']:.4g} J/m^2"


def _holds_for(key: str, result: dict) -> str:
    """The comment after a --GF table's G_F: what it holds for."""
    if key != "G_F" or "G_F_target" not in result:
        return ""
    return (f"   # J/m^2 per facet, fitted for a work of fracture of {result['G_F_target']:g} J/m^2 "
            f"at cell = {result['cell']:g} m")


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
