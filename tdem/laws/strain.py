"""The paper's brittle criterion: a concrete beam breaks when its axial strain or its rotation
jump reaches its threshold (docs/model.md, section 4): lambda = 1 / P of the unit solution, or
the exact root of P(lambda) = 1 (``criterion``). The event kernel computes every beam's lambda and
their minimum; a break removes the beam (tdem.prediction.Predictor.remove), or with
``batch_tolerance`` every beam within that tolerance of the minimum."""
from __future__ import annotations


from .base import Law, register


@register
class Strain(Law):
    name = "strain"

    @classmethod
    def wanted(cls, model, analysis) -> bool:
        return getattr(model, "failure", "strain") == "strain"

    def candidate(self, pred, ev) -> tuple[float, int]:
        return ev.minimum

    def take(self, pred, item: int, event) -> None:
        pred.break_beams(pred.batch(event.lam, event.load_factor, item), event)
