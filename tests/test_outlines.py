"""2D solids from outlines ([geometry] polygon): clipping, regions, validation."""
from __future__ import annotations

import numpy as np
import pytest

from tdem.errors import TdemError
from tdem.geometry import (Solid, make_solid, polygon_area, polygon_contains, polygon_perimeter,
                           polygon_self_intersection, region_particles)
from tdem.lattice import build_lattice
from tdem.run import prepare
from tdem.scene import LatticeSpec, load_scene

from helpers import CONCRETE, scene

L, H = 0.2, 0.1


def outline_solid(points) -> Solid:
    p = np.asarray(points, float)
    return Solid(2, p.min(axis=0), p.max(axis=0), outline=p)


def disk(n: int, r: float = 0.075) -> np.ndarray:
    t = 2 * np.pi * np.arange(n) / n
    return np.column_stack([r + r * np.cos(t), r + r * np.sin(t)])


def outline_scene(polygon, **extra) -> dict:
    doc = {"name": "outline", "dim": 2, "seed": 2,
           "geometry": {"polygon": polygon, "thickness": 0.1},
           "lattice": {"cells": [20, 10]}, "concrete": dict(CONCRETE),
           "support": [{"region": "x_min", "fix": ["ux", "uy"]}],
           "load": [{"region": "x_max", "displacement": {"ux": 1e-5}}],
           "analysis": {"max_events": 5}, "output": {"vtu": False, "render": False}}
    doc.update(extra)
    return doc


def test_a_rectangle_outline_gives_the_box_lattice_bit_for_bit():
    """A rectangle is the intersection of its edges' half-planes: the images across its edges
    are the box's (the same values, computed as foot - (p - foot)), so the lattice is the box's
    but for the images' order, which Qhull's result does not depend on here."""
    box = Solid(2, np.zeros(2), np.array([L, H]))
    rect = outline_solid([[0, 0], [L, 0], [L, H], [0, H]])
    spec = LatticeSpec((20, 10), 1.0)
    a = build_lattice(spec, box, seed=3, thickness=0.1)
    b = build_lattice(spec, rect, seed=3, thickness=0.1)
    for name in ("points", "beam_nodes", "beam_facet", "beam_length", "particle_volume",
                 "boundary_facet"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("n", [12, 72])
def test_a_convex_outline_is_clipped_exactly(n):
    """Cells of a convex outline tile it: their areas sum to the polygon's (shoelace) and their
    boundary facets to its perimeter, to round-off."""
    poly = disk(n)
    lat = build_lattice(LatticeSpec((15, 15), 1.0), outline_solid(poly), seed=1, thickness=0.1)
    assert lat.particle_volume.sum() / 0.1 == pytest.approx(polygon_area(poly), rel=1e-9)
    assert lat.boundary_facet.sum() == pytest.approx(polygon_perimeter(poly), rel=1e-9)
    assert np.all(polygon_contains(poly, lat.points))


@pytest.mark.parametrize("width", [0.004, 0.01])
def test_a_notch_cuts_the_lattice(width):
    """A notch (non-convex outline) narrower and wider than a cell: no beam crosses it, the cells'
    area is the outline's within 0.5 %, their free boundary its perimeter within 2 % (corners
    and the notch's end are clipped as a mesh solid's are, not exactly)."""
    a, x = 0.03, 0.2
    poly = np.array([[0, 0], [x - width / 2, 0], [x - width / 2, a], [x + width / 2, a],
                     [x + width / 2, 0], [0.4, 0], [0.4, 0.1], [0, 0.1]])
    lat = build_lattice(LatticeSpec((80, 20), 1.0), outline_solid(poly), seed=2, thickness=0.1)
    ends = lat.points[lat.beam_nodes]
    across = ((ends[:, 0, 0] - x) * (ends[:, 1, 0] - x) < 0) & (ends[:, :, 1].max(axis=1) < a)
    assert not across.any()
    assert lat.particle_volume.sum() / 0.1 == pytest.approx(polygon_area(poly), rel=5e-3)
    assert lat.boundary_facet.sum() == pytest.approx(polygon_perimeter(poly), rel=2e-2)


def test_faces_and_boxes_select_on_the_outline_bounding_box():
    """x_min is the first grid layer that holds particles, as for a mesh; a box region selects
    the particles inside it; the solid's bounds are the outline's."""
    poly = disk(48).tolist()
    pipe = prepare(scene(outline_scene(poly, lattice={"cells": [15, 15]})))
    lat = pipe.lattice
    np.testing.assert_allclose(pipe.solid.lo, [0, 0], atol=1e-12)
    np.testing.assert_allclose(pipe.solid.hi, [0.15, 0.15], atol=1e-12)
    first = region_particles(pipe.scene.supports[0].region, lat.points, lat.cell_index)
    assert len(first) > 0 and np.all(lat.cell_index[first, 0] == lat.cell_index[:, 0].min())
    assert np.all(lat.points[first, 0] < 0.01 + 1e-12)


def test_the_shipped_outline_scenes_build():
    brazil = prepare(load_scene("scenes/brazilian2d.toml"))
    assert brazil.model.lattice.particle_count > 250
    assert brazil.solid.volume == pytest.approx(np.pi * 0.075 ** 2, rel=3e-3)   # a 72-gon
    notch = prepare(load_scene("scenes/notched2d.toml"))
    assert not notch.solid.is_convex


def test_self_intersection_is_found():
    assert polygon_self_intersection(np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])) is None
    assert polygon_self_intersection(np.array([[0, 0], [1, 1], [1, 0], [0, 1.0]])) == (0, 2)
    # a vertex touching a non-adjacent edge
    assert polygon_self_intersection(np.array([[0, 0], [2, 0], [2, 2], [1, 0], [0, 2.0]])) is not None


