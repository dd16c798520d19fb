"""Platens with Coulomb friction (``[analysis] platens = "friction"``, ``friction = MU``): the law's
place in the registry. The physics (stick springs, slip with the friction force as a load, the
stick/slip set settled before every event) lives in tdem.platens.FrictionPredictor, which a scene
with these platens runs (tdem.platens.predictor): the friction forces are loads that depend on
the solution, so every solve is a fixed point, the springs are in the first factorization and
hold the first rigid-body check, and the set is settled before the first event, none of which a
law's hooks reach. This module registers the law's op codes (a platen particle slips / sticks
again, logged with the free row of its first lateral dof), its K_ff terms (the platen springs,
for a refactorization), its replay, checkpoint members and summary."""
from __future__ import annotations

import numpy as np

from ..errors import TdemError
from .base import Law, register

OP_SLIP, OP_STICK = 20, 21


@register
class FrictionPlatens(Law):
    name = "friction"
    ops = {OP_SLIP: "platen particle slips", OP_STICK: "platen particle sticks"}
    dof_ops = (OP_SLIP, OP_STICK)

    @classmethod
    def wanted(cls, model, settings) -> bool:
        return settings.get("platens") == "friction"

    def __init__(self, pred) -> None:
        super().__init__(pred)
        if not hasattr(pred, "platen_flip"):
            raise TypeError('platens = "friction" runs in tdem.platens.FrictionPredictor')

    def k_terms(self, pred) -> list:
        rows = pred.platen_rows.ravel()
        return [(rows, np.diag(np.sqrt(pred.platen_spring_k().ravel())))]

    def replay(self, pred, ops: list, k: int, numeric: bool) -> int:
        kind, row = ops[k]
        pred.platen_flip(kind, pred.platen_of_row[int(row)], numeric, log_op=False)
        return k + 1

    def checkpoint(self) -> dict:
        p = self.pred
        return {"friction_slip": p.slip.astype(np.int8), "friction_dir": p.slip_dir.copy(),
                "friction_changes": np.array([p.slip_changes, p.held_at_edge], np.int64)}

    def restore(self, ck: dict) -> None:
        p = self.pred
        want = {"friction_slip": ("i1", p.slip.shape), "friction_dir": ("f8", p.slip_dir.shape),
                "friction_changes": ("i8", (2,))}
        for key, (kind, shape) in want.items():
            a = np.asarray(ck.get(key, np.zeros(0)))
            if a.dtype.str[1:] != kind or a.shape != shape or (kind == "f8" and not np.all(np.isfinite(a))):
                raise TdemError("checkpoint.npz", key, f"corrupt checkpoint: want {kind} {shape}",
                                f"{a.dtype} {a.shape}")
        if not np.array_equal(ck["friction_slip"].astype(bool), p.slip):
            raise TdemError("checkpoint.npz", "friction_slip", "corrupt checkpoint: not the "
                            "slips its op log replays", has_value=False)
        p.slip_dir[:] = ck["friction_dir"]
        p.slip_changes, p.held_at_edge = (int(x) for x in ck["friction_changes"])

    def summary(self) -> dict:
        p = self.pred
        return {"friction": p.mu, "platen_slipping": int(np.sum(p.slip)),
                "platen_particles": int(len(p.slip)), "platen_changes": p.slip_changes,
                "platen_held_at_edge": p.held_at_edge}
