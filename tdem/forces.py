"""Beam forces and reactions of a recorded state: axial force N, shear force V, bending moments,
torsion, steel stress per beam; the force and moment each support and load region carries.

Numpy only (no Taichi): the closed-form end forces of tdem.beams, evaluated on arrays. Units SI:
N, N m, Pa. Sign conventions (docs/outputs.md): for a beam i -> j with unit axis n,

* N = F_j . n, positive in tension;
* 2D: V = F_j . t with t = (-n_y, n_x); M_i, M_j the bending moment at the two ends, the moment
  the j-side part of the beam exerts on the i-side part (counter-clockwise positive, which is
  M = EI v'' in the beam's (n, t) frame: positive when the beam bends concave towards t), linear
  along the beam: M(x) = M_i + (M_j - M_i) x / l;
* 3D: V = |F_j - N n| (magnitude), T = M(x) . n the torsion, M_i, M_j the magnitudes of the
  bending moment (the part normal to n) at the ends;
* M = max(|M_i|, |M_j|): the largest bending moment along the beam;

F_j, M_j being the force and moment the particle at end j applies to the beam (the beam's
entries of K u). A reaction is K u summed over a region's held dofs: the force the support or
the loading device applies to the specimen.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import BeamState

FORCE_FIELDS = {2: ("N", "V", "M", "M_i", "M_j"), 3: ("N", "V", "M", "M_i", "M_j", "T")}
REACTION_COLUMNS = ("event", "load_factor", "region", "role", "particles",
                    "Fx", "Fy", "Fz", "Mx", "My", "Mz")


@dataclass(frozen=True)
class Sections:
    """The stiffness each beam has at a recorded state: EA (N), EI (N m^2), GJ (N m^2), zero
    for broken beams; ``contact``: broken beams that carry EA/l in compression (closed cracks)."""

    ea: np.ndarray
    ei: np.ndarray
    gj: np.ndarray
    contact_ea: np.ndarray          # (B,) EA of broken beams in contact, 0 elsewhere
    bond: object = None             # tdem.bond.BondLinks at the state's stages (bond = "slip", link = "embedded"), or None


def sections(model, beam_state: np.ndarray, yield_stage: np.ndarray | None = None,
             tooth: np.ndarray | None = None, contact: np.ndarray | None = None,
             bond_stage: np.ndarray | None = None) -> Sections:
    """The sections of a state: elastic, less the secant steps of yielding steel
    (beams.secant_ratio at ``yield_stage``) and the halvings of saw-tooth concrete (2^-tooth),
    zero where ``beam_state`` is BROKEN (unless ``contact`` says the closed crack carries
    compression: then EA in compression only)."""
    from .beams import secant_ratio
    ea, ei, gj = model.ea.copy(), model.ei.copy(), model.gj.copy()
    if model.yield_strain is not None and yield_stage is not None:
        steel = np.flatnonzero(np.isfinite(model.yield_strain))
        ea[steel] *= secant_ratio(yield_stage[steel], model.yield_strain[steel], model.hardening[steel])
    if model.soften is not None and tooth is not None:
        share = 2.0 ** -np.asarray(tooth, dtype=np.float64)
        ea, ei, gj = ea * share, ei * share, gj * share
    bond = None
    if model.bond is not None:      # the bond links at their stages (stage 0 when not given)
        bond = model.bond.at(bond_stage if bond_stage is not None else np.zeros(model.bond.count, dtype=np.int64))
    broken = beam_state == BeamState.BROKEN
    closed = broken & (contact if contact is not None else False)
    contact_ea = np.where(closed, model.ea, 0.0)
    ea, ei, gj = (np.where(broken, 0.0, a) for a in (ea, ei, gj))
    return Sections(ea, ei, gj, contact_ea, bond)


def bond_link_forces(lat, sec: Sections, u: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """((L,) slip, (L, 2 nd) K_e u_e on each bond link's particle and steel node: tdem.bond, the
    kernels hold none of it), or None."""
    if sec.bond is None:
        return None
    return sec.bond.slip_and_forces(u, lat.beam_nodes[sec.bond.beams])


def end_forces(dim: int, normal, length, ea, ei, gj, u: np.ndarray, nodes: np.ndarray):
    """(F_i, M_i, F_j, M_j) of every beam: the forces (B, d) and moments ((B,) in 2D, (B, 3) in
    3D) that the end particles apply to the beam, the closed form of tdem.beams (K_e u_e).

    u : (N, nd) displacements and rotations of the particles (m, rad).
    """
    n = np.asarray(normal, float)
    l, ea, ei, gj = (np.asarray(a, float) for a in (length, ea, ei, gj))
    d = u[nodes[:, 1], :dim] - u[nodes[:, 0], :dim]
    c = 6.0 * ei / l**2
    axial = (ea / l) * np.einsum("ij,ij->i", n, d)
    if dim == 2:
        t = np.column_stack([-n[:, 1], n[:, 0]])
        ri, rj = u[nodes[:, 0], 2], u[nodes[:, 1], 2]
        td = np.einsum("ij,ij->i", t, d)
        f_i = -axial[:, None] * n + ((-12.0 * ei / l**3) * td + c * (ri + rj))[:, None] * t
        m_i = -c * td + (ei / l) * (4.0 * ri + 2.0 * rj)
        m_j = -c * td + (ei / l) * (2.0 * ri + 4.0 * rj)
        return f_i, m_i, -f_i, m_j
    ri, rj = u[nodes[:, 0], 3:6], u[nodes[:, 1], 3:6]
    dq = d - np.einsum("ij,ij->i", n, d)[:, None] * n
    f_i = -axial[:, None] * n - (12.0 * ei / l**3)[:, None] * dq - c[:, None] * np.cross(n, ri + rj)
    a, b = 4.0 * ri + 2.0 * rj, 2.0 * ri + 4.0 * rj
    tw = (gj / l) * np.einsum("ij,ij->i", n, ri - rj)
    nd_ = np.cross(n, d)
    m_i = -c[:, None] * nd_ + tw[:, None] * n + (ei / l)[:, None] * (a - np.einsum("ij,ij->i", n, a)[:, None] * n)
    m_j = -c[:, None] * nd_ - tw[:, None] * n + (ei / l)[:, None] * (b - np.einsum("ij,ij->i", n, b)[:, None] * n)
    return f_i, m_i, -f_i, m_j


def contact_forces(lat, contact_ea: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(B,) axial force (N, <= 0) of closed cracks: EA/l min(0, (u_j - u_i) . n)."""
    from .lattice import axial_jump
    on = contact_ea > 0
    out = np.zeros(lat.beam_count)
    if np.any(on):
        gap = axial_jump(u, lat.beam_nodes[on], lat.beam_normal[on])
        out[on] = contact_ea[on] / lat.beam_length[on] * np.minimum(gap, 0.0)
    return out


