"""Solids (boxes, 2D polygon outlines and watertight trimesh solids), named particle regions,
rebar polylines."""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import TdemError
from .outline import (polygon_area, polygon_closest, polygon_contains, polygon_convex,  # noqa: F401
                      polygon_perimeter, polygon_self_intersection)
from .scene import LENGTH, Region, Scene, check_points_inside

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Solid:
    """The domain: an axis-aligned box [lo, hi], a 2D polygon outline (its bounding box [lo, hi]),
    or a watertight trimesh solid (its bounding box [lo, hi])."""

    dim: int
    lo: np.ndarray
    hi: np.ndarray
    mesh: object = field(default=None, repr=False)   # trimesh.Trimesh or None
    outline: np.ndarray | None = field(default=None, repr=False)   # (V, 2) counter-clockwise

    @property
    def is_box(self) -> bool:
        return self.mesh is None and self.outline is None

    @property
    def is_convex(self) -> bool:
        if self.mesh is not None:
            return bool(self.mesh.is_convex)
        return self.outline is None or polygon_convex(self.outline)

    @property
    def size(self) -> np.ndarray:
        return self.hi - self.lo

    @property
    def volume(self) -> float:
        if self.outline is not None:
            return polygon_area(self.outline)
        return float(self.mesh.volume) if self.mesh is not None else float(np.prod(self.size))

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(M, d) points -> (M,) bool: inside the solid (boundary included for boxes and
        outlines, to 1e-12 of the outline's size)."""
        if self.outline is not None:
            return polygon_contains(self.outline, points)
        if self.mesh is None:
            return np.all((points >= self.lo) & (points <= self.hi), axis=1)
        return _in_blocks(self.mesh.contains, points, dtype=bool)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(M,) distance of each point to the surface (or outline), positive inside (trimesh's
        sign convention); only for a mesh or an outline."""
        if self.outline is not None:
            _, dist = polygon_closest(self.outline, points)
            return np.where(polygon_contains(self.outline, points), dist, -dist)
        from trimesh.proximity import signed_distance
        return signed_distance(self.mesh, points)

    def mirror(self, points: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
        """Mirror images of the nuclei lying within ``reach`` of the boundary.

        Returns (images (K, d), owner (K,) index of the mirrored nucleus). For a box the images
        across each face clip the Voronoi cells exactly; for a trimesh solid each nearby nucleus
        is mirrored across its closest surface point and across every face plane near it whose
        foot lies on a face (``_plane_images``): a flat-faced solid is clipped as a box is.
        """
        if self.outline is not None:
            return _outline_images(self.outline, points, reach, float(np.max(self.size)))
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
        found = _in_blocks(lambda p: np.column_stack(self.mesh.nearest.on_surface(p)[:2]), points, width=4)
        closest, distance = found[:, :3], found[:, 3]
        near = np.flatnonzero((distance < reach) & (distance > 0))
        images, owners = [2.0 * closest[near] - points[near]], [near]
        planes, plane_owners = _plane_images(self.mesh, points[near], reach)
        images.append(planes)
        owners.append(near[plane_owners])
        return _distinct_images(np.concatenate(images), np.concatenate(owners), float(np.max(self.size)))


QUERY_BLOCK = 1000              # points per trimesh query: its ray and nearest-point tests hold
                                # (points x candidate faces) arrays, 24 GB at once for 27,000
                                # points on a 20,480-face sphere
# Memory of the mesh queries per face of the mesh, in blocks of QUERY_BLOCK points: the peak
# resident size of the lattice of 4,000 nuclei in 1,280-, 5,120- and 20,480-face spheres grew by
# 120, 95 and 79 kB per face
BYTES_PER_FACE = 100e3


def _in_blocks(query, points: np.ndarray, dtype=float, width: int | None = None) -> np.ndarray:
    """``query`` (a trimesh test of an (M, 3) array) on blocks of QUERY_BLOCK points."""
    shape = (len(points),) if width is None else (len(points), width)
    out = np.zeros(shape, dtype=dtype)
    for a in range(0, len(points), QUERY_BLOCK):
        out[a:a + QUERY_BLOCK] = query(points[a:a + QUERY_BLOCK])
    return out


MIRROR_CHUNK = 2_000_000        # (point, face) pairs per block of _plane_images
MIRROR_POINTS = 256             # points per block: neighbours in the nuclei's grid order


def _plane_images(mesh, points: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Mirror images of ``points`` across every face plane of ``mesh`` within ``reach`` whose
    foot lies on one of its faces (coplanar faces, trimesh's ``facets``, are one plane): what the
    box's images across each face are for a mesh. A nucleus near an edge of a flat-faced solid,
    or in a solid one or two cells thick, is then cut by each face near it, not only by the
    closest. Faces are first screened by their bounding boxes against each block of points.
    Returns (images (K, 3), index of each image's point), ordered by point, then plane."""
    tri = mesh.triangles
    normal = mesh.face_normals
    plane = np.arange(len(tri))
    for k, faces in enumerate(mesh.facets):
        plane[faces] = len(tri) + k                       # one id per coplanar group
    e0, e1 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    d00, d01, d11 = (e0 * e0).sum(1), (e0 * e1).sum(1), (e1 * e1).sum(1)
    den = d00 * d11 - d01 * d01
    t_lo, t_hi = tri.min(axis=1), tri.max(axis=1)
    usable = den > 1e-12 * d00 * d11                      # a zero-area face has no plane
    tol = 1e-9
    found = []                                            # (point, plane, image) rows
    for a in range(0, len(points), MIRROR_POINTS):
        p = points[a:a + MIRROR_POINTS]
        near = np.flatnonzero(usable & np.all(t_hi >= p.min(0) - reach, axis=1)
                              & np.all(t_lo <= p.max(0) + reach, axis=1))
        for b in range(0, len(near), max(1, MIRROR_CHUNK // len(p))):
            f = near[b:b + max(1, MIRROR_CHUNK // len(p))]
            s = np.einsum("ptk,tk->pt", p[:, None, :] - tri[None, f, 0, :], normal[f])   # outward +
            pi, fj = np.nonzero((s < 0) & (s > -reach))
            fi = f[fj]
            foot = p[pi] - s[pi, fj][:, None] * normal[fi]
            w = foot - tri[fi, 0]
            d20, d21 = (w * e0[fi]).sum(1), (w * e1[fi]).sum(1)
            v = (d11[fi] * d20 - d01[fi] * d21) / den[fi]
            u = (d00[fi] * d21 - d01[fi] * d20) / den[fi]
            on = (v >= -tol) & (u >= -tol) & (u + v <= 1 + tol)
            found.append(np.column_stack([a + pi[on], plane[fi[on]], 2.0 * foot[on] - p[pi[on]]]))
    rows = np.concatenate(found) if found else np.zeros((0, 5))
    _, first = np.unique(rows[:, :2].astype(np.int64), axis=0, return_index=True)
    rows = rows[first]                                    # one image per (point, plane)
    return rows[:, 2:], rows[:, 0].astype(np.int64)


def _distinct_images(images: np.ndarray, owners: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray]:
    """The images without repeats: of two images of one point closer than 1e-9 of the solid's
    size (the closest-point image and the image across that point's face plane) the first is
    kept, in the order given."""
    from scipy.spatial import cKDTree
    pairs = cKDTree(images).query_pairs(1e-9 * size, output_type="ndarray")
    same = pairs[owners[pairs[:, 0]] == owners[pairs[:, 1]]]
    keep = np.ones(len(images), dtype=bool)
    keep[same.max(axis=1)] = False
    return images[keep], owners[keep]


def make_solid(scene: Scene) -> Solid:
    """Build the scene's solid; a mesh file must load with trimesh and be watertight; an outline
    (checked by the scene parser) is its own bounding box's solid. A warning when the scene's
    cells differ from its calibrated concrete table's ``cell`` (check_table_cell)."""
    solid = _make_solid(scene)
    check_table_cell(scene, solid)
    return solid


def check_table_cell(scene: Scene, solid: Solid) -> float | None:
    """The ratio of the scene's mean grid cell size to its [concrete] table's ``cell`` (None
    without one), logged as a warning beyond CELL_FACTOR either way: the strengths and the
    fracture energy of a calibrated table hold at the cell size it was fitted at."""
    from .scene import CELL_FACTOR
    cell = scene.concrete.cell
    if cell is None:
        return None
    h = float(np.mean(solid.size / np.asarray(scene.lattice.cells, dtype=float)))
    ratio = h / cell
    if max(ratio, 1.0 / ratio) > CELL_FACTOR:
        log.warning("%s: lattice.cells: cells of %.4g m, %.3g x the %.4g m the [concrete] table was "
                    "calibrated at (strengths and fracture energy hold at that size; recalibrate "
                    "with tdem calibrate --cell %.4g)", scene.path, h, ratio, cell, h)
    return ratio


def _make_solid(scene: Scene) -> Solid:
    geo = scene.geometry
    if geo.polygon is not None:
        outline = np.asarray(geo.polygon, dtype=np.float64)
        lo, hi = outline.min(axis=0), outline.max(axis=0)
        check_points_inside(scene.path, (*scene.supports, *scene.loads, *scene.plates), lo, hi)
        return Solid(2, lo, hi, outline=outline)
    if geo.mesh is None:
        box = np.asarray(geo.box, dtype=np.float64)
        return Solid(scene.dim, np.zeros(scene.dim), box)
    lo, hi, mesh = _mesh_bounds(load_mesh(scene.path, geo.mesh))
    _check_mesh_memory(scene, len(mesh.faces))
    if not np.all((LENGTH[0] <= hi - lo) & (hi - lo <= LENGTH[1])):
        raise TdemError(scene.path, "geometry.mesh", f"the solid's bounding box edges must be in "
                        f"[{LENGTH[0]:g}, {LENGTH[1]:g}] m", (hi - lo).tolist())
    check_points_inside(scene.path, (*scene.supports, *scene.loads, *scene.plates), lo, hi)
    return Solid(3, lo, hi, mesh)


def _check_mesh_memory(scene: Scene, faces: int) -> None:
    """A mesh whose queries need more memory than the process has (BYTES_PER_FACE; the larger
    of that and the run's own estimate) is refused before any query."""
    import math
    from .scene import BASE_BYTES, memory_estimate, memory_shortfall
    need = max(memory_estimate(3, math.prod(scene.lattice.cells)),
               BASE_BYTES + BYTES_PER_FACE * faces)
    short = memory_shortfall(need)
    if short:
        raise TdemError(scene.path, "geometry.mesh", f"a mesh of {faces} faces: its queries need "
                        f"{short}; decimate it to fewer faces (trimesh's "
                        "simplify_quadric_decimation, MeshLab or Blender)",
                        str(scene.geometry.mesh))


def load_mesh(scene_path: Path, mesh_path: Path):
    import trimesh
    key = "geometry.mesh"
    try:
        mesh = trimesh.load(str(mesh_path), force="mesh")
    except Exception:  # noqa: BLE001 - any loader failure is a bad file
        raise TdemError(scene_path, key, "not a solid trimesh can load", str(mesh_path)) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise TdemError(scene_path, key, "not a triangle mesh", str(mesh_path))
    if mesh.is_watertight and mesh.volume < 0:
        raise TdemError(scene_path, key, f"a closed surface whose faces point inward (volume "
                        f"{mesh.volume:.3g} m^3): flip its normals (trimesh's invert, MeshLab or "
                        "Blender)", str(mesh_path))
    if not mesh.is_watertight or mesh.volume <= 0:
        raise TdemError(scene_path, key, f"not a watertight solid{_open_edges(mesh)}", str(mesh_path))
    pair = overlapping_bodies(mesh)
    if pair is not None:
        raise TdemError(scene_path, key, f"two of its {pair[2]} closed surfaces overlap or touch "
                        "(parts put together without a union): a solid's material must lie inside "
                        "one surface; unite the parts (a boolean union in the CAD tool, Blender or "
                        "MeshLab)", str(mesh_path))
    return mesh


def _open_edges(mesh) -> str:
    """What makes a surface not closed, for the error: edges of one face (holes) or of more
    than two (parts touching along a face or an edge); "" where neither."""
    _, count = np.unique(mesh.edges_sorted, axis=0, return_counts=True)
    if (count > 2).any():
        return (f": {int((count > 2).sum())} of its edges belong to more than two faces (parts "
                "touching along a face or an edge, put together without a union: unite them)")
    if (count == 1).any():
        return f": {int((count == 1).sum())} of its edges belong to one face only (holes)"
    return ""


BODY_POINTS = 2000       # points of a closed surface tested against another (at most)
TOUCH_TOL = 1e-9         # closer than this fraction of the mesh's size: touching


def overlapping_bodies(mesh) -> tuple[int, int, int] | None:
    """(i, j, count) of the first two closed surfaces of the mesh that enclose material
    (positive volume; a cavity's surface, inward, is not one) where one has a vertex or a face
    centre inside the other or on it, with the number of closed surfaces; None where they are
    apart. Parts put together as one file without a union make such a mesh: it is watertight
    and its volume is positive, but the material between overlapping surfaces is inside twice
    and the lattice, cut at every surface, is cut inside the material. At most BODY_POINTS
    points of a surface are tested (spread over its vertices and faces)."""
    bodies = mesh.split(only_watertight=False)
    if len(bodies) < 2:
        return None
    solid = [b for b in bodies if b.volume > 0]
    tol = TOUCH_TOL * float(np.linalg.norm(mesh.extents))
    lo, hi = (np.array([b.bounds[k] for b in solid]) for k in (0, 1))
    meet = np.all((lo[:, None] <= hi[None] + tol) & (lo[None] <= hi[:, None] + tol), axis=2)
    for i, j in zip(*np.nonzero(meet)):          # each ordered pair whose bounding boxes meet
        if i == j:
            continue
        a, b = solid[i], solid[j]
        pts = np.vstack([a.vertices, a.triangles_center])
        pts = pts[np.linspace(0, len(pts) - 1, min(len(pts), BODY_POINTS)).astype(int)]
        near = pts[np.all((pts >= lo[j] - tol) & (pts <= hi[j] + tol), axis=1)]
        if len(near) and (b.contains(near).any() or (b.nearest.on_surface(near)[1] <= tol).any()):
            return int(min(i, j)), int(max(i, j)), len(bodies)
    return None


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


# --------------------------------------------------------------------------- 2D outlines
def _outline_images(outline: np.ndarray, points: np.ndarray, reach: float, size: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Mirror images of the nuclei across the outline, ordered by edge, then by nucleus.

    A convex outline is the intersection of its edges' half-planes: each nucleus is mirrored
    across every edge line within ``reach``, and the cells are clipped to the outline exactly
    (an image never cuts a cell inside the outline: a point inside is at least as close to the
    image's nucleus as to the image), as a box's are; a rectangle gives the box's lattice. A
    non-convex outline is clipped as a mesh solid is: across every edge line within ``reach``
    whose foot lies on that edge, then across each nucleus's closest outline point (a
    re-entrant corner, where no edge's foot need lie); repeats dropped."""
    a = outline
    seg = np.roll(outline, -1, axis=0) - outline
    length = np.linalg.norm(seg, axis=1)
    normal = np.column_stack([seg[:, 1], -seg[:, 0]]) / length[:, None]     # outward (ccw)
    images, owners = [], []
    tol = np.inf if polygon_convex(outline) else 1e-9
    for k in range(len(outline)):
        s = (points[:, 0] - a[k, 0]) * normal[k, 0] + (points[:, 1] - a[k, 1]) * normal[k, 1]
        t = ((points[:, 0] - a[k, 0]) * seg[k, 0] + (points[:, 1] - a[k, 1]) * seg[k, 1]) / length[k] ** 2
        near = np.flatnonzero((s < 0) & (s > -reach) & (t >= -tol) & (t <= 1 + tol))
        foot = points[near] - s[near, None] * normal[k]
        images.append(2.0 * foot - points[near])
        owners.append(near)
    if np.isfinite(tol):
        closest, dist = polygon_closest(outline, points)
        near = np.flatnonzero((dist < reach) & (dist > 0))
        images.append(2.0 * closest[near] - points[near])
        owners.append(near)
    images, owners = np.concatenate(images), np.concatenate(owners)
    if np.isfinite(tol) and len(images):     # an image in the material (across a notch
        _, dist = polygon_closest(outline, images)   # narrower than the reach) is no boundary
        keep = ~polygon_contains(outline, images) | (dist <= 1e-9 * size)
        images, owners = images[keep], owners[keep]
    return _distinct_images(images, owners, size)
