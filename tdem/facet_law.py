"""The facet-traction law's parameters (``[concrete] failure = "traction"``): its strengths, friction
and averaging rings, with their defaults. The law itself, its event-loop hook and its
identification are tdem.traction; this module is what a Model holds."""
from dataclasses import dataclass

import numpy as np

# Defaults of the law's keys, relative to the beam's tensile stress at break E_b eps_cr
# (docs/user-guide.md): sigma_t = E_b eps_cr, sigma_c = CAP_RATIO sigma_t, mu = FRICTION and the
# cohesion that puts the uniaxial compressive strength of the cohesive-frictional branch on the
# cap's (cap_cohesion).
CAP_RATIO = 13.0
FRICTION = 0.5
RINGS = 0


@dataclass(frozen=True)
class TractionLaw:
    """The facet law's strengths (Pa), its friction coefficient and the averaging rings."""

    sigma_t: float
    cohesion: float
    mu: float
    sigma_c: float
    rings: int = RINGS


def cap_cohesion(sigma_c: float, mu: float) -> float:
    """The cohesion c at which the cohesive-frictional branch alone gives the uniaxial
    compressive strength sigma_c (Mohr-Coulomb: f_c = 2 c / (sqrt(1 + mu^2) - mu)), so that both
    parts of the surface reach it together: c = sigma_c (sqrt(1 + mu^2) - mu) / 2."""
    return sigma_c * (np.sqrt(1.0 + mu * mu) - mu) / 2.0


def law_of(concrete) -> TractionLaw:
    """The law of a parsed [concrete] table, its defaults filled in from E_b eps_cr."""
    base = concrete.E_b * concrete.eps_cr
    st = concrete.sigma_t if concrete.sigma_t is not None else base
    mu = concrete.mu if concrete.mu is not None else FRICTION
    sc = concrete.sigma_c if concrete.sigma_c is not None else CAP_RATIO * st
    return TractionLaw(st, concrete.cohesion if concrete.cohesion is not None else cap_cohesion(sc, mu),
                       mu, sc, concrete.rings if concrete.rings is not None else RINGS)
