"""The cover-zone crack width (tdem.crack_cover, docs/engineering.md): closed forms on Voronoi
lattices with one imposed opening."""
import dataclasses

import numpy as np
import pytest

from tdem.crack_cover import (CROSSING, CoverZone, basins, cover_stage, cover_widths, opening_profile,
                              profile_cv, profile_spacing)
from tdem.cracks import MemberFrame
from tdem.geometry import Solid
from tdem.lattice import seed_nuclei, tessellate


def box_lattice(dim, cells, size, seed):
    lo, size = np.zeros(dim), np.asarray(size, float)
    pts, idx = seed_nuclei(lo, size, cells, 1.0, np.random.default_rng(seed))
    lat = tessellate(pts, Solid(dim, lo, lo + size), size / np.asarray(cells), 0.1 if dim == 2 else 1.0)
    return dataclasses.replace(lat, cell_index=idx)


def opened(lat, x_c, w, dim):
    """u: a rigid separation by w along x at x = x_c (every particle right of it moves by w),
    and the beams it cuts (their two particles on either side), all broken at event 7."""
    right = lat.points[:, 0] > x_c
    u = np.zeros((lat.particle_count, 3 if dim == 2 else 6))
    u[right, 0] = w
    cut = np.flatnonzero(right[lat.beam_nodes[:, 0]] != right[lat.beam_nodes[:, 1]])
    return u, cut, np.full(lat.beam_count, 7)


def two_openings(dim, cells, size, seed, at):
    """The lattice, a one-zone frame, the two positions (shares ``at`` of the length), and the
    u, cut beams and broken events of openings of 0.1 and 0.3 mm there (the second's at 9)."""
    lat = box_lattice(dim, cells, size, seed)
    h, width = size[1], (0.1 if dim == 2 else size[2])
    frame = MemberFrame(0, 1, h, width, h / cells[1], (0.0,), (), False)
    x1, x2 = at[0] * size[0] + 0.01, at[1] * size[0] + 0.01
    u1, c1, be = opened(lat, x1, 1e-4, dim)
    u2, c2, _ = opened(lat, x2, 3e-4, dim)
    be = be.copy()
    be[c2] = 9
    return lat, frame, h, (x1, x2), u1 + u2, np.union1d(c1, c2), be


CASES = [(2, (24, 6), (1.2, 0.3)), (3, (12, 5, 4), (1.2, 0.5, 0.2))]


@pytest.mark.parametrize("dim, cells, size", CASES, ids=["2d", "3d"])
@pytest.mark.parametrize("seed", [1, 2])
def test_one_imposed_opening_reads_its_width(dim, cells, size, seed):
    """A crack that separates the whole section with an opening w = 0.2 mm: in a zone over the
    whole depth it reads w to round-off (the cut facets' signed projections tile the section),
    and the two half-depth zones of a member in tension read w on average, exactly, each within
    one cell's share of w; its share is at least 1 and it crosses the bar."""
    lat = box_lattice(dim, cells, size, seed)
    w, x_c = 2e-4, 0.5 * size[0] + 0.37 * size[0] / cells[0]
    u, cut, broken_event = opened(lat, x_c, w, dim)
    h, width = size[1], (0.1 if dim == 2 else size[2])
    frame = MemberFrame(0, 1, h, width, h / cells[1], (0.0, h), (), False)
    whole = cover_widths(lat, frame, [CoverZone(0.0, h)], u, cut, broken_event, 7, 1.0)
    assert whole.shape == (1, 9)
    assert whole[0, 8] == pytest.approx(w, rel=1e-12)
    assert whole[0, 7] >= 1.0 - 1e-12
    assert whole[0, 5] == pytest.approx(x_c, abs=size[0] / cells[0])
    halves = cover_widths(lat, frame, [CoverZone(0.0, h / 2), CoverZone(h, h / 2)], u, cut, broken_event, 7, 1.0)
    assert len(halves) == 2
    assert halves[:, 8].mean() == pytest.approx(w, rel=1e-12)
    assert np.all(np.abs(halves[:, 8] - w) <= w * 2 / cells[1])
    stage = cover_stage(halves, 7, 1.0, [0.0, h])
    assert [r[3] for r in stage] == [1, 1]                 # one crack crossing each zone
    assert stage[0][6] == pytest.approx(halves[0, 8])