def beam_forces(lat, sec: Sections, u: np.ndarray) -> dict[str, np.ndarray]:
    """Per-beam N, V, M, M_i, M_j (and T in 3D), each (B,), in N and N m (module docstring)."""
    f_i, m_i, f_j, m_j = end_forces(lat.dim, lat.beam_normal, lat.beam_length, sec.ea, sec.ei,
                                    sec.gj, u, lat.beam_nodes)
    n = lat.beam_normal
    axial = np.einsum("ij,ij->i", f_j, n) + contact_forces(lat, sec.contact_ea, u)
    link = bond_link_forces(lat, sec, u)
    if link is not None:            # a bond link's N: its force along the bar, k_a times its slip
        axial[sec.bond.beams] = sec.bond.current() * link[0]
    if lat.dim == 2:
        t = np.column_stack([-n[:, 1], n[:, 0]])
        shear = np.einsum("ij,ij->i", f_j, t)
        end_i, end_j = -m_i, m_j
        out = {"N": axial, "V": shear, "M_i": end_i, "M_j": end_j}
    else:
        shear = np.linalg.norm(f_j - np.einsum("ij,ij->i", f_j, n)[:, None] * n, axis=1)
        torsion = -np.einsum("ij,ij->i", m_i, n)
        bend = [np.linalg.norm(m - np.einsum("ij,ij->i", m, n)[:, None] * n, axis=1) for m in (m_i, m_j)]
        out = {"N": axial, "V": shear, "M_i": bend[0], "M_j": bend[1], "T": torsion}
    out["M"] = np.maximum(np.abs(out["M_i"]), np.abs(out["M_j"]))
    return {k: out[k] for k in FORCE_FIELDS[lat.dim]}


def steel_stress(lat, axial: np.ndarray, bar_area: np.ndarray) -> np.ndarray:
    """(B,) N / A_s on steel beams (Pa, tension positive), 0 on every other beam. ``bar_area``:
    (bars,) cross-section of each bar (m^2)."""
    from .lattice import KIND_STEEL
    out = np.zeros(lat.beam_count)
    steel = (lat.beam_kind == KIND_STEEL) & (lat.beam_bar >= 0)
    if np.any(steel) and len(bar_area):
        out[steel] = axial[steel] / np.asarray(bar_area, float)[lat.beam_bar[steel]]
    return out


