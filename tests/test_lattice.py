"""Voronoi lattice (docs/model.md, section 1): volumes, regular grid, facet geometry, seeding."""
import dataclasses
import time

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from tdem.geometry import Solid
from tdem.lattice import seed_nuclei, tessellate


def make_lattice(dim, cells, seed=0, randomness=1.0, lo=None, size=None):
    lo = np.zeros(dim) if lo is None else np.asarray(lo, dtype=np.float64)
    size = np.ones(dim) if size is None else np.asarray(size, dtype=np.float64)
    cells = (cells,) * dim if np.isscalar(cells) else tuple(cells)
    pts, idx = seed_nuclei(lo, size, cells, randomness, np.random.default_rng(seed))
    h = size / np.asarray(cells)
    lat = tessellate(pts, Solid(dim, lo, lo + size), h)
    return dataclasses.replace(lat, cell_index=idx)


BOXES = [  # (dim, cells, size)
    (2, 12, None), (3, 5, None),
    (2, (16, 4), [2.0, 0.5]), (3, (10, 3, 2), [1.0, 0.3, 0.2]),
]


@pytest.mark.parametrize("randomness", [1.0, 0.0], ids=["random", "regular"])
@pytest.mark.parametrize("dim, cells, size", BOXES, ids=["2d", "3d", "2d-box", "3d-box"])
def test_cell_volumes_sum_to_domain(dim, cells, size, randomness):
    """sum of particle volumes (pyramids on every facet, boundary ones included) = box volume,
    1e-10 relative; every cell has positive volume."""
    lat = make_lattice(dim, cells, seed=2, randomness=randomness, size=size)
    box = np.prod(np.ones(dim) if size is None else size)
    assert lat.particle_volume.sum() == pytest.approx(box, rel=1e-10)
    assert np.all(lat.particle_volume > 0)
    if randomness == 0.0:
        cell = box / lat.particle_count
        np.testing.assert_allclose(lat.particle_volume, cell, rtol=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
def test_cell_volume_is_convex_hull_of_its_vertices(dim):
    """Per particle, the facet-pyramid volume equals the convex hull of its facet vertices."""
    lat = make_lattice(dim, 6 if dim == 2 else 4, seed=5)
    owners = [[] for _ in range(lat.particle_count)]
    for b, (i, j) in enumerate(lat.beam_nodes):
        v = lat.facet_vertices[lat.facet_ptr[b]:lat.facet_ptr[b + 1]]
        owners[i].extend(v)
        owners[j].extend(v)
    for f, p in enumerate(lat.boundary_particle):
        owners[p].extend(lat.boundary_vertices[lat.boundary_ptr[f]:lat.boundary_ptr[f + 1]])
    hull = np.array([ConvexHull(lat.vertices[np.unique(o)]).volume for o in owners])
    np.testing.assert_allclose(lat.particle_volume, hull, rtol=1e-10)


@pytest.mark.parametrize("dim, n", [(2, 7), (3, 4)])
def test_regular_grid_neighbours(dim, n):
    """randomness 0: exactly the grid neighbours (2D 2n(n-1), 3D 3n^2(n-1)), all facets h^(d-1),
    all lengths h, axes along the grid."""
    lat = make_lattice(dim, n, randomness=0.0)
    expected = 2 * n * (n - 1) if dim == 2 else 3 * n * n * (n - 1)
    assert lat.beam_count == expected
    h = 1.0 / n
    np.testing.assert_allclose(lat.beam_facet, h ** (dim - 1), rtol=1e-9)
    np.testing.assert_allclose(lat.beam_length, h, rtol=1e-12)
    steps = np.abs(lat.cell_index[lat.beam_nodes[:, 1]] - lat.cell_index[lat.beam_nodes[:, 0]])
    assert np.all(steps.sum(axis=1) == 1)
    np.testing.assert_allclose(np.sort(np.abs(lat.beam_normal), axis=1)[:, -1], 1.0, rtol=1e-12)


@pytest.mark.parametrize("cells", [(20, 2), (40, 3), (12, 2, 2), (2, 3, 9)])
def test_regular_grid_neighbours_anisotropic(cells):
    """randomness 0 on elongated cells: one beam per pair of face-adjacent grid cells,
    sum over axes of (n_a - 1) prod_{b != a} n_b."""
    dim = len(cells)
    size = np.array([1.0, 0.7, 2.0][:dim])
    lat = make_lattice(dim, cells, randomness=0.0, size=size)
    c = np.asarray(cells)
    expected = sum((c[a] - 1) * np.prod(np.delete(c, a)) for a in range(dim))
    assert lat.beam_count == expected
    assert lat.particle_volume.sum() == pytest.approx(np.prod(size), rel=1e-10)


def test_thickness_scales_2d_volume():
    """2D particle volume = cell area x thickness."""
    pts, _ = seed_nuclei(np.zeros(2), np.ones(2), (8, 8), 1.0, np.random.default_rng(0))
    thin = tessellate(pts, Solid(2, np.zeros(2), np.ones(2)), np.ones(2) / 8, thickness=0.1)
    unit = tessellate(pts, Solid(2, np.zeros(2), np.ones(2)), np.ones(2) / 8)
    assert thin.thickness == 0.1
    np.testing.assert_allclose(thin.particle_volume, 0.1 * unit.particle_volume, rtol=1e-14)
    assert thin.particle_volume.sum() == pytest.approx(0.1, rel=1e-10)


@pytest.mark.parametrize("dim", [2, 3])
def test_facets_lie_on_the_bisector(dim):
    """Every facet vertex is equidistant from the two nuclei (1e-9 relative to h), so the facet
    lies in the bisector plane normal to the beam axis; the centroid too."""
    lat = make_lattice(dim, 10 if dim == 2 else 5, seed=7)
    h = float(lat.spacing.max())
    beam = np.repeat(np.arange(lat.beam_count), np.diff(lat.facet_ptr))
    v = lat.vertices[lat.facet_vertices]
    xi, xj = lat.points[lat.beam_nodes[beam, 0]], lat.points[lat.beam_nodes[beam, 1]]
    gap = np.linalg.norm(v - xi, axis=1) - np.linalg.norm(v - xj, axis=1)
    assert np.abs(gap).max() < 1e-9 * h
    mid = (lat.points[lat.beam_nodes[:, 0]] + lat.points[lat.beam_nodes[:, 1]]) / 2
    along = np.einsum("bk,bk->b", lat.beam_centroid - mid, lat.beam_normal)
    assert np.abs(along).max() < 1e-9 * h
    counts = np.diff(lat.facet_ptr)
    assert np.all(counts == 2) if dim == 2 else np.all(counts >= 3)
    # the beam data are consistent with the nuclei
    delta = lat.points[lat.beam_nodes[:, 1]] - lat.points[lat.beam_nodes[:, 0]]
    np.testing.assert_allclose(lat.beam_length, np.linalg.norm(delta, axis=1), rtol=1e-14)
    np.testing.assert_allclose(lat.beam_normal * lat.beam_length[:, None], delta, rtol=0,
                               atol=1e-14)
    assert np.all(lat.beam_nodes[:, 0] < lat.beam_nodes[:, 1])
    assert len(np.unique(lat.beam_nodes, axis=0)) == lat.beam_count


def _arrays(lat):
    return {f.name: getattr(lat, f.name) for f in dataclasses.fields(lat)}


@pytest.mark.parametrize("dim", [2, 3])
def test_same_seed_same_lattice(dim):
    a = _arrays(make_lattice(dim, 6, seed=42))
    b = _arrays(make_lattice(dim, 6, seed=42))
    c = _arrays(make_lattice(dim, 6, seed=43))
    for name, value in a.items():
        np.testing.assert_array_equal(value, b[name], err_msg=name)
    assert not np.array_equal(a["points"], c["points"])
    same_shape = a["beam_facet"].shape == c["beam_facet"].shape
    assert not (same_shape and np.array_equal(a["beam_facet"], c["beam_facet"]))


@pytest.mark.parametrize("randomness", [1.0, 0.3, 0.0])
@pytest.mark.parametrize("dim", [2, 3])
def test_nuclei_in_their_grid_cell(dim, randomness):
    """One nucleus per grid cell, inside the centred box of relative size randomness."""
    cells = (7, 5) if dim == 2 else (5, 4, 3)
    lo, size = np.array([-1.0, 0.5, 2.0][:dim]), np.array([2.0, 0.5, 0.3][:dim])
    rng = np.random.default_rng(3)
    pts, idx = seed_nuclei(lo, size, cells, randomness, rng)
    h = size / np.asarray(cells)
    assert len(pts) == np.prod(cells)
    assert len(np.unique(idx, axis=0)) == len(idx)
    assert np.all(idx >= 0) and np.all(idx < np.asarray(cells))
    rel = (pts - lo) / h - idx - 0.5          # in [-randomness/2, randomness/2]
    assert np.all(np.abs(rel) <= randomness / 2 + 1e-12)
    if randomness > 0:                         # and the box is actually used
        assert np.abs(rel).max() > 0.8 * randomness / 2


def test_large_lattice_is_fast():
    """A 20^3 lattice (8000 particles) tessellates in under 20 s."""
    start = time.perf_counter()
    lat = make_lattice(3, 20, seed=1)
    elapsed = time.perf_counter() - start
    assert elapsed < 20.0
    assert lat.particle_count == 8000
    assert lat.particle_volume.sum() == pytest.approx(1.0, rel=1e-10)


@pytest.mark.parametrize("extents, cells, seed", [((0.3, 0.1, 0.1), (8, 4, 4), 2),
                                                  ((0.3, 0.1, 0.1), (16, 8, 8), 2),
                                                  ((1.0, 1.0, 0.05), (12, 12, 2), 3),
                                                  ((1.0, 1.0, 0.05), (12, 12, 1), 1),
                                                  ((2.0, 0.05, 0.05), (40, 1, 1), 1)])
def test_a_mesh_box_gives_the_box_lattice(tmp_path, extents, cells, seed):
    """A trimesh box and the same box geometry give the same lattice: the mesh's nuclei are
    mirrored across every face plane near them (not only the closest surface point), as the
    box's are. Before, the images across the closest point alone left cells near edges and in
    thin solids unclipped: +16.8 % and +4.5 % of volume on the 0.3 m bar, and on a 0.05 m plate
    two cells thick a facet of 1.2e12 m^2 (CHOLMOD refused K: exit 1), on the 2 m bar one cell
    across 36 times the box's stiffness. Same beams; the total volume to 1e-4 (measured at most
    1.2e-5: the STL's float32 vertices); each cell's volume and each facet to 5 % of their means (measured at
    most 1.4 %, on 2 of 6,627 facets: a float32 shift of an image moves the vertices of
    near-degenerate cells)."""
    import trimesh
    from helpers import bar3d, scene
    from tdem.run import prepare
    solid = trimesh.creation.box(extents=list(extents))
    solid.apply_translation(np.array(extents) / 2)
    solid.export(tmp_path / "box.stl")
    data = bar3d(cells) | {"seed": seed}
    data["geometry"] = {"box": list(extents)}
    box = prepare(scene(data)).lattice
    data["geometry"] = {"mesh": "box.stl"}
    mesh = prepare(scene(data, str(tmp_path / "scene.toml"))).lattice
    assert np.array_equal(box.beam_nodes, mesh.beam_nodes)
    assert box.particle_volume.sum() == pytest.approx(float(np.prod(extents)), rel=1e-12)
    assert mesh.particle_volume.sum() == pytest.approx(float(np.prod(extents)), rel=1e-4)
    np.testing.assert_allclose(mesh.particle_volume, box.particle_volume, rtol=0,
                               atol=0.05 * box.particle_volume.mean())
    np.testing.assert_allclose(mesh.beam_facet, box.beam_facet, rtol=0, atol=0.05 * box.beam_facet.mean())


def test_mesh_queries_in_blocks_give_the_whole_query(monkeypatch):
    """Solid.contains and the closest-point images query trimesh in blocks of QUERY_BLOCK points
    (its ray tests hold (points x candidate faces) arrays: 24 GB at once for 27,000 nuclei on a
    20,480-face sphere, and the process was killed; in blocks of 1,000 it peaks at 1.9 GB). With
    blocks of 7 points the answers are trimesh's whole-array ones, bit for bit."""
    import trimesh
    from tdem import geometry
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.5)
    solid = geometry.Solid(3, -0.5 * np.ones(3), 0.5 * np.ones(3), mesh)
    pts = np.random.default_rng(3).uniform(-0.6, 0.6, (100, 3))
    whole_in = mesh.contains(pts)
    monkeypatch.setattr(geometry, "QUERY_BLOCK", 7)
    assert np.array_equal(solid.contains(pts), whole_in) and 20 < whole_in.sum() < 80
    images, owners = solid.mirror(pts[whole_in], 0.2)
    inside = pts[whole_in]
    c, d, _ = mesh.nearest.on_surface(inside)
    near = np.flatnonzero((d < 0.2) & (d > 0))
    assert set(near) <= set(owners.tolist())
    first = {o: i for i, o in reversed(list(enumerate(owners)))}
    assert np.array_equal(np.array([images[first[o]] for o in near]), 2.0 * c[near] - inside[near])


