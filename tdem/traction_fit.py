"""Identification of the facet-traction law (tdem.traction) from f_t, f_c and the equibiaxial
compressive strength: ``tdem calibrate ... --failure traction [--fc2c]``."""
import numpy as np
from scipy.optimize import brentq

from .calibrate import (GF_EVENTS_FACTOR, STRENGTH_CELLS, STRENGTH_DROP, STRENGTH_EVENTS, _bracket,
                        _fit_elastic, _measured, _Prism, _StrengthFit, _tell, fit_energy,
                        fracture_measured)
from .calibrate import concrete_toml as strain_toml
from .errors import TdemError
from .facet_law import CAP_RATIO, FRICTION, RINGS, cap_cohesion
from .scene import Concrete
from .testcache import cached

# ------------------------------------------------------------------ identification
CAP_RANGE = (2.0, 400.0)        # sigma_c / sigma_t searched
CAP_START, CAP_STEP = CAP_RATIO, 1.6
BIAXIAL_TOL = 0.02              # the cap's fit stops once the lattice's f_c2c / f_c is this close
BIAXIAL_ROUNDS = 4              # cap ratios tried at most (the best one is kept)
BIAXIAL_SLOPE = 0.5             # d log(f_c2c / f_c) / d log(cap ratio), the first step's guess
CAP_OVER_RANGE = (1.0, 4.0)     # the cap's ratio to the cohesive-frictional branch's f_c searched
# The first cap ratio K tried is CAP_OVER_START[dim] x the target f_c2c / f_c: in 2D the target
# itself; the 3D lattice needs a cap about 1.6-1.7 x the target (C30 fitted at 10 and 33 mm cells:
# K = 1.97 and about 1.85 for the target 1.17, with f_c2c / f_c 0.98 at K = 1.17 on both).
CAP_OVER_START = {2: 1.0, 3: 1.6}
# The root find on k for f_c / f_t. With RATIO_TOL[dim] = 0 (2D, whose tests take seconds) a
# bracket (calibrate._bracket) and Brent's method to 1e-3 in log k; with a tolerance (3D) the
# log-log secant of loglog_root, which stops at the first k whose f_c / f_t is within the
# tolerance of the target: on three seeds of the 3D prisms at 33 mm cells f_c / f_t is not
# monotone in k at the 1 % level (tests 0.05-0.5 % apart in k differ by up to 1 %, not always in
# k's order), so Brent's method dithered there for 3-5 tests of 30-90 s each.
RATIO_TOL = {2: 0.0, 3: 0.01}
RATIO_EVALS = 8                 # tests of the log-log secant at most (the best one is kept)
RATIO_SLOPE = 1.0               # d log(f_c / f_t) / d log k, the first step's guess (measured 0.9-1.1)
RATIO_XTOL = 1e-3               # log k: two tests closer than this are one (the noise floor)


