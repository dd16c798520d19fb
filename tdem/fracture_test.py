"""The fracture-energy test (docs/model.md, section 7, "Fracture energy"): a short, wide box in
uniaxial tension whose work of fracture per ligament area is read up to the crack opening at
which Model Code 2010's softening law carries no stress, w_c = 5 G_F / f_t.

The lattice's tension curve has a tail that a concrete crack has not: once a crack crosses the
box, a few beams still bridge it, bending or sheared across the opening (the strain criterion
sees a beam's axial strain and the relative rotation of its ends, not the offset of parallel
ends), and carry a few per cent of the peak over millimetres. Their work is that of the last
links, not of the crack, and it alone makes the work to separation scatter by several times
from seed to seed. A laboratory integrates the softening curve to where the stress has
vanished; this test integrates the saw-tooth curve to w_c, the elastic energy still stored
there left out (tdem.material.dissipated_energy). The box is short along the load (one crack,
little bulk energy) and wide across it (the ligament averages many facets: the seeds' scatter
of the energy falls as the ligament widens; docs/validation.md, "Fracture energy identified").
"""
from __future__ import annotations

import numpy as np

from .geometry import Solid
from .material import SEPARATED, dissipated_energy, displacement_limit, event_loop, uniaxial_setup
from .model import Model

# The specimen in grid cells, as multiples of the strength prism's n: along the load (x), across
FRACTURE_SHAPE = {2: (1, 4), 3: (1, 2, 2)}


def fracture_cells(dim: int, n: int) -> tuple[int, ...]:
    """Grid cells of the fracture-energy specimen for the strength prism's n (n x 4n in 2D,
    n x 2n x 2n in 3D)."""
    return tuple(k * n for k in FRACTURE_SHAPE[dim])


def crack_opening(displacement: np.ndarray, force: np.ndarray) -> np.ndarray:
    """(K,) crack opening of each event of a tension curve: the imposed displacement less the
    box's elastic elongation at the event's force, w_k = d_k - F_k / s_1 (s_1 = F_1 / d_1, the
    intact box's stiffness: the first event's), as a laboratory subtracts the elastic
    deformation over its gauge length."""
    d, f = np.asarray(displacement, float), np.asarray(force, float)
    if len(d) == 0 or d[0] <= 0:
        return d.copy()
    return d - f * (d[0] / f[0]) if f[0] > 0 else d.copy()


def work_to_opening(displacement: np.ndarray, force: np.ndarray, opening: float,
                    separated: bool = False) -> float:
    """Energy (J) released by the breaks of a saw-tooth curve whose crack opening
    (``crack_opening``) does not exceed ``opening`` (m): the events before the first one beyond
    it (each break's release needs the secant after it, which that first event gives); all of
    the curve when none is beyond it, with ``separated`` as in tdem.material.dissipated_energy."""
    d, f = np.asarray(displacement, float), np.asarray(force, float)
    beyond = np.flatnonzero(crack_opening(d, f) > opening)
    if len(beyond) == 0:
        return dissipated_energy(d, f, separated)
    k = int(beyond[0])
    return dissipated_energy(d[:k + 1], f[:k + 1])


def run_fracture(model: Model, solid: Solid, opening: float, max_events: int) -> dict:
    """The fracture-energy test along x with frictionless platens: events until the crack
    opening (``crack_opening``) passes ``opening`` (m), the box separates, or ``max_events``. Returns
    ``work_of_fracture`` (J/m^2 of the box's cross-section, the ligament), the peak stress,
    ``events``, ``stop_reason`` ("opening", "disconnected", "no_breakable_beam",
    "displacement_limit", "max_events"),
    the curve ``rows`` (K, 5) and the loop's ``seconds``."""
    from .prediction import Predictor
    setup = uniaxial_setup(model, solid, 0, "tension", "frictionless")
    pred = Predictor(model, setup.dofmap)
    first = []

    def opened(ev) -> bool:
        first[:] = first or [ev.displacement, ev.force]
        return ev.displacement - ev.force * first[0] / first[1] > opening
    rows, reason, seconds = event_loop(pred, max_events, opened, "opening", displacement_limit(solid))
    d, f = rows[:, 2], rows[:, 3]
    w = work_to_opening(d, f, opening, reason in SEPARATED)
    return {"work_of_fracture": w / setup.area, "peak_stress": float(f.max(initial=0.0)) / setup.area,
            "events": len(rows), "stop_reason": reason, "rows": rows,
            "seconds": seconds}
