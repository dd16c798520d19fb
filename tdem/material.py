"""Virtual strength tests of a box (``kind = "uniaxial"``, docs/user-guide.md): uniaxial tension or
compression along one axis, with frictionless platens, fixed ones (full lateral restraint) or
platens with Coulomb friction (tdem.platens); peak stress, strain at peak, E, nu and the fracture
energy from the saw-tooth curve."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .assembly import DofMap, assemble, make_dofmap
from .geometry import Solid
from .homogenize import axis_layers
from .model import Model
from .solver import Factor

# The validation protocol of the material (docs/validation.md, "Material"): the paper's printed
# parameters (docs/model.md, section 8: Table 1 in 2D, the Mivelaz tie in 3D), the cell sizes of the
# calibrated tables of scenes/concrete/, and the seeds `tdem calibrate --seeds 3` did not use.
PAPER_CONCRETE = {2: dict(E_b=40e9, alpha=0.85, eps_cr=1.2e-4, theta_cr=8.0e-4, nu_b=0.2),
                  3: dict(E_b=47e9, alpha=0.74, eps_cr=1.2e-4, theta_cr=8.0e-4, nu_b=0.2)}
CALIBRATED_CELL = {2: 0.01, 3: 0.033}
HELD_OUT_SEEDS = (4, 5, 6)

AXES = "xyz"
MODES = ("tension", "compression")
PLATENS = ("frictionless", "fixed", "friction")
STRAIN = 1e-4        # unit imposed strain: the problem is linear, the load factor scales it
ENVELOPE_WINDOW = 25  # events: the post-peak envelope is the largest force of the last ones


@dataclass(frozen=True)
class UniaxialSetup:
    """Where a uniaxial test holds and drives the box (particle indices into the lattice)."""

    axis: int
    first: np.ndarray          # held layer (normal displacement 0)
    last: np.ndarray           # driven layer
    length: float              # distance between the mean positions of the two layers, m
    area: float                # loaded face area (lateral sizes, times the thickness in 2D), m^2
    dofmap: DofMap


def uniaxial_setup(model: Model, solid: Solid, axis: int, mode: str, platens: str) -> UniaxialSetup:
    """The dof map of a uniaxial test: the first grid layer normal to ``axis`` held, the last
    displaced by +-STRAIN x the box length; frictionless platens leave the layers free laterally
    and pin the particle nearest the centre against the remaining rigid motions, fixed platens
    hold the lateral displacements of both layers (full lateral restraint). Platens with friction
    hold the layers along the axis only: their lateral springs and friction forces are the event
    loop's (tdem.platens.FrictionPredictor), and they hold every rigid motion (no pin)."""
    lat = model.lattice
    dim, nd = lat.dim, model.dofs_per_particle
    first, last = axis_layers(lat, axis)
    delta = (1.0 if mode == "tension" else -1.0) * STRAIN * float(solid.size[axis])
    lateral = [b for b in range(dim) if b != axis]
    cons = [(first, axis, 0.0, "platen"), (last, axis, delta, "platen")]
    if platens == "fixed":
        cons += [(layer, b, 0.0, "platen") for layer in (first, last) for b in lateral]
    elif platens == "friction":
        pass                        # the platens' lateral springs hold every rigid motion
    else:
        centre = int(np.argmin(np.sum((lat.points - (solid.lo + solid.hi) / 2) ** 2, axis=1)))
        cons += [(np.array([centre]), b, 0.0, "pin") for b in lateral]
        if dim == 3:
            cons.append((np.array([centre]), 3 + axis, 0.0, "pin"))
    length = float(lat.points[last, axis].mean() - lat.points[first, axis].mean())
    area = float(np.prod(solid.size[lateral])) * (lat.thickness if dim == 2 else 1.0)
    # only the held layer supports: the pin and the lateral holds carry no axial load, and a part
    # that keeps them but has lost the held layer is not held (it would move rigidly)
    dofmap = replace(make_dofmap(nd, lat.particle_count, cons), support_particles=first)
    return UniaxialSetup(axis, first, last, length, area, dofmap)


def elastic_constants(model: Model, setup: UniaxialSetup, friction: float | None = None
                      ) -> tuple[float, float]:
    """(E, nu) of the intact box under the test's own boundary conditions (with ``friction``:
    platens with that coefficient, the settled stick/slip set of the intact box).

    E = (reaction / area) / (|imposed displacement| / length); nu = mean over the lateral axes
    of -eps_lateral / eps_axial, eps_lateral from the mean displacements of the lateral layers.
    """
    lat, dm = model.lattice, setup.dofmap
    k = assemble(model)
    if friction is not None:
        from .platens import FrictionPredictor
        u, _ = FrictionPredictor(model, dm, platens="friction", friction=friction,
                                 axis=setup.axis).solve()
    else:
        rhs = -(k[dm.free][:, dm.fixed] @ dm.pattern[dm.fixed])
        u = dm.scatter(Factor(k[dm.free][:, dm.free].tocsc()).solve(rhs))
    reaction = (k @ u.ravel()).reshape(-1, dm.nd)
    delta = float(dm.pattern.reshape(-1, dm.nd)[setup.last[0], setup.axis])
    eps_axial = delta / setup.length
    stress = float(reaction[setup.last, setup.axis].sum()) / setup.area
    return stress / eps_axial, lateral_contraction(lat, u, setup.axis, eps_axial)