@pytest.mark.parametrize("dim, cells, size", CASES, ids=["2d", "3d"])
def test_two_cracks_and_a_partial_one(dim, cells, size):
    """Two separations of w1 and w2 give two cracks of those widths, their spacing, and the sum
    w1 + w2; a crack cut only through the lower half of the section, opened by w, reads about w / 2
    over the whole depth and does not cross the bar when the zone is the upper quarter."""
    lat, frame, h, (x1, x2), u, cut, be = two_openings(dim, cells, size, 3, (0.3, 0.7))
    rows = cover_widths(lat, frame, [CoverZone(0.0, h)], u, cut, be, 9, 1.0)
    assert sorted(rows[:, 8].tolist()) == pytest.approx([1e-4, 3e-4], rel=1e-12)
    assert sorted(rows[:, 2].tolist()) == [7, 9]
    st = cover_stage(rows, 9, 1.0, [0.0])[0]
    assert st[3] == 2 and st[6] == pytest.approx(4e-4, rel=1e-12)
    assert st[7] == pytest.approx(x2 - x1, abs=2 * size[0] / cells[0])
    # a partial crack: only the cut beams whose facet lies in the lower half are broken
    u, cut, be = opened(lat, x1, 2e-4, dim)
    low = cut[lat.beam_centroid[cut, 1] < h / 2]
    part = cover_widths(lat, frame, [CoverZone(0.0, h)], u, low, be, 7, 1.0)
    assert part[0, 8] == pytest.approx(1e-4, rel=2 / cells[1])
    top = cover_widths(lat, frame, [CoverZone(h, h / 4)], u, low, be, 7, 1.0)
    assert len(top) == 0 or top[0, 7] < CROSSING


def test_basins_split_a_profile_at_its_minima():
    """One crack per local maximum; a valley gap shared by two cracks weighs 1/2 in each; an
    empty gap (no broken facet) ends a crack; the weights of every held gap sum to 1."""
    o = np.array([0.0, 1.0, 3.0, 2.0, 0.0, 0.5, 2.0, 5.0, 1.0, 4.0])
    held = np.array([0, 1, 1, 1, 0, 1, 1, 1, 1, 1], dtype=bool)
    w = basins(o, held)
    assert w.shape == (3, 10)
    assert w[0].tolist() == [0, 1, 1, 1, 0, 0, 0, 0, 0, 0]
    assert w[1].tolist() == [0, 0, 0, 0, 0, 1, 1, 1, 0.5, 0]
    assert w[2].tolist() == [0, 0, 0, 0, 0, 0, 0, 0, 0.5, 1]
    assert np.array_equal(w.sum(axis=0), held.astype(float))
    assert (w @ o).tolist() == [6.0, 8.0, 4.5]
    flat = basins(np.array([2.0, 2.0, 0.0, 0.0, 1.0]), np.ones(5, dtype=bool))   # plateaus, level valley
    assert flat.tolist() == [[1, 1, 0.5, 0.5, 0], [0, 0, 0.5, 0.5, 1]]


@pytest.mark.parametrize("dim, cells, size", CASES, ids=["2d", "3d"])
def test_cracks_joined_along_the_bar_stay_two(dim, cells, size):
    """Two separations (w1, w2) whose facets are joined by a band of broken facets along the
    axis (one connected cluster of facets, as a splitting crack along a bar makes it) still
    read as two cracks of widths w1 and w2 (the band's facets, parallel to the axis, carry no
    axial opening), their profile has their spacing, and its sd / mean is that of two peaks."""
    lat, frame, h, (x1, x2), u, cut, be = two_openings(dim, cells, size, 4, (0.25, 0.75))
    mid = lat.beam_centroid[:, 0]
    y0 = h / cells[1]
    below = lat.points[:, 1] < y0
    band = np.flatnonzero((below[lat.beam_nodes[:, 0]] != below[lat.beam_nodes[:, 1]]) & (mid > x1) & (mid < x2))
    beams = np.union1d(cut, band)
    rows = cover_widths(lat, frame, [CoverZone(0.0, h)], u, beams, be, 9, 1.0)
    cross = rows[rows[:, 7] >= CROSSING]
    assert len(cross) == 2
    assert cross[:, 8].tolist() == pytest.approx([1e-4, 3e-4], rel=1e-9, abs=1e-12)
    assert cross[:, 5].tolist() == pytest.approx([x1, x2], abs=size[0] / cells[0])
    pr = opening_profile(lat, frame, CoverZone(0.0, h), u, beams)
    assert pr["o"].sum() == pytest.approx(4e-4, rel=1e-9)
    assert profile_spacing(pr) == pytest.approx(x2 - x1, abs=2 * size[0] / cells[0])
    assert profile_cv(pr["o"]) > 2.0           # two cracks in 11 gaps: sqrt(11 / 2 - 1) = 2.1 if equal
    assert profile_cv(np.full(8, 2e-5)) == pytest.approx(0.0, abs=1e-12)
