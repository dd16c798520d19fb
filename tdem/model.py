"""Per-beam material arrays (section, stiffness, strength) built once from a lattice and a scene."""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from .errors import TdemError
from .geometry import region_particles
from .lattice import KIND_BOND, KIND_INTERFACE, KIND_STEEL, Lattice
from .scene import bar_area

NU_STEEL = 0.3


class BeamState(IntEnum):
    """What an event has made of a beam (the event state's beam_state, int32)."""

    INTACT = 0
    BROKEN = 1
    FRAGMENT = 2         # inside a pinned, load-free fragment: kept in K, never critical


@dataclass(frozen=True)
class Model:
    """The static model: lattice plus per-beam EA, EI, GJ (N m^2 ...) and 1/eps_cr, 1/theta_cr.

    Beams that never break (steel) have 1/eps_cr = 1/theta_cr = 0.
    """

    lattice: Lattice = field(repr=False)
    ea: np.ndarray
    ei: np.ndarray
    gj: np.ndarray
    inv_eps_cr: np.ndarray
    inv_theta_cr: np.ndarray
    yield_strain: np.ndarray | None = None   # (B,) f_y / E_s of yielding steel beams, inf otherwise
    hardening: np.ndarray | None = None      # (B,) E_h / E_s
    soften: np.ndarray | None = None         # (B,) saw-tooth r = eps_u / eps_cr (0: brittle)
    teeth: int = 0                           # the saw-tooth's teeth (concrete.teeth)
    traction: object = None                  # tdem.facet_law.TractionLaw under failure = "traction"
    bond: object = None                      # tdem.bond.BondLinks of bars with bond = "slip", else None

    @property
    def failure(self) -> str:
        """The concrete beams' failure criterion: "strain" (the paper's) or "traction"."""
        return "strain" if self.traction is None else "traction"

    @property
    def dim(self) -> int:
        return self.lattice.dim

    @property
    def dofs_per_particle(self) -> int:
        return 3 if self.dim == 2 else 6