def lateral_contraction(lat, u: np.ndarray, axis: int, eps_axial: float) -> float:
    """Mean over the lateral axes of -eps_b / eps_axial (u: (N, nd) displacements)."""
    nus = []
    for b in range(lat.dim):
        if b == axis:
            continue
        lo, hi = axis_layers(lat, b)
        span = lat.points[hi, b].mean() - lat.points[lo, b].mean()
        nus.append(-(u[hi, b].mean() - u[lo, b].mean()) / span / eps_axial)
    return float(np.mean(nus))


# stops whose last break leaves no load path; "displacement_limit": the next event needs a
# displacement beyond DISPLACEMENT_LIMIT of the specimen's size (what is left holds next to nothing)
SEPARATED = ("disconnected", "local_failure", "displacement_limit")
DISPLACEMENT_LIMIT = 0.1        # of the specimen's largest size: beyond, small strains are moot


def dissipated_energy(displacement: np.ndarray, force: np.ndarray, separated: bool = False) -> float:
    """Energy (J) dissipated by the breaks of a saw-tooth curve up to its stop.

    Between events the secant s_k = F_k / d_k is constant; a break at d_k releases
    (s_k - s_{k+1}) d_k^2 / 2. Summed over the breaks before the last recorded point: W_ext
    along the path minus the elastic energy at that point, sum_k s_k (d_k^2 - d_{k-1}^2) / 2
    - F_K d_K / 2 with d_0 = 0 (the last break's s_{K+1} is not known). ``separated``: the last
    break cut the load path (s_{K+1} = 0), so it released F_K d_K / 2 too and the sum is W_ext.
    """
    d, f = np.asarray(displacement, float), np.asarray(force, float)
    if len(d) == 0:
        return 0.0
    s = np.divide(f, d, out=np.zeros_like(f), where=d > 0)
    d_prev = np.concatenate([[0.0], d[:-1]])
    stored = 0.0 if separated else f[-1] * d[-1] / 2.0
    return float(np.sum(s * (d * d - d_prev * d_prev)) / 2.0 - stored)


def envelope_fell(force: np.ndarray, peak: float, drop: float, window: int = ENVELOPE_WINDOW) -> bool:
    """True once the post-peak envelope, the largest force of the last ``window`` events, has
    fallen below ``drop`` x the peak: one saw-tooth trough does not stop a strength test."""
    f = np.asarray(force, float)
    if len(f) < window or peak <= 0:
        return False
    return bool(f[-window:].max() < drop * peak)


def envelope_window(model: Model) -> int:
    """Events of the post-peak envelope of a test of ``model``: ENVELOPE_WINDOW breaks, each of a
    saw-tooth beam's teeth one more event (a softening beam takes teeth + 1 events to break, so
    that a run of a few beams' teeth below the drop does not end a test before its peak)."""
    return ENVELOPE_WINDOW * (model.teeth + 1)


def strength_summary(rows: np.ndarray, setup: UniaxialSetup, e: float, nu: float,
                     stop_reason: str = "") -> dict:
    """The uniaxial fields of summary.json from the curve rows (K, 5) of a run and its stop."""
    rows = np.asarray(rows, float).reshape(-1, 5)
    d, f = rows[:, 2], rows[:, 3]
    k = int(np.argmax(f)) if len(f) else -1
    return {"peak_stress": float(f[k]) / setup.area if k >= 0 else 0.0,
            "strain_at_peak": float(d[k]) / setup.length if k >= 0 else 0.0,
            "E": e, "nu": nu,
            "fracture_energy": dissipated_energy(d, f, stop_reason in SEPARATED) / setup.area}


