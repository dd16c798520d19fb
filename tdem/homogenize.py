"""Virtual uniaxial tension along each axis of a box: the lattice's E and nu (``kind =
"homogenize"``, docs/user-guide.md)."""
from __future__ import annotations

import numpy as np

from .assembly import assemble, make_dofmap
from .errors import NumericalError, TdemError
from .geometry import Solid
from .lattice import KIND_STEEL
from .model import Model
from .solver import Factor

STRAIN = 1e-4      # imposed normal strain; the problem is linear, only round-off depends on it


def axis_layers(lat, axis: int) -> tuple[np.ndarray, np.ndarray]:
    layer = lat.cell_index[:, axis]
    return np.flatnonzero(layer == layer.min()), np.flatnonzero(layer == layer.max())


def uniaxial(model: Model, solid: Solid, axis: int, k=None) -> tuple[float, float]:
    """(E, nu) from tension along ``axis``: normal displacement on the first and last layers,
    the particle nearest the centre pinned against the remaining rigid motions.

    nu is the mean over the lateral axes of -eps_lateral / eps_axial; eps_lateral from the mean
    lateral displacement of the two lateral layers.
    """
    return tension_test(model, solid, axis, k)[:2]


def tension_test(model: Model, solid: Solid, axis: int, k=None) -> tuple[float, float, float, np.ndarray]:
    """``uniaxial``'s (E, nu), the relative residual ||K_ff u_f - b|| / ||b|| of its solve and
    the displacement (N, dofs per particle) at the imposed strain STRAIN."""
    lat = model.lattice
    dim, nd = lat.dim, model.dofs_per_particle
    first, last = axis_layers(lat, axis)
    length = lat.points[last, axis].mean() - lat.points[first, axis].mean()
    delta = STRAIN * solid.size[axis]
    centre = int(np.argmin(np.sum((lat.points - (solid.lo + solid.hi) / 2) ** 2, axis=1)))
    pin = [(np.array([centre]), c, 0.0, "pin") for c in range(dim) if c != axis]
    if dim == 3:
        pin.append((np.array([centre]), 3 + axis, 0.0, "pin"))
    dm = make_dofmap(nd, lat.particle_count,
                     [(first, axis, 0.0, "x_min"), (last, axis, delta, "x_max")] + pin)
    k = assemble(model) if k is None else k
    k_ff = k[dm.free][:, dm.free]
    rhs = -(k[dm.free][:, dm.fixed] @ dm.pattern[dm.fixed])
    u_f = Factor(k_ff.tocsc()).solve(rhs)
    residual = _relative_residual(k_ff, u_f, rhs)
    u = dm.scatter(u_f)
    reaction = (k @ u.ravel()).reshape(-1, nd)
    force = reaction[last, axis].sum()
    lateral = [b for b in range(dim) if b != axis]
    area = np.prod(solid.size[lateral]) * (lat.thickness if dim == 2 else 1.0)
    eps_axial = delta / length
    nus = []
    for b in lateral:
        lo, hi = axis_layers(lat, b)
        span = lat.points[hi, b].mean() - lat.points[lo, b].mean()
        eps_b = (u[hi, b].mean() - u[lo, b].mean()) / span
        nus.append(-eps_b / eps_axial)
    return float(force / area / eps_axial), float(np.mean(nus)), residual, u


def _relative_residual(k_ff, u_f: np.ndarray, rhs: np.ndarray) -> float:
    """||K_ff u_f - b|| / ||b||; ||K_ff u_f|| where b = 0: no free dof is loaded when every beam
    between the two imposed layers is axial (a regular grid two layers deep along the axis),
    and the free dofs stay at rest."""
    norm = float(np.linalg.norm(rhs))
    error = float(np.linalg.norm(k_ff @ u_f - rhs))
    return error / norm if norm > 0 else error


def homogenize(model: Model, solid: Solid, fields: list | None = None) -> dict:
    """E_x, E_y (, E_z) in Pa and nu_x, nu_y (, nu_z) of a box lattice, and the largest
    relative residual of the solves (``max_residual``). ``fields``, if given, receives each
    test's displacement (N, dofs per particle), along x first."""
    if not solid.is_box:
        raise TdemError("scene", "analysis.kind", "homogenize needs a box geometry", "homogenize")
    k = assemble(model)
    out, residuals = {}, []
    for axis, name in enumerate("xyz"[: model.dim]):
        e, nu, res, u = tension_test(model, solid, axis, k)
        out[f"E_{name}"], out[f"nu_{name}"] = e, nu
        residuals.append(res)
        if fields is not None:
            fields.append(u)
    return out | {"max_residual": max(residuals)}


def remeshing_beta(plain: Model, solid: Solid, reinforced: Model, chain: np.ndarray, axis: int,
                   tol: float = 1e-4) -> float:
    """The factor beta on the chain links (the concrete links between consecutive particles of
    a bar) that makes the remeshed lattice without its steel as stiff along ``axis`` as the
    plain lattice: moving nuclei onto a bar lines them up, and an aligned chain of beams is
    stiffer than the random lattice (docs/model.md, "Rebar links"). Secant iteration on
    E(beta), which is close to linear; steel beams are left out (zero stiffness). Only a
    stiffening is corrected (beta in (0, 1]): where the remeshed lattice is not stiffer along
    ``axis`` than the plain one (bars across the axis), beta is 1."""
    from dataclasses import replace
    steel = reinforced.lattice.beam_kind == KIND_STEEL
    target = uniaxial(plain, solid, axis)[0]

    def excess(beta):
        scale = np.where(chain, beta, np.where(steel, 0.0, 1.0))
        m = replace(reinforced, ea=reinforced.ea * scale, ei=reinforced.ei * scale,
                    gj=reinforced.gj * scale)
        return uniaxial(m, solid, axis)[0] / target - 1.0

    b0, b1 = 1.0, 0.8
    f0 = excess(b0)
    if f0 < tol:            # the remeshing does not stiffen this axis (a bar across it): no correction
        return 1.0
    f1 = excess(b1)
    for _ in range(8):
        if abs(f1) < tol or f1 == f0:
            break
        b0, b1, f0 = b1, b1 - f1 * (b1 - b0) / (f1 - f0), f1
        f1 = excess(b1)
    if abs(f1) >= tol or not 0.0 < b1 <= 1.0:
        raise NumericalError(f"remeshing correction did not converge (beta {b1:.4g}, E off by {f1:.2e})")
    return float(b1)