def nodal_forces(lat, sec: Sections, u: np.ndarray) -> np.ndarray:
    """(N, nd) K u: the sum of the end forces and moments of the beams at each particle (the
    external force that holds it where it is; ~0 on free dofs, the reaction on held ones)."""
    nd = 3 if lat.dim == 2 else 6
    d = lat.dim
    f_i, m_i, f_j, m_j = end_forces(d, lat.beam_normal, lat.beam_length, sec.ea, sec.ei, sec.gj,
                                    u, lat.beam_nodes)
    axial = contact_forces(lat, sec.contact_ea, u)[:, None] * lat.beam_normal
    f_i, f_j = f_i - axial, f_j + axial
    out = np.zeros((lat.particle_count, nd))
    i, j = lat.beam_nodes[:, 0], lat.beam_nodes[:, 1]
    for k in range(d):
        out[:, k] = np.bincount(i, f_i[:, k], lat.particle_count) + np.bincount(j, f_j[:, k], lat.particle_count)
    if d == 2:
        out[:, 2] = np.bincount(i, m_i, lat.particle_count) + np.bincount(j, m_j, lat.particle_count)
    else:
        for k in range(3):
            out[:, 3 + k] = np.bincount(i, m_i[:, k], lat.particle_count) + \
                np.bincount(j, m_j[:, k], lat.particle_count)
    link = bond_link_forces(lat, sec, u)
    if link is not None:            # the bond links: K u on their ends
        np.add.at(out, lat.beam_nodes[sec.bond.beams, 0], link[1][:, :nd])
        np.add.at(out, lat.beam_nodes[sec.bond.beams, 1], link[1][:, nd:])
    return out


def region_reaction(forces: np.ndarray, parts: np.ndarray, held: np.ndarray) -> np.ndarray:
    """(6,) Fx, Fy, Fz, Mx, My, Mz: ``forces`` (N, nd) summed over ``parts`` on the components
    the region holds (``held`` (nd,) bool), the others left out (N, N m; 2D: Fz = Mx = My = 0)."""
    nd = forces.shape[1]
    total = np.where(np.asarray(held, bool)[None, :], forces[parts], 0.0).sum(axis=0)
    out = np.zeros(6)
    if nd == 3:
        out[[0, 1, 5]] = total
    else:
        out[:] = total
    return out


def reaction_rows(event: int, load_factor: float, regions, forces: np.ndarray) -> list[list]:
    """reactions.csv rows of one state: ``regions`` (name, role, particles, held components)
    in scene order."""
    return [[int(event), float(load_factor), name, role, len(parts),
             *region_reaction(forces, parts, held).tolist()]
            for name, role, parts, held in regions]


def reactions_csv(rows: list[list]) -> str:
    lines = [",".join(REACTION_COLUMNS)]
    lines += [f"{r[0]},{r[1]!r},{r[2]},{r[3]},{r[4]}," + ",".join(repr(float(x)) for x in r[5:])
              for r in rows]
    return "\n".join(lines) + "\n"


def read_reactions(path) -> list[list]:
    """reactions.csv -> rows as reactions_csv takes them (the floats round-trip exactly); a
    ValueError for a file that is not one tdem wrote (another header, a row of another width, a
    value that does not parse or is not finite). The file is written whole (io.atomic_write), so
    no partial row is expected after a kill."""
    rows = []
    with open(path, encoding="utf-8", errors="replace") as fh:
        if next(fh, "").rstrip("\r\n") != ",".join(REACTION_COLUMNS):
            raise ValueError(f"reactions.csv: its header is not {','.join(REACTION_COLUMNS)!r}")
        for k, line in enumerate(fh, start=2):
            c = line.rstrip("\r\n").split(",")
            try:
                if len(c) != len(REACTION_COLUMNS):
                    raise ValueError
                row = [int(c[0]), float(c[1]), c[2], c[3], int(c[4]), *map(float, c[5:])]
            except ValueError:
                raise ValueError(f"reactions.csv: line {k} is not a row of "
                                 f"{len(REACTION_COLUMNS)} columns as tdem writes them") from None
            if not np.isfinite([row[1], *row[5:]]).all():
                raise ValueError(f"reactions.csv: line {k} holds a value that is not finite")
            rows.append(row)
    return rows