def test_plane_images_skip_a_zero_area_face():
    """A zero-area face (three collinear vertices on the cube's y = 0 face, given that face's
    normal, as a near-degenerate face's computed normal can be) has no plane: the unit cube's
    images are the same with it as without, and no numpy warning (a division by its zero
    area) is raised."""
    import warnings
    from types import SimpleNamespace
    import trimesh
    from tdem.geometry import _plane_images
    cube = trimesh.creation.box(extents=[1, 1, 1])
    cube.apply_translation([0.5, 0.5, 0.5])
    pts = np.random.default_rng(0).uniform(0.05, 0.95, (200, 3))
    sliver = SimpleNamespace(triangles=np.vstack([cube.triangles, [[[0, 0, 0], [0.5, 0, 0], [1, 0, 0]]]]),
                             face_normals=np.vstack([cube.face_normals, [[0.0, -1.0, 0.0]]]), facets=cube.facets)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        images, owners = _plane_images(sliver, pts, 0.2)
    expect_images, expect_owners = _plane_images(cube, pts, 0.2)
    assert np.array_equal(images, expect_images) and np.array_equal(owners, expect_owners)
    assert len(images) > 100


def test_a_curved_mesh_is_filled_by_its_cells(tmp_path):
    """A cylinder of radius 0.1 m and length 1 m (64 segments) at 20 x 4 x 4 cells: its cells
    fill it to within 6 % (measured +2.9 %); curved faces are cut by the planes of the facets
    near each nucleus, an approximation that the closest-point images alone made worse."""
    import trimesh
    from helpers import bar3d, scene
    from tdem.run import prepare
    cyl = trimesh.creation.cylinder(radius=0.1, height=1.0, sections=64)
    cyl.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    cyl.apply_translation([0.5, 0.1, 0.1])
    cyl.export(tmp_path / "cyl.stl")
    data = bar3d((20, 4, 4)) | {"seed": 1}
    data["geometry"] = {"mesh": "cyl.stl"}
    lat = prepare(scene(data, str(tmp_path / "scene.toml"))).lattice
    assert lat.particle_volume.sum() / cyl.volume == pytest.approx(1.0, abs=0.06)


