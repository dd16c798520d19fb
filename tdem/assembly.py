"""Global stiffness (CSC), the dof map with supports and imposed displacements, rigid-body modes."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .beams import element_matrices
from .errors import TdemError
from .geometry import region_particles
from .model import Model
from .scene import DOF_NAMES


@dataclass(frozen=True)
class DofMap:
    """Which dofs are free, which are imposed, and the unit imposed pattern.

    Dof number of particle p, component k: p * nd + k.
    """

    nd: int
    total: int
    constrained: np.ndarray = field(repr=False)      # (total,) bool
    pattern: np.ndarray = field(repr=False)          # (total,) unit imposed values (0 on supports)
    support_particles: np.ndarray = field(repr=False)
    load_particles: np.ndarray = field(repr=False)
    free: np.ndarray = field(repr=False)             # free dof numbers, increasing
    fixed: np.ndarray = field(repr=False)            # constrained dof numbers, increasing

    @property
    def free_index(self) -> np.ndarray:
        """(total,) position of each dof among the free ones, -1 for constrained."""
        out = np.full(self.total, -1)
        out[self.free] = np.arange(len(self.free))
        return out

    def scatter(self, u_free: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """Full displacement (N, nd) from the free solution plus the imposed pattern."""
        u = self.pattern * scale
        u[self.free] = u_free
        return u.reshape(-1, self.nd)


def make_dofmap(nd: int, n: int, constraints: list[tuple[np.ndarray, int, float, str]],
                file: str = "") -> DofMap:
    """Dof map from (particles, component, value, key) constraints; value 0 is a support.

    Raises TdemError when one dof gets two different values.
    """
    total = n * nd
    constrained = np.zeros(total, dtype=bool)
    pattern = np.zeros(total)
    owner = np.full(total, "", dtype=object)
    support, load = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    for parts, comp, value, key in constraints:
        dofs = parts * nd + comp
        clash = constrained[dofs] & (pattern[dofs] != value)
        if np.any(clash):
            other = owner[dofs[np.argmax(clash)]]
            raise TdemError(file, key, f"imposes a different value on a dof already set by {other}",
                            value)
        constrained[dofs] = True
        pattern[dofs] = value
        owner[dofs] = key
        (load if value != 0 else support)[parts] = True
    return DofMap(nd, total, constrained, pattern, np.flatnonzero(support), np.flatnonzero(load),
                  np.flatnonzero(~constrained), np.flatnonzero(constrained))


def scene_dofmap(scene, lat) -> DofMap:
    """The scene's supports (fixed dofs) and loads (unit imposed pattern)."""
    names = DOF_NAMES[scene.dim]
    cons = []
    for s in scene.supports:
        parts = region_particles(s.region, lat.points, lat.cell_index)
        _nonempty(scene, s.region, parts)
        cons += [(parts, names.index(f), 0.0, s.region.key.rsplit(".", 1)[0]) for f in s.fix]
    for ld in scene.loads:
        parts = region_particles(ld.region, lat.points, lat.cell_index)
        _nonempty(scene, ld.region, parts)
        if len(parts) == lat.particle_count:
            raise TdemError(scene.path, ld.region.key, "selects every particle: the imposed "
                            "displacement moves the specimen as a rigid body and strains no "
                            "beam (load a face or a box)", ld.region.describe())
        cons += [(parts, names.index(k), v, ld.region.key.rsplit(".", 1)[0])
                 for k, v in ld.displacement]
    return make_dofmap(len(names), lat.particle_count, cons, str(scene.path))


def _nonempty(scene, region, parts):
    if len(parts) == 0:
        raise TdemError(scene.path, region.key, "selects no particle", region.describe())


def element_stack(model: Model) -> np.ndarray:
    """Element matrices of every beam (B, 2 nd, 2 nd)."""
    lat = model.lattice
    ke = element_matrices(lat.dim, lat.beam_normal, lat.beam_length, model.ea, model.ei, model.gj)
    if model.bond is not None:                      # bond links: all their stiffness (tdem.bond), at their stages
        ke[model.bond.beams] += model.bond.element_matrices(lat.dim)
    return ke


def beam_dofs(model: Model, beams: np.ndarray) -> np.ndarray:
    """(len(beams), 2 nd) global dof numbers of the given beams."""
    nd = model.dofs_per_particle
    nodes = model.lattice.beam_nodes[beams]
    return (nodes[:, :, None] * nd + np.arange(nd)).reshape(len(beams), 2 * nd)


