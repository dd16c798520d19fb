"""Identification of the facet-traction law (tdem.traction) from f_t and f_c:
``tdem calibrate ... --failure traction``."""
import numpy as np
from scipy.optimize import brentq

from .calibrate import STRENGTH_CELLS, STRENGTH_EVENTS, _fit_elastic, _measured, _Prism, _tell
from .calibrate import concrete_toml as strain_toml
from .errors import TdemError
from .facet_law import CAP_RATIO, FRICTION, RINGS, cap_cohesion
from .scene import Concrete

# ------------------------------------------------------------------ identification
CAP_RANGE = (2.0, 400.0)        # sigma_c / sigma_t searched
CAP_START, CAP_STEP = CAP_RATIO, 1.6


def identify(dim: int, e_target: float, nu_target: float, ft: float, fc: float, h: float,
             n: int | None = None, seeds: int = 3, progress=None, rings: int = RINGS) -> dict:
    """The facet law's strengths from f_t and f_c on the virtual prisms of tdem.calibrate
    (``tdem calibrate ... --failure traction``), with mu = FRICTION, ``rings`` and the cohesion
    cap_cohesion(sigma_c, mu) held.

    alpha and E_b as for the strain criterion (calibrate._fit_elastic). Every branch of the
    surface is homogeneous of degree one in the strengths: scaling sigma_t, c, sigma_c by s
    scales every critical load factor, hence f_t and f_c, by s. That leaves one root find on
    k = sigma_c / sigma_t for f_c / f_t, then sigma_t = s sigma_t0 for f_t (as calibrate_strength
    does with theta_cr / eps_cr). The validation tests (splitting, bending, biaxial) are not used.
    """
    n = n or STRENGTH_CELLS[dim]
    prism = _Prism(dim, n, h, list(range(1, seeds + 1)))
    e_b, alpha = _fit_elastic(prism, e_target, nu_target, progress)
    _tell(progress, f"elastic fit done: alpha = {alpha:.5g}, E_b = {e_b / 1e9:.5g} GPa")
    events = STRENGTH_EVENTS[dim]
    st0 = 1e6
    cache: dict[float, tuple[float, float]] = {}

    def concrete(k: float, s: float = 1.0) -> Concrete:
        sc = k * st0 * s
        return Concrete(E_b=e_b, alpha=alpha, eps_cr=st0 * s / e_b, theta_cr=sc / e_b, nu_b=0.2,
                        failure="traction", sigma_t=st0 * s, cohesion=cap_cohesion(sc, FRICTION),
                        mu=FRICTION, sigma_c=sc, rings=rings)

    def strengths(k: float) -> tuple[float, float]:
        if k not in cache:
            res = prism.tests(concrete(k), events)
            cache[k] = (float(np.mean([t["peak_stress"] for t, _ in res])),
                        float(np.mean([c["peak_stress"] for _, c in res])))
            t, c = cache[k]
            _tell(progress, f"strength test {len(cache)}: sigma_c / sigma_t = {k:.4g}: f_t "
                            f"{t / 1e6:.4g} MPa, f_c {c / 1e6:.4g} MPa, f_c / f_t {c / t:.4g} "
                            f"(target {fc / ft:.4g})")
        return cache[k]

    def excess(log_k: float) -> float:
        t, c = strengths(float(np.exp(log_k)))
        return c / t - fc / ft

    a, fa = np.log(CAP_START), excess(np.log(CAP_START))
    step = np.log(CAP_STEP) * (1.0 if fa < 0 else -1.0)
    bounds = np.log(CAP_RANGE)
    while True:
        b = float(np.clip(a + step, *bounds))
        fb = excess(b)
        if fa * fb <= 0:
            break
        if b in bounds:
            reach = (fb + fc / ft) * ft
            raise TdemError("command line", "--fc", f"out of reach of the facet law: with f_t = "
                            f"{ft:.4g} Pa it gives f_c {'at most' if step > 0 else 'at least'} "
                            f"{reach:.4g} Pa (sigma_c / sigma_t = {np.exp(b):.4g}, the end of "
                            f"{list(CAP_RANGE)})", fc)
        a, fa = b, fb
    lo, hi = sorted((a, b))
    k = float(np.exp(brentq(excess, lo, hi, xtol=1e-3)))
    s = ft / strengths(k)[0]
    fitted = concrete(k, s)
    _tell(progress, f"strength fit done: sigma_t = {fitted.sigma_t:.4g} Pa, sigma_c = "
                    f"{fitted.sigma_c:.4g} Pa; final tests with the fitted values")
    out = _measured(prism, fitted, events, h, n, seeds)
    return out | {"failure": "traction", "sigma_t": fitted.sigma_t, "cohesion": fitted.cohesion,
                  "mu": fitted.mu, "sigma_c": fitted.sigma_c, "rings": fitted.rings}


def concrete_toml(result: dict, source: str) -> str:
    """calibrate.concrete_toml's table with the facet law's keys after it."""
    text = strain_toml(result, source)
    keys = [f'failure = "traction"'] + [f"{k} = {float(result[k])!r}" for k in ("sigma_t", "cohesion", "mu", "sigma_c")]
    return text + "\n".join(keys + [f"rings = {int(result['rings'])}"]) + "\n"