@pytest.mark.parametrize("cells, aspect, warned", [((8, 4), 1.0, False), ((12, 4), 1.5, False),
                                                   ((8, 12), 3.0, True)])
def test_cells_far_from_equal_sides_are_warned_of(caplog, cells, aspect, warned):
    """Grid cells up to CELL_ASPECT[0] longer than wide pass in silence; beyond, a warning
    naming the key, the cell sizes and the ratio (beyond CELL_ASPECT[1] an error:
    tests/test_errors.py)."""
    import logging
    from helpers import plate, scene
    from tdem.run import prepare
    data = plate(cells=cells)
    data["geometry"]["box"] = [0.2, 0.1]
    with caplog.at_level(logging.WARNING, logger="tdem.lattice"):
        prepare(scene(data))
    lines = [r.getMessage() for r in caplog.records if "lattice.cells: cells of" in r.getMessage()]
    assert len(lines) == int(warned)
    if warned:
        assert f"{aspect:.3g}:1" in lines[0] and "0.025 x 0.00833 m" in lines[0]


def test_a_set_up_warning_logged_twice_is_printed_once(tmp_path):
    """Composite bars build the lattice a second time for their correction (tdem.run's
    _chain_beta), which logs the cells' aspect warning again: `tdem run` prints it once."""
    import subprocess
    import sys
    from helpers import plate, toml_text
    data = plate(cells=(16, 2))                         # 0.0125 x 0.05 m: 4:1
    data["rebar"] = [{"points": [[0.0, 0.05], [0.2, 0.05]], "diameter": 0.01,
                      "link": "composite"}]
    data["analysis"]["max_events"] = 3
    scene = tmp_path / "aspect.toml"
    scene.write_text(toml_text(data))
    proc = subprocess.run([sys.executable, "-m", "tdem.cli", "run", str(scene), "-o",
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if "lattice.cells: cells of" in line]
    assert len(lines) == 1 and "4:1" in lines[0], proc.stderr


@pytest.mark.parametrize("cells, warned", [((12, 12, 4), False), ((4, 4, 2), True)])
def test_cells_that_do_not_fill_the_solid_are_warned_of(tmp_path, caplog, cells, warned):
    """A torus (radii 0.1 and 0.03 m) at 12 x 12 x 4 cells: its cells hold its volume to within
    FILL_TOL (measured +7 %), no warning; at 4 x 4 x 2 cells, a tube one cell thick, they hold
    2.7 times it: a warning naming the file, the key and the ratio."""
    import logging
    import trimesh
    from helpers import bar3d, scene
    from tdem.lattice import FILL_TOL
    from tdem.run import prepare
    torus = trimesh.creation.torus(0.1, 0.03)
    torus.apply_translation(-torus.bounds[0])
    torus.export(tmp_path / "torus.stl")
    data = bar3d(cells) | {"seed": 1}
    data["geometry"] = {"mesh": "torus.stl"}
    data["support"] = [{"region": {"box": [[0.0, 0.0, 0.0], [0.05, 0.26, 0.06]]}, "fix": ["ux", "uy", "uz"]}]
    data["load"] = [{"region": {"box": [[0.21, 0.0, 0.0], [0.26, 0.26, 0.06]]}, "displacement": {"ux": 1e-5}}]
    with caplog.at_level(logging.WARNING, logger="tdem.lattice"):
        lat = prepare(scene(data, str(tmp_path / "scene.toml"))).lattice
    ratio = lat.particle_volume.sum() / torus.volume
    lines = [r.getMessage() for r in caplog.records if "cells hold" in r.getMessage()]
    assert (abs(ratio - 1) > FILL_TOL) == warned and len(lines) == int(warned)
    if warned:
        assert ratio > 2 and "scene.toml: geometry.mesh:" in lines[0] and f"{ratio:.3g} x" in lines[0]


def test_no_beam_crosses_the_gap_of_a_non_convex_mesh(tmp_path):
    """Two watertight boxes 0.2 m apart in one mesh, [0, .4] and [.6, 1] x [0, .1] x [0, .1] at
    12 x 3 x 3 cells: the mirror images do not cut the Voronoi cells across the gap, and before
    the fix one beam joined x = 0.39 to x = 0.62 through it. Now no beam's midpoint lies
    outside the solid, and the lattice is two parts, one per box."""
    import trimesh
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from tdem.geometry import Solid
    from tdem.lattice import build_lattice
    from tdem.scene import LatticeSpec
    first = trimesh.creation.box(extents=[0.4, 0.1, 0.1])
    first.apply_translation([0.2, 0.05, 0.05])
    second = first.copy()
    second.apply_translation([0.6, 0.0, 0.0])
    mesh = trimesh.util.concatenate([first, second])
    assert mesh.is_watertight and not mesh.is_convex
    solid = Solid(3, *(np.asarray(b, float) for b in mesh.bounds), mesh)
    lat = build_lattice(LatticeSpec((12, 3, 3), 1.0), solid, seed=1, file="two")
    mid = lat.points[lat.beam_nodes].mean(axis=1)
    assert not np.any((mid[:, 0] > 0.4 + 1e-9) & (mid[:, 0] < 0.6 - 1e-9))
    assert mesh.contains(mid).all()
    n = lat.particle_count
    graph = coo_matrix((np.ones(lat.beam_count), lat.beam_nodes.T), shape=(n, n))
    count, labels = connected_components(graph, directed=False)
    assert count == 2
    assert set(labels[lat.points[:, 0] < 0.5]) != set(labels[lat.points[:, 0] > 0.5])