def assemble(model: Model, active: np.ndarray | None = None,
             ke: np.ndarray | None = None) -> sp.csc_matrix:
    """Global K (total x total, CSC) summed over the active beams (all when None); ``ke``: the
    model's element_stack, when the caller has it already."""
    lat = model.lattice
    beams = np.arange(lat.beam_count) if active is None else np.flatnonzero(active)
    ke = element_stack(model) if ke is None else ke
    if active is not None:                          # all beams: the stack itself, not a copy
        ke = ke[beams]
    dofs = beam_dofs(model, beams)
    total = lat.particle_count * model.dofs_per_particle
    if total <= np.iinfo(np.int32).max:
        dofs = dofs.astype(np.int32)    # the index type scipy takes them in: no int64 copies
    m = dofs.shape[1]
    rows = np.repeat(dofs, m, axis=1).ravel()
    cols = np.tile(dofs, (1, m)).ravel()
    return sp.csc_matrix((ke.ravel(), (rows, cols)), shape=(total, total))


def rigid_modes(points: np.ndarray, dim: int, center: np.ndarray | None = None) -> np.ndarray:
    """Rigid-body modes (N nd, 3 or 6) of a set of particles, rotations about ``center``.

    Columns: translations, then rotations (about z in 2D; x, y, z in 3D) scaled by the set's
    size so that all columns have comparable norms.
    """
    n = len(points)
    c = points.mean(axis=0) if center is None else center
    rel = points - c
    scale = float(np.abs(rel).max()) or 1.0
    if dim == 2:
        modes = np.zeros((n, 3, 3))
        modes[:, 0, 0] = modes[:, 1, 1] = 1.0
        modes[:, 0, 2], modes[:, 1, 2], modes[:, 2, 2] = -rel[:, 1] / scale, rel[:, 0] / scale, 1 / scale
        return modes.reshape(3 * n, 3)
    modes = np.zeros((n, 6, 6))
    for k in range(3):
        modes[:, k, k] = 1.0
        axis = np.eye(3)[k]
        modes[:, :3, 3 + k] = np.cross(axis, rel) / scale
        modes[:, 3 + k, 3 + k] = 1.0 / scale
    return modes.reshape(6 * n, 6)


def free_mode_basis(points: np.ndarray, dim: int, constrained: np.ndarray) -> np.ndarray:
    """The rigid-body motions of a particle set that its constrained dofs (nd per particle,
    flattened, bool) leave free: (N nd, f), orthonormal combinations of rigid_modes' columns."""
    modes = rigid_modes(points, dim)
    held = modes[constrained]
    if held.size == 0:
        return modes
    _, sv, vt = np.linalg.svd(held, full_matrices=True)
    rank = int(np.sum(sv > 1e-9 * max(sv[0], 1e-300)))
    return modes @ vt[rank:].T


def free_rigid_modes(points: np.ndarray, dim: int, constrained: np.ndarray) -> int:
    """Number of rigid-body modes of a particle set left free by its constrained dofs."""
    return free_mode_basis(points, dim, constrained).shape[1]


MODE_NAMES = {2: ("x translation", "y translation", "rotation about z"),
              3: ("x translation", "y translation", "z translation",
                  "rotation about x", "rotation about y", "rotation about z")}


def check_supports(scene, lat, dofmap: DofMap) -> None:
    """Exit-2 error when supports and loads leave a rigid-body mode of the lattice free."""
    held = dofmap.constrained.reshape(-1, dofmap.nd).ravel()
    modes = rigid_modes(lat.points, lat.dim)
    sub = modes[held]
    free_count = free_rigid_modes(lat.points, lat.dim, held)
    if free_count == 0:
        return
    _, sv, vt = np.linalg.svd(sub, full_matrices=True) if sub.size else (None, np.zeros(0), np.eye(modes.shape[1]))
    rank = int(np.sum(sv > 1e-9 * max(sv[0] if len(sv) else 0, 1e-300)))
    null = vt[rank:]
    names = MODE_NAMES[lat.dim]
    worst = names[int(np.argmax(np.abs(null[0])))]
    described = "; ".join(f"{s.region.describe()}: {' '.join(s.fix)}" for s in scene.supports)
    raise TdemError(scene.path, "support",
                    f"supports leave a rigid-body mode free ({worst}); fix more dofs", described)