def build_model(lat: Lattice, concrete, rebars=(), plates=(), file: str = "scene",
                chain_beta: float = 1.0) -> Model:
    """Concrete sections from the facets (docs/model.md, section 2), steel and interface beams
    (section 6), bearing plates (section 9: beams with both ends in a plate are elastic, E_plate
    in place of E_b on the same section, and never break). Bars with ``link = "composite"``:
    the concrete link beside each steel beam keeps (chain_beta - A_s / A_f) of its section, the
    bar's area taken out and the aligned chain's stiffening corrected (composite_chain_links)."""
    e_b, alpha = concrete.E_b, concrete.alpha
    h = lat.beam_facet
    if lat.dim == 2:
        t = lat.thickness
        area, inertia = h * t, alpha * t * h**3 / 12.0
        torsion = np.zeros_like(h)
    else:
        area = h
        inertia = alpha * h**2 / (4.0 * np.pi)
        torsion = (e_b / (2.0 * (1.0 + concrete.nu_b))) * 2.0 * inertia
    ea, ei, gj = e_b * area, e_b * inertia, torsion
    inv_eps = np.full(lat.beam_count, 1.0 / concrete.eps_cr)
    inv_theta = np.full(lat.beam_count, 1.0 / concrete.theta_cr)
    for b, bar in enumerate(rebars):
        steel = (lat.beam_kind == KIND_STEEL) & (lat.beam_bar == b)
        a_s, i_s = bar_area(bar.diameter), np.pi * bar.diameter**4 / 64.0
        ea = np.where(steel, bar.E * a_s, ea)
        ei = np.where(steel, bar.E * i_s, ei)
        gj = np.where(steel, bar.E / (2.0 * (1.0 + NU_STEEL)) * 2.0 * i_s if lat.dim == 3 else 0.0, gj)
        inv_eps = np.where(steel, 0.0, inv_eps)
        inv_theta = np.where(steel, 0.0, inv_theta)
        interface = (lat.beam_kind == KIND_INTERFACE) & (lat.beam_bar == b)
        inv_theta = np.where(interface, 1.0 / bar.theta_cr_interface, inv_theta)
    eps_y, hard = np.full(lat.beam_count, np.inf), np.zeros(lat.beam_count)
    for b, bar in enumerate(rebars):
        if bar.f_y is not None:
            steel = (lat.beam_kind == KIND_STEEL) & (lat.beam_bar == b)
            eps_y[steel], hard[steel] = bar.f_y / bar.E, bar.E_h / bar.E
    scale = np.ones(lat.beam_count)
    for b, bar in enumerate(rebars):
        if bar.link == "composite":
            chain = composite_chain_links(lat, b)
            a_s = bar_area(bar.diameter)
            scale[chain] = np.maximum(chain_beta - a_s / lat.beam_facet[chain], 0.0)
    ea, ei, gj = ea * scale, ei * scale, gj * scale
    for plate in plates:
        inside = plate_beams(lat, plate, file)
        scale = np.where(inside, plate.E / e_b, 1.0)
        ea, ei, gj = ea * scale, ei * scale, gj * scale
        inv_eps = np.where(inside, 0.0, inv_eps)
        inv_theta = np.where(inside, 0.0, inv_theta)
    yielding = np.isfinite(eps_y).any()
    bond = None
    if np.any(lat.beam_kind == KIND_BOND):          # springs of their own (tdem.bond), never broken
        from .bond import build_bond_links
        link = lat.beam_kind == KIND_BOND
        ea, ei, gj, inv_eps, inv_theta = (np.where(link, 0.0, a) for a in (ea, ei, gj, inv_eps, inv_theta))
        bond = build_bond_links(lat, rebars)         # the links' whole stiffness, axial too
    soften, teeth = (None, 0) if concrete.G_F is None else softening_ratio(lat, concrete, inv_eps, file)
    traction = None
    if getattr(concrete, "failure", "strain") == "traction":
        from .facet_law import law_of
        traction = law_of(concrete)
    return Model(lat, ea, ei, gj, inv_eps, inv_theta, eps_y if yielding else None,
                 hard if yielding else None, soften, teeth, traction, bond)


def softening_ratio(lat: Lattice, concrete, inv_eps: np.ndarray, file: str = "scene") -> tuple[np.ndarray, int]:
    """((B,) r of each breakable beam's saw-tooth, its teeth): in tension each beam dissipates G_F
    over its section whatever its length l, G_F / (E_b eps_cr^2 l / 2) brittle energies
    (beams.tooth_ratio). Teeth: concrete.teeth, or the fewest that can hold it. r = 0 for beams
    that never break."""
    breakable = inv_eps > 0
    brittle = 0.5 * concrete.E_b * concrete.eps_cr**2 * lat.beam_length
    need = np.where(breakable, concrete.G_F / brittle, 1.0)
    if np.any(need < 1.0):
        raise TdemError(file, "concrete.G_F", "is below what a brittle beam of this lattice already "
                        f"dissipates (up to {brittle[breakable].max():.3g} J/m^2 at this cell size)", concrete.G_F)
    teeth = concrete.teeth or teeth_for(float(need.max()))
    if tooth_capacity(teeth) < need.max():
        raise TdemError(file, "concrete.teeth", f"too few for G_F = {concrete.G_F:g} J/m^2 at this cell "
                        f"size: the longest beams need {need.max():.3g} brittle energies, {teeth} teeth "
                        f"hold {tooth_capacity(teeth):.3g} (at least {teeth_for(float(need.max()))} teeth)", teeth)
    return np.where(breakable, tooth_ratio(need, teeth), 0.0), teeth


