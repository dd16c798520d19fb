"""A lattice as a bonded-particle model for explicit peers (LAMMPS BPM, tools/bench/bench_peer.py):
the bond stiffnesses and strengths of the beams, and the scaled masses of an explicit run."""
from __future__ import annotations

import numpy as np

from ..assembly import assemble
from ..model import Model


def bpm_bonds(model: Model) -> dict[str, np.ndarray]:
    """The linearized BPM rotational bond of each beam, (B,) arrays.

    ``kr = EA/l`` (N/m), ``ks = 12 EI/l^3`` (N/m, on the shear of the bond less the mean
    rotation of its ends), ``kb = EI/l`` and ``kt = GJ/l`` (N m/rad, on the relative rotation),
    ``fcr = EA eps_cr`` (N, the tensile force that breaks it; inf for beams that never break).
    Rotation never breaks a bond here: the peer's rule matches tdem's only at theta_cr -> inf.
    """
    l = model.lattice.beam_length
    inv = model.inv_eps_cr
    fcr = np.divide(model.ea, inv, out=np.full(len(l), np.inf), where=inv > 0)
    return {"kr": model.ea / l, "ks": 12.0 * model.ei / l**3, "kb": model.ei / l,
            "kt": model.gj / l, "fcr": fcr}


def bpm_element_matrices(dim: int, normal, length, kr, ks, kb, kt) -> np.ndarray:
    """Element matrices (B, 2 nd, 2 nd) of linearized BPM rotational bonds, in the dof order
    of :func:`tdem.beams.element_matrices`: a normal spring kr, a shear spring ks on
    (u_j - u_i) less l/2 (r_i + r_j) x n, whose force acts at mid-bond, a bending spring kb and a
    twisting spring kt on r_j - r_i (LAMMPS bond_style bpm/rotational, Wang 2009)."""
    n = np.zeros((len(length), 3))
    n[:, :dim] = normal
    l, kr, ks, kb, kt = (np.asarray(x, dtype=np.float64)[:, None, None]
                         for x in (length, kr, ks, kb, kt))
    nn = n[:, :, None] * n[:, None, :]
    q = np.eye(3)[None] - nn
    s = np.zeros((len(n), 3, 3))                  # s @ v = n x v
    s[:, 0, 1], s[:, 0, 2], s[:, 1, 2] = -n[:, 2], n[:, 1], -n[:, 0]
    s -= s.transpose(0, 2, 1)
    kuu, c = kr * nn + ks * q, ks * l / 2.0
    k_rot = ks * l**2 / 4.0 * q
    blocks = {(0, 0): kuu, (0, 2): -kuu, (2, 2): kuu, (0, 1): -c * s, (0, 3): -c * s,
              (2, 1): c * s, (2, 3): c * s, (1, 1): k_rot + kt * nn + kb * q,
              (1, 3): k_rot - kt * nn - kb * q, (3, 3): k_rot + kt * nn + kb * q}
    k = np.zeros((len(n), 12, 12))
    for (r, col), m in blocks.items():
        k[:, 3 * r:3 * r + 3, 3 * col:3 * col + 3] = m
        k[:, 3 * col:3 * col + 3, 3 * r:3 * r + 3] = m.transpose(0, 2, 1)
    keep = [0, 1, 5, 6, 7, 11] if dim == 2 else slice(None)
    return k[:, keep][:, :, keep]


def scaled_masses(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """Mass and rotational inertia per particle, (N,) each, for an explicit run at time step 1:
    each particle's translational (rotational) dofs get the largest absolute row sum of K over
    them, so Gershgorin bounds the highest frequency of M^-1 K by 1 rad per unit time and the
    central-difference step is stable up to 2 (mass scaling: the static answer is unchanged)."""
    nd = model.dofs_per_particle
    rows = np.asarray(abs(assemble(model)).sum(axis=1)).ravel().reshape(-1, nd)
    tr = 2 if model.dim == 2 else 3
    return rows[:, :tr].max(axis=1), rows[:, tr:].max(axis=1)


def path_work(u_k: np.ndarray, f_k: np.ndarray, u_end: float, samples: int = 20001) -> float:
    """Work (J) of a rising imposed displacement from 0 to ``u_end`` along the quasi-static path
    of an event sequence (u_k, f_k): between events the state before event k, F(u) = u f_k / u_k,
    k the first event whose displacement reaches u (after a snap-back, the next one past the
    largest displacement so far)."""
    u_k, f_k = np.asarray(u_k, dtype=np.float64), np.asarray(f_k, dtype=np.float64)
    u = np.linspace(0.0, u_end, samples)
    k = np.minimum(np.searchsorted(np.maximum.accumulate(u_k), u), len(u_k) - 1)
    return float(np.trapezoid(u * f_k[k] / u_k[k], u))
