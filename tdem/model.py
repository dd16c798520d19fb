"""Per-beam material arrays (section, stiffness, strength) built once from a lattice and a scene."""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from .lattice import KIND_INTERFACE, KIND_STEEL, Lattice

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

    @property
    def dim(self) -> int:
        return self.lattice.dim

    @property
    def dofs_per_particle(self) -> int:
        return 3 if self.dim == 2 else 6


def build_model(lat: Lattice, concrete, rebars=()) -> Model:
    """Concrete sections from the facets (MODEL.md section 2), steel and interface beams (section 6)."""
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
        a_s, i_s = np.pi * bar.diameter**2 / 4.0, np.pi * bar.diameter**4 / 64.0
        ea = np.where(steel, bar.E * a_s, ea)
        ei = np.where(steel, bar.E * i_s, ei)
        gj = np.where(steel, bar.E / (2.0 * (1.0 + NU_STEEL)) * 2.0 * i_s if lat.dim == 3 else 0.0, gj)
        inv_eps = np.where(steel, 0.0, inv_eps)
        inv_theta = np.where(steel, 0.0, inv_theta)
        interface = (lat.beam_kind == KIND_INTERFACE) & (lat.beam_bar == b)
        inv_theta = np.where(interface, 1.0 / bar.theta_cr_interface, inv_theta)
    return Model(lat, ea, ei, gj, inv_eps, inv_theta)