def run_strength(model: Model, solid: Solid, axis: int, mode: str, platens: str = "frictionless",
                 max_events: int = 4000, drop: float = 0.3, criterion: str = "exact",
                 contact: str = "none", friction: float | None = None) -> dict:
    """A strength test in memory (no files): events until the post-peak envelope falls below
    ``drop`` x the peak, the box breaks through, or ``max_events``. Returns the strength summary
    plus ``events``, ``stop_reason``, the curve ``rows`` (K, 5), the event loop's ``seconds``
    and its ``timers`` (seconds per phase). ``friction``: the coefficient of platens =
    "friction" (required with them)."""
    from .prediction import Predictor
    setup = uniaxial_setup(model, solid, axis, mode, platens)
    if platens == "friction":
        from .platens import FrictionPredictor
        if friction is None or contact != "none":
            raise ValueError('platens = "friction" needs a friction coefficient and contact "none"')
        pred = FrictionPredictor(model, setup.dofmap, criterion=criterion, platens="friction",
                                 friction=friction, axis=axis)
    else:
        pred = Predictor(model, setup.dofmap, criterion=criterion, contact=contact)
    rows, reason, seconds = _strength_loop(pred, max_events, drop, displacement_limit(solid))
    e, nu = elastic_constants(model, setup, friction if platens == "friction" else None)
    return strength_summary(rows, setup, e, nu, reason) | {"events": len(rows), "stop_reason": reason,
                                                   "rows": rows, "seconds": seconds,
                                                   "timers": dict(pred.state.timers)}


def displacement_limit(solid: Solid) -> float:
    """The largest displacement (m) an event of a test on ``solid`` may need:
    DISPLACEMENT_LIMIT of its largest size."""
    return DISPLACEMENT_LIMIT * float(np.max(solid.size))


def _strength_loop(pred, max_events: int, drop: float,
                   limit: float = np.inf) -> tuple[np.ndarray, str, float]:
    """A strength test's events: until the post-peak envelope falls below ``drop`` x the peak
    (stop "force_drop"), the box breaks through, or ``max_events`` (event_loop)."""
    forces, peak, window = [], [0.0], envelope_window(pred.model)

    def fell(ev) -> bool:
        forces.append(ev.force)
        peak[0] = max(peak[0], ev.force)
        return envelope_fell(forces[-window:], peak[0], drop, window)
    return event_loop(pred, max_events, fell, "force_drop", limit)


def event_loop(pred, max_events: int, done, reason: str,
               limit: float = np.inf) -> tuple[np.ndarray, str, float]:
    """A test's events in memory: until ``done(event)`` (stop ``reason``), the loaded part is cut
    off ("disconnected"), no beam can break ("no_breakable_beam"), the next event needs a
    displacement beyond ``limit`` (m; "displacement_limit", that event not recorded: the part
    still linked to the supports holds next to nothing, as a beam with a sliver of a facet does
    once the beams around it are gone), or ``max_events``. Returns the curve rows (K, 5: index,
    load factor, displacement, force, beam), the stop and the loop's seconds."""
    from time import perf_counter
    rows, stop = [], "max_events"
    t0 = perf_counter()
    while pred.state.events < max_events:
        try:
            ev = pred.step()
        except StopIteration:
            stop = "no_breakable_beam"
            break
        if ev.displacement > limit:
            stop = "displacement_limit"
            break
        rows.append((ev.index, ev.load_factor, ev.displacement, ev.force, ev.beam))
        if ev.disconnected:
            stop = "disconnected"
            break
        if done(ev):
            stop = reason
            break
    return np.array(rows, float).reshape(-1, 5), stop, perf_counter() - t0


def run_equibiaxial(model: Model, solid: Solid, max_events: int = 4000, drop: float = 0.8) -> dict:
    """Equibiaxial compression in memory: a box square in x and y between frictionless platens,
    on each of the two axes the first grid layer held and the last pushed in by STRAIN x the
    side; in 3D the particle nearest the centre pinned along z (the only rigid motion the
    platens leave). Events as in run_strength. Returns ``peak_stress`` (the largest force over
    the two loaded faces' area: each platen's stress, equal by symmetry of the load),
    ``events``, ``stop_reason`` and ``seconds``."""
    from .prediction import Predictor
    lat = model.lattice
    dim, nd = lat.dim, model.dofs_per_particle
    side = float(solid.size[0])
    if abs(float(solid.size[1]) - side) > 1e-12 * side:
        raise ValueError("equibiaxial compression needs a box square in x and y")
    cons = []
    for axis in (0, 1):
        first, last = axis_layers(lat, axis)
        cons += [(first, axis, 0.0, "platen"), (last, axis, -STRAIN * side, "platen")]
    if dim == 3:
        centre = int(np.argmin(np.sum((lat.points - (solid.lo + solid.hi) / 2) ** 2, axis=1)))
        cons.append((np.array([centre]), 2, 0.0, "pin"))
    face = side * (lat.thickness if dim == 2 else float(solid.size[2]))
    pred = Predictor(model, make_dofmap(nd, lat.particle_count, cons))
    rows, reason, seconds = _strength_loop(pred, max_events, drop, displacement_limit(solid))
    peak = float(rows[:, 3].max()) if len(rows) else 0.0
    return {"peak_stress": peak / (2.0 * face), "events": len(rows), "stop_reason": reason,
            "seconds": seconds}
