"""The facet-traction failure criterion (``[concrete] failure = "traction"``, docs/model.md, "The
facet-traction criterion"; its physics in tdem.traction). In place of the strain criterion: the
critical load factors of the concrete beams come from the facet law, those of the other beams
(interface beams, whose own rule is the strain criterion with their rotation threshold) from the
kernels; the smallest is the event, a break through the event loop's own removal (op OP_BREAK,
so nothing of its own to replay). With ``G_F`` the saw-tooth law takes the same beam while it has
teeth left, and this law lowers its strengths along the softening line."""
from __future__ import annotations

import numpy as np

from ..errors import TdemError
from ..model import BeamState
from ..traction import FacetStress, softening_stress, traction_beams, traction_factors
from .base import TIE_TOL, Law, register



@register
class Traction(Law):
    name = "traction"

    @classmethod
    def wanted(cls, model, settings) -> bool:
        return getattr(model, "failure", "strain") == "traction"

    def __init__(self, pred) -> None:
        super().__init__(pred)
        if pred.settings.get("contact", "none") == "axial":
            raise TdemError(pred.file, "analysis.contact", 'is not available with failure = "traction"',
                            "axial")
        law = self.law = pred.model.traction
        self.facet = FacetStress(pred.model, pred.ke, law.rings)
        self.governed = traction_beams(pred.model)
        b = pred.model.lattice.beam_count
        self.coef = np.zeros((b, 4))
        self.coef[:, 0], self.coef[:, 1] = 1.0 / law.sigma_t, 1.0 / law.cohesion
        self.coef[:, 2], self.coef[:, 3] = law.mu, 1.0 / law.sigma_c
        self.sigma_n = self.tau = None          # the latest unit solution's facet tractions

    def strength_scale(self, pred) -> np.ndarray | None:
        """(B,) each beam's strengths relative to the intact ones (its saw-tooth stage), or None
        without softening."""
        tooth = pred.state.law_arrays.get("tooth")
        if tooth is None:
            return None
        return softening_stress(tooth, np.maximum(pred.model.soften, 1.0))

    def revise(self, pred, u, ev):
        """The Evaluation with the facet law's factors for the beams it governs, and their
        minimum (the smallest index within TIE_TOL of it)."""
        state = pred.state.beam_state
        tooth = pred.state.law_arrays.get("tooth")
        share = 2.0 ** -tooth.astype(np.float64) if tooth is not None else None
        sn, tau = self.facet.tractions(u, state != BeamState.BROKEN, share,
                                       state == BeamState.INTACT)
        coef = self.coef
        scale = self.strength_scale(pred)
        if scale is not None:
            coef = coef.copy()
            for k in (0, 1, 3):
                coef[:, k] /= scale
        lam = np.array(ev.lam)
        g = self.governed
        lam[g] = traction_factors(sn, tau, coef, g & (state == BeamState.INTACT))[g]
        m = float(lam.min()) if len(lam) else np.inf
        minimum = (m, int(np.flatnonzero(lam <= m * (1.0 + TIE_TOL))[0])) if np.isfinite(m) else (np.inf, -1)
        self.sigma_n, self.tau = sn, tau
        return ev._replace(lam=lam, minimum=minimum)

    def candidate(self, pred, ev) -> tuple[float, int]:
        return ev.minimum

    def take(self, pred, item: int, event) -> None:
        pred.break_beams(pred.batch(event.lam, event.load_factor, item), event)