def composite_chain_links(lat: Lattice, bar: int) -> np.ndarray:
    """(B,) bool: the concrete links of bar ``bar`` that have a steel beam beside them (the
    links between consecutive bar particles under link = "parallel" or "composite")."""
    n = lat.particle_count
    nodes = lat.beam_nodes
    if np.any(lat.beam_kind == KIND_BOND):          # steel between steel nodes: their particles'
        from .bond import steel_hosts
        nodes = np.sort(steel_hosts(lat)[nodes], axis=1)
    code = nodes[:, 0].astype(np.int64) * n + nodes[:, 1]
    steel = (lat.beam_kind == KIND_STEEL) & (lat.beam_bar == bar)
    return (lat.beam_kind != KIND_STEEL) & (lat.beam_kind != KIND_BOND) & np.isin(code, code[steel])


def plate_beams(lat: Lattice, plate, file: str = "scene") -> np.ndarray:
    """(B,) bool: the concrete and interface beams with both ends in the plate's region (steel
    beams keep their own sections)."""
    members = np.zeros(lat.particle_count, dtype=bool)
    members[region_particles(plate.region, lat.points, lat.cell_index)] = True
    inside = members[lat.beam_nodes[:, 0]] & members[lat.beam_nodes[:, 1]]
    inside &= lat.beam_kind != KIND_STEEL
    if not np.any(inside):
        raise TdemError(file, plate.key + ".region", "holds no beam (needs two linked particles)",
                        plate.region.describe())
    return inside

# ---------------------------------------------------------------- the saw-tooth softening law

def tooth_strain(stage: np.ndarray, ratio: np.ndarray) -> np.ndarray:
    """eps_i / eps_cr of the saw-tooth softening (Rots' sequentially linear law, docs/model.md): at
    stage i the beam has 2^-i of its stiffness and breaks again where that secant meets the
    linear softening line from (eps_cr, f_t) to (r eps_cr, 0): r / (2^-i (r - 1) + 1)."""
    return ratio / (2.0 ** -np.asarray(stage, dtype=np.float64) * (ratio - 1.0) + 1.0)


def tooth_energy(ratio: np.ndarray, teeth: int) -> np.ndarray:
    """Energy a beam dissipates in tension over its teeth and final break, in units of its
    brittle energy E A eps_cr^2 l / 2: sum over i < N of (2^-i - 2^-(i+1)) (eps_i/eps_cr)^2 plus
    2^-N (eps_N/eps_cr)^2 (1 at r = 1: the brittle beam)."""
    i = np.arange(teeth)
    e = tooth_strain(i[:, None], np.atleast_1d(ratio)[None, :]) ** 2
    last = tooth_strain(np.full(1, teeth), np.atleast_1d(ratio)) ** 2
    return np.sum(2.0 ** -(i[:, None] + 1.0) * e, axis=0) + 2.0 ** -teeth * last


def tooth_capacity(teeth: int) -> float:
    """The most a saw-tooth of N teeth can dissipate, in brittle energies (r -> inf:
    eps_i -> 2^i eps_cr): (2^N - 1) / 2 + 2^N."""
    return (2.0**teeth - 1.0) / 2.0 + 2.0**teeth


def teeth_for(target: float) -> int:
    """The fewest teeth whose capacity holds ``target`` brittle energies with a 25 % margin."""
    n = 1
    while tooth_capacity(n) < 1.25 * target:
        n += 1
    return n


def tooth_ratio(target: np.ndarray, teeth: int) -> np.ndarray:
    """The r of each beam whose saw-tooth dissipates ``target`` brittle energies (1 <= target <
    tooth_capacity): a bisection in log r on the increasing tooth_energy, to 1e-12 relative."""
    target = np.asarray(target, dtype=np.float64)
    lo, hi = np.zeros_like(target), np.full_like(target, 60.0)      # log r in [0, 60]
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        low = tooth_energy(np.exp(mid), teeth) < target
        lo, hi = np.where(low, mid, lo), np.where(low, hi, mid)
        if np.all(hi - lo <= 1e-13):
            break
    return np.exp(0.5 * (lo + hi))