def loglog_root(ratio, target: float, start: float, span: tuple, tol: float,
                slope: float = RATIO_SLOPE, step_factor: float = CAP_STEP,
                evals: int = RATIO_EVALS) -> tuple[float, float, float]:
    """x in ``span`` with ratio(x) within ``tol`` of ``target`` (|ratio / target - 1| <= tol),
    for a ratio that rises with x and is noisy at about the tolerance's level: secant steps
    on the log-log line through the two tested points nearest the target on either side once
    they bracket it, before that from the last point with the slope of the last two (``slope``
    at first, or where theirs is below a tenth of it), each step at most ``step_factor``.
    Stops at the first point within ``tol``, after ``evals`` tests, or when the bracket is
    narrower than RATIO_XTOL in log x; returns (x, ratio(x), slope) of the tested point nearest
    the target in log ratio, with the log-log slope of the bracket or last pair (the next root
    find's first guess). A target beyond ratio at an end of ``span`` raises ValueError naming
    that end and its ratio."""
    lt, lo_b, hi_b = np.log(target), np.log(span[0]), np.log(span[1])
    pts: list[tuple[float, float, float]] = []      # (log x, log ratio, ratio)
    x, last_slope = float(np.clip(np.log(start), lo_b, hi_b)), slope
    for _ in range(evals):
        got = float(ratio(float(np.exp(x))))
        y = float(np.log(got))
        pts.append((x, y, got))
        if abs(np.exp(y - lt) - 1.0) <= tol:
            break
        below = [p for p in pts if p[1] < lt]
        above = [p for p in pts if p[1] > lt]
        if below and above:                         # bracketed: the log-log line through it
            a, b = max(below, key=lambda p: p[1]), min(above, key=lambda p: p[1])
            if abs(b[0] - a[0]) < RATIO_XTOL:
                break
            s = (b[1] - a[1]) / (b[0] - a[0])
            last_slope = s if s > 0.1 * slope else last_slope
            nxt = a[0] + (lt - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            if min(abs(nxt - p[0]) for p in pts) < RATIO_XTOL / 2:
                break
        else:
            if len(pts) > 1 and pts[-1][0] != pts[-2][0]:
                s = (pts[-1][1] - pts[-2][1]) / (pts[-1][0] - pts[-2][0])
                last_slope = s if s > 0.1 * slope else slope
            step = float(np.clip((lt - y) / last_slope, -np.log(step_factor), np.log(step_factor)))
            nxt = float(np.clip(x + step, lo_b, hi_b))
            if nxt == x:                            # at an end of the span, still short
                raise ValueError(float(np.exp(x)), got)
        x = float(nxt)
    bx, _, got = min(pts, key=lambda p: abs(p[1] - lt))
    return float(np.exp(bx)), got, float(last_slope)




def identify(dim: int, e_target: float, nu_target: float, ft: float, fc: float, h: float,
             n: int | None = None, seeds: int = 3, progress=None, rings: int = RINGS,
             fc2c: float | None = None, gf: float | None = None, tol: float | None = None,
             mu: float = FRICTION) -> dict:
    """The facet law's strengths from f_t, f_c and the equibiaxial strength f_c2c on the virtual
    specimens of tdem.calibrate (``tdem calibrate ... --failure traction [--fc2c]``), with
    the friction ``mu`` (FRICTION by default) and ``rings`` held; f_c2c defaults to fib Model
    Code 2010's (5.1.5.1, tdem.references.mc2010_biaxial_ratio).

    alpha and E_b as for the strain criterion (calibrate._fit_elastic). The surface has two
    shapes to fit: k = sigma_c / sigma_t (the cap against the tensile cut-off) and
    K = sigma_c / f_s, the cap over the uniaxial strength f_s = 2 c / (sqrt(1 + mu^2) - mu) of
    the cohesive-frictional branch alone (cap_cohesion(sigma_c / K, mu)). Under uniaxial
    compression the facets see shear, under equibiaxial compression (in 2D) none: K sets the
    ratio of the two strengths, k then f_c / f_t. Every branch is homogeneous of degree one in
    the strengths, so scaling them by s scales f_t, f_c and f_c2c by s and leaves both ratios:
    for each K a root find on k for f_c / f_t (on the 2n x n [x n] prisms), then the ratio of
    equibiaxial to uniaxial strength on the n x n [x n] boxes of the same seeds, a secant on
    log K for f_c2c / f_c, and last sigma_t = s sigma_t0 for f_t (as calibrate_strength does
    with theta_cr / eps_cr). The validation tests (splitting, bending, the cube, Kupfer's
    biaxial tests) are not used. ``tol``: the root find's tolerance on f_c / f_t (default
    RATIO_TOL[dim]; 0: Brent's method to 1e-3 in log k).

    With ``gf`` (J/m^2) also the saw-tooth's G_F, as calibrate_strength fits it for the strain
    criterion (calibrate.fit_energy): the strengths scale with s and G_F with s^2, so the energy
    fit and the refit of k for f_c / f_t alternate at unit scale, the cap ratio K held at the
    brittle fit's; f_c2c / f_c is measured again with the saw-tooth.
    """
    from .calibrate import prism_sample, test_key
    from .material import run_equibiaxial, run_strength
    from .model import build_model
    from .references import mc2010_biaxial_ratio
    n = n or STRENGTH_CELLS[dim]
    seed_list = list(range(1, seeds + 1))
    prism = _Prism(dim, n, h, seed_list, fracture=gf is not None)
    boxes = [prism_sample(dim, (n,) * dim, h, seed) for seed in seed_list]
    target = fc2c / fc if fc2c is not None else mc2010_biaxial_ratio(fc)
    tol = RATIO_TOL[dim] if tol is None else tol
    k_slope = [RATIO_SLOPE]                     # the last root find's log-log slope
    misses: dict[float, str] = {}               # cap: its root find on k ended outside tol
    e_b, alpha = _fit_elastic(prism, e_target, nu_target, progress)
    _tell(progress, f"elastic fit done: alpha = {alpha:.5g}, E_b = {e_b / 1e9:.5g} GPa")
    events = STRENGTH_EVENTS[dim] * (GF_EVENTS_FACTOR if gf is not None else 1)
    st0 = 1e6

    def concrete(k: float, cap: float, s: float = 1.0, g: float | None = None) -> Concrete:
        sc = k * st0 * s
        return Concrete(E_b=e_b, alpha=alpha, eps_cr=st0 * s / e_b, theta_cr=sc / e_b, nu_b=0.2,
                        failure="traction", sigma_t=st0 * s,
                        cohesion=cap_cohesion(sc / cap, mu), mu=mu, sigma_c=sc,
                        rings=rings, G_F=None if g is None else s * s * g)

    def ratio_k(cap: float, start: float) -> tuple[float, tuple[float, float]]:
        """k for f_c / f_t at this cap ratio, and the (f_t, f_c) it gives."""
        cache: dict[float, tuple[float, float]] = {}

        def strengths(log_k: float) -> tuple[float, float]:
            if log_k not in cache:
                k = float(np.exp(log_k))
                res = prism.tests(concrete(k, cap), events)
                cache[log_k] = (float(np.mean([t["peak_stress"] for t, _ in res])),
                                float(np.mean([c["peak_stress"] for _, c in res])))
                t, c = cache[log_k]
                _tell(progress, f"strength test: cap / f_s = {cap:.4g}, sigma_c / sigma_t = "
                                f"{k:.4g}: f_t {t / 1e6:.4g} MPa, f_c {c / 1e6:.4g} MPa, f_c / f_t "
                                f"{c / t:.4g} (target {fc / ft:.4g})")
            return cache[log_k]

        def ratio_of(tc: tuple[float, float]) -> float:
            return tc[1] / tc[0]

        def excess(log_k: float) -> float:
            t, c = strengths(log_k)
            return c / t - fc / ft

        if tol > 0:
            try:
                k, _, k_slope[0] = loglog_root(lambda k: ratio_of(strengths(np.log(k))),
                                               fc / ft, start, CAP_RANGE, tol, k_slope[0])
            except ValueError as exc:
                end, got = exc.args
                side = "at most" if got < fc / ft else "at least"
                raise TdemError("command line", "--fc", f"out of reach: with f_t = {ft:.4g} Pa "
                                f"this model gives f_c {side} {got * ft:.4g} Pa (sigma_c / sigma_t "
                                f"= {end:.4g}, the end of {list(CAP_RANGE)})", fc) from None
            t, c = strengths(np.log(k))
            if abs(c / t / (fc / ft) - 1.0) > tol:
                misses[cap] = (f"the root find on sigma_c / sigma_t stopped at f_c / f_t = "
                              f"{c / t:.4g} against {fc / ft:.4g} (cap / f_s = {cap:.4g}, the "
                              f"best of its tests)")
            return k, (t, c)
        lo, hi = _bracket(excess, ft, fc, start, CAP_STEP, CAP_RANGE, "sigma_c / sigma_t")
        root = float(brentq(excess, lo, hi, xtol=1e-3))
        return float(np.exp(root)), strengths(root)

    def biaxial(k: float, cap: float, g: float | None = None) -> float:
        """The boxes' mean equibiaxial over mean uniaxial compressive strength."""
        c = concrete(k, cap, 1.0, g)
        bi, uni = [], []
        drop = STRENGTH_DROP["compression"]
        for solid, lat in boxes:
            key = test_key(solid, lat, c, events=events, drop=drop)
            bi.append(cached("equibiaxial", key, lambda: run_equibiaxial(
                build_model(lat, c, file="calibrate"), solid, events, drop))["peak_stress"])
            uni.append(cached("strength", key | {"mode": "compression"}, lambda: run_strength(
                build_model(lat, c, file="calibrate"), solid, 0, "compression", "frictionless",
                events, drop))["peak_stress"])
        r = float(np.mean(bi) / np.mean(uni))
        _tell(progress, f"biaxial test: cap / f_s = {cap:.4g}: f_c2c / f_c {r:.4g} (target {target:.4g})")
        return r

    tried = []                                  # (|log miss|, cap, k, ratio, f_t)
    cap, k = float(np.clip(CAP_OVER_START[dim] * target, *CAP_OVER_RANGE)), CAP_START
    for _ in range(BIAXIAL_ROUNDS):
        k, (t, _) = ratio_k(cap, k)
        r = biaxial(k, cap)
        tried.append((abs(np.log(r / target)), cap, k, r, t))
        if abs(r / target - 1.0) <= BIAXIAL_TOL:
            break
        if len(tried) == 1:
            slope = BIAXIAL_SLOPE
        else:
            (_, c0, _, r0, _), (_, c1, _, r1, _) = tried[-2], tried[-1]
            slope = np.log(r1 / r0) / np.log(c1 / c0) if c1 != c0 and r1 != r0 else BIAXIAL_SLOPE
            slope = slope if slope > 0.05 else BIAXIAL_SLOPE
        nxt = float(np.clip(cap * (target / r) ** (1.0 / slope), *CAP_OVER_RANGE))
        if nxt == cap:
            break
        cap = nxt
    _, cap, k, r, t = min(tried)
    miss = [misses[cap]] if cap in misses else []
    g, brittle, more = None, {}, []
    if gf is not None:                          # the saw-tooth at this cap (calibrate.fit_energy)
        fit = _StrengthFit(prism, e_b, alpha, events, STRENGTH_DROP, ft, fc, progress, gf,
                           lambda k_, g_, s_: concrete(k_, cap, s_, g_), "sigma_c / sigma_t", tol)
        k, g, more = fit_energy(fit, k)
        t, brittle = fit.strengths(k, g)[0], {"measured_brittle": r}
        r = biaxial(k, cap, g)
    warnings = {"warnings": miss} if miss else {}
    if abs(r / target - 1.0) > BIAXIAL_TOL:
        warnings["warnings"] = miss + [f"the facet law reaches f_c2c / f_c = {r:.3g} against the "
                                f"target {target:.3g} (cap / f_s = {cap:.3g}, the best of "
                                f"{len(tried)} tried" + (", fitted brittle" if g else "") + ")"]
    if more:
        warnings["warnings"] = more + warnings.get("warnings", [])
    s = ft / t
    fitted = concrete(k, cap, s, g)
    _tell(progress, f"strength fit done: sigma_t = {fitted.sigma_t:.4g} Pa, cohesion = "
                    f"{fitted.cohesion:.4g} Pa, sigma_c = {fitted.sigma_c:.4g} Pa; final tests "
                    "with the fitted values")
    out = _measured(prism, fitted, events, h, n, seeds)
    if gf is not None:
        out.update(fracture_measured(prism, fitted, gf, ft, events))
    return out | {"failure": "traction", "sigma_t": fitted.sigma_t, "cohesion": fitted.cohesion,
                  "mu": fitted.mu, "sigma_c": fitted.sigma_c, "rings": fitted.rings,
                  "biaxial": {"target": target, "measured": r, "cap_over_shear": cap} | brittle} | warnings


def concrete_toml(result: dict, source: str) -> str:
    """calibrate.concrete_toml's table with the facet law's keys after it."""
    text = strain_toml(result, source)
    keys = [f'failure = "traction"'] + [f"{k} = {float(result[k])!r}" for k in ("sigma_t", "cohesion", "mu", "sigma_c")]
    return text + "\n".join(keys + [f"rings = {int(result['rings'])}"]) + "\n"