def _circle(n: int) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.c_[0.1 + 0.1 * np.cos(t), 0.1 + 0.1 * np.sin(t)]


def test_self_intersection_of_an_outline_of_many_vertices():
    """The check pairs only edges whose x-ranges overlap: a 20,000-vertex circle (the most an
    outline may have; every pair tried took 16 s) is simple, found in well under a second, and
    two of its vertices swapped make edges 4999 and 15000 the first pair that meets (the pair
    every pair tried gave); a vertex on a non-adjacent edge, collinear, counts."""
    import time
    circle = _circle(20_000)
    t = time.perf_counter()
    assert polygon_self_intersection(circle) is None
    assert time.perf_counter() - t < 2.0
    crossed = circle.copy()
    crossed[[5000, 15000]] = crossed[[15000, 5000]]
    assert polygon_self_intersection(crossed) == (4999, 15000)
    zigzag = np.array([[0, 0], [3, 0], [3, 1], [2, 0], [1, 1], [0, 1.0]])   # touches at (2, 0)
    assert polygon_self_intersection(zigzag) == (0, 2)


def test_closest_points_of_an_outline_of_many_vertices_are_every_edges():
    """Beyond BRUTE_PAIRS points x edges the closest point comes from the edges near each point
    (a k-d tree of samples along the edges): bitwise what trying every edge gives, for points
    inside, outside, on vertices and on edges of a 20,000-vertex star and a 3,000-vertex
    circle."""
    from tdem import outline
    rng = np.random.default_rng(5)
    n = 20_000
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    r = np.where(np.arange(n) % 2 == 0, 0.1, 0.07)
    star = np.c_[0.1 + r * np.cos(t), 0.1 + r * np.sin(t)]
    for poly in (star, _circle(3000)):
        pts = np.vstack([rng.uniform(-0.05, 0.25, (600, 2)), poly[:40],
                         0.5 * (poly[:40] + np.roll(poly, -1, axis=0)[:40])])
        fast = outline._indexed_closest(poly, pts)
        brute = outline.BRUTE_PAIRS
        try:
            outline.BRUTE_PAIRS = 10 ** 18
            every = outline.polygon_closest(poly, pts)
        finally:
            outline.BRUTE_PAIRS = brute
        assert np.array_equal(fast[0], every[0]) and np.array_equal(fast[1], every[1])


@pytest.mark.parametrize("polygon, message", [
    ([[0, 0], [1, 0]], "3 to"),
    ([[0, 0], [0, 0.1], [0.2, 0.1], [0.2, 0]], "counter-clockwise"),
    ([[0, 0], [0.2, 0.1], [0.2, 0], [0, 0.1]], "intersect itself"),
    ([[0, 0], [0.2, 0], [0.2, 0], [0, 0.1]], "consecutive vertices"),
    ([[0, 0], [0.2, "a"], [0, 0.1]], "points [x, y]"),
    ([[0, 0], [0.2, 0, 1], [0, 0.1]], "points [x, y]"),
    ([[0, 0], [1e5, 0], [0, 0.1]], "bounding box"),
    ("square", "must be a list"),
])
def test_bad_outlines_name_the_key_and_value(polygon, message):
    with pytest.raises(TdemError) as err:
        scene(outline_scene(polygon))
    text = str(err.value)
    assert "geometry.polygon" in text and message in text


def test_an_outline_is_2d_only_and_not_beside_a_box_nor_in_a_uniaxial_test():
    poly = [[0, 0], [0.2, 0], [0.2, 0.1], [0, 0.1]]
    doc = outline_scene(poly)
    doc["geometry"]["box"] = [0.2, 0.1]
    with pytest.raises(TdemError, match="geometry.polygon: give one of box, mesh and polygon"):
        scene(doc)
    doc = outline_scene(poly, dim=3, lattice={"cells": [4, 4, 4]})
    doc["geometry"].pop("thickness")
    with pytest.raises(TdemError, match="geometry.polygon: an outline needs dim = 2"):
        scene(doc)
    doc = outline_scene(poly, analysis={"kind": "uniaxial"})
    for key in ("support", "load"):
        doc.pop(key)
    with pytest.raises(TdemError, match='geometry.polygon: kind = "uniaxial" needs a box'):
        scene(doc)


def test_a_closing_vertex_is_dropped_and_a_point_region_outside_is_refused():
    poly = [[0, 0], [0.2, 0], [0.2, 0.1], [0, 0.1], [0, 0]]
    s = scene(outline_scene(poly))
    assert len(s.geometry.polygon) == 4
    doc = outline_scene(poly, support=[{"region": {"point": [0.3, 0.0]}, "fix": ["ux", "uy"]}])
    with pytest.raises(TdemError, match="point lies outside the solid"):
        make_solid(scene(doc))


def test_a_bad_outline_exits_2_with_one_line(tdem_cli, tmp_path):
    from helpers import write_scene
    path = write_scene(tmp_path, outline_scene([[0, 0], [0, 0.1], [0.2, 0.1], [0.2, 0.0]]))
    rc, out, err = tdem_cli(["run", path, "-o", tmp_path / "out"])
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"error: {path}: geometry.polygon: must run "
                                                   "counter-clockwise")
    assert not (tmp_path / "out").exists()
