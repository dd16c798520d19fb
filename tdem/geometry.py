"""Solids (boxes and watertight trimesh solids), named particle regions, rebar polylines."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import TdemError
from .scene import LENGTH, Region, Scene, check_points_inside


@dataclass(frozen=True)
class Solid:
    """The domain: an axis-aligned box [lo, hi], or a watertight trimesh solid."""

    dim: int
    lo: np.ndarray
    hi: np.ndarray
    mesh: object = field(default=None, repr=False)   # trimesh.Trimesh or None

    @property
    def size(self) -> np.ndarray:
        return self.hi - self.lo

    @property
    def volume(self) -> float:
        return float(self.mesh.volume) if self.mesh is not None else float(np.prod(self.size))

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(M, d) points -> (M,) bool: inside the solid (boundary included for boxes)."""
        if self.mesh is None:
            return np.all((points >= self.lo) & (points <= self.hi), axis=1)
        return self.mesh.contains(points)

    def mirror(self, points: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
        """Mirror images of the nuclei lying within ``reach`` of the boundary.

        Returns (images (K, d), owner (K,) index of the mirrored nucleus). For a box the images
        across each face clip the Voronoi cells exactly; for a trimesh solid each nearby nucleus
        is mirrored across its closest surface point.
        """
        if self.mesh is None:
            images, owners = [], []
            for axis in range(self.dim):
                for plane in (self.lo[axis], self.hi[axis]):
                    near = np.flatnonzero(np.abs(points[:, axis] - plane) < reach)
                    img = points[near].copy()
                    img[:, axis] = 2.0 * plane - img[:, axis]
                    images.append(img)
                    owners.append(near)
            return np.concatenate(images), np.concatenate(owners)
        closest, distance, _ = self.mesh.nearest.on_surface(points)
        near = np.flatnonzero((distance < reach) & (distance > 0))
        return 2.0 * closest[near] - points[near], near


def make_solid(scene: Scene) -> Solid:
    """Build the scene's solid; a mesh file must load with trimesh and be watertight."""
    geo = scene.geometry
    if geo.mesh is None:
        box = np.asarray(geo.box, dtype=np.float64)
        return Solid(scene.dim, np.zeros(scene.dim), box)
    lo, hi, mesh = _mesh_bounds(load_mesh(scene.path, geo.mesh))
    if not np.all((LENGTH[0] <= hi - lo) & (hi - lo <= LENGTH[1])):
        raise TdemError(scene.path, "geometry.mesh", f"the solid's bounding box edges must be in "
                        f"[{LENGTH[0]:g}, {LENGTH[1]:g}] m", (hi - lo).tolist())
    check_points_inside(scene.path, (*scene.supports, *scene.loads, *scene.plates), lo, hi)
    return Solid(3, lo, hi, mesh)


def load_mesh(scene_path: Path, mesh_path: Path):
    import trimesh
    key = "geometry.mesh"
    try:
        mesh = trimesh.load(str(mesh_path), force="mesh")
    except Exception:  # noqa: BLE001 - any loader failure is a bad file
        raise TdemError(scene_path, key, "not a solid trimesh can load", str(mesh_path)) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise TdemError(scene_path, key, "not a triangle mesh", str(mesh_path))
    if not mesh.is_watertight or mesh.volume <= 0:
        raise TdemError(scene_path, key, "not a watertight solid", str(mesh_path))
    return mesh


def _mesh_bounds(mesh):
    lo, hi = (np.asarray(b, dtype=np.float64) for b in mesh.bounds)
    return lo, hi, mesh


def region_particles(region: Region, points: np.ndarray, cell_index: np.ndarray) -> np.ndarray:
    """Indices (sorted) of the particles in a region.

    Parameters
    ----------
    points : (N, d) nuclei, m.
    cell_index : (N, d) grid cell of each nucleus; face regions are its first/last layer.
    """
    if region.kind == "face":
        axis = "xyz".index(region.face[0])
        layer = cell_index[:, axis]
        target = layer.min() if region.face.endswith("min") else layer.max()
        return np.flatnonzero(layer == target)
    if region.kind == "box":
        lo, hi = np.asarray(region.lo), np.asarray(region.hi)
        return np.flatnonzero(np.all((points >= lo) & (points <= hi), axis=1))
    d2 = np.sum((points - np.asarray(region.point)) ** 2, axis=1)
    return np.array([int(np.argmin(d2))])


def polyline_closest(points: np.ndarray, polyline: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest points on a polyline.

    Returns (closest (M, d), arc-length parameter s (M,) of each, m from the first vertex).
    """
    a, b = polyline[:-1], polyline[1:]
    seg = b - a
    seg_len = np.linalg.norm(seg, axis=1)
    start = np.concatenate([[0.0], np.cumsum(seg_len)[:-1]])
    rel = points[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("msd,sd->ms", rel, seg) / seg_len**2, 0.0, 1.0)
    foot = a[None] + t[..., None] * seg[None]
    dist = np.linalg.norm(points[:, None, :] - foot, axis=2)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(points))
    return foot[rows, best], start[best] + t[rows, best] * seg_len[best]


def polyline_point(polyline: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points at arc length ``s`` (M,) along a polyline."""
    seg_len = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    s = np.clip(s, 0.0, cum[-1])
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg_len) - 1)
    t = (s - cum[k]) / seg_len[k]
    return polyline[k] + t[:, None] * (polyline[k + 1] - polyline[k])
