"""tdem.metrics and tdem.results on hand-made curves and crack tables (worked in the docstrings)."""
import numpy as np
import pytest

from tdem import io, metrics
from tdem.results import compare_runs, read_cracks, read_envelope


def curve(d, f) -> np.ndarray:
    """Rows (event, load factor, displacement, force, beam) with the given d and f."""
    n = len(d)
    return np.column_stack([np.arange(1, n + 1), np.ones(n), d, f, np.zeros(n)]).astype(float)


SAW = curve([1.0, 2.0, 3.0], [10.0, 8.0, 12.0])


def test_work_along_the_saw_tooth():
    """Secants K_k = F_k / d_k: 10, 4, 4; W = sum K_k (d_k^2 - d_{k-1}^2) / 2
    = 10 x 1 / 2 + 4 x 3 / 2 + 4 x 5 / 2 = 5 + 6 + 10 = 21 J. Cut at a stop of 2.5 on the last
    secant: 5 + 6 + 4 x (6.25 - 4) / 2 = 15.5 J."""
    assert metrics.work(SAW, None) == pytest.approx(21.0, rel=1e-15)
    assert metrics.work(SAW, 2.5) == pytest.approx(15.5, rel=1e-15)


def test_peak_load_and_envelopes():
    """Envelope from the origin: x = 0, 1, 2, 3; F = 0, 10, 10, 12. Peak at the reach (3): 12;
    at a stop of 2.5: 10 + (12 - 10) / 2 = 11. A repeated displacement keeps its largest force:
    d = 1, 1, 2 and F = 5, 7, 6 give x = 0, 1, 2 and F = 0, 7, 7."""
    x, y = metrics.curve_envelope(SAW)
    np.testing.assert_array_equal(x, [0, 1, 2, 3])
    np.testing.assert_array_equal(y, [0, 10, 10, 12])
    assert metrics.peak_load(SAW, None) == 12.0
    assert metrics.peak_load(SAW, 2.5) == pytest.approx(11.0, rel=1e-15)
    x, y = metrics.curve_envelope(curve([1.0, 1.0, 2.0], [5.0, 7.0, 6.0]))
    np.testing.assert_array_equal(x, [0, 1, 2])
    np.testing.assert_array_equal(y, [0, 7, 7])
    xe, fe = metrics.envelope([1.0, 0.5, 2.0], [3.0, 4.0, 1.0])
    np.testing.assert_array_equal(xe, [1, 1, 2])
    np.testing.assert_array_equal(fe, [3, 4, 4])


def test_envelope_l2():
    """The same curve: 0; every force doubled: ||2e - e|| / ||e|| = 1."""
    assert metrics.envelope_l2(SAW, SAW, None) == 0.0
    doubled = SAW.copy()
    doubled[:, 3] *= 2
    assert metrics.envelope_l2(doubled, SAW, None) == pytest.approx(1.0, rel=1e-12)


def test_jaccard_and_first_jump():
    """|{2, 3}| / |{1, 2, 3, 4}| = 0.5; two empty sets agree (1). Running maximum of
    1, 2, 3, 1.5, 4 is 1, 2, 3, 3, 4: the first force below 0.8 x it is 1.5 (index 3)."""
    assert metrics.jaccard(np.array([1, 2, 3]), np.array([2, 3, 4])) == 0.5
    assert metrics.jaccard(np.array([]), np.array([])) == 1.0
    assert metrics.first_jump(np.array([1.0, 2.0, 3.0, 1.5, 4.0])) == 3


def test_crack_count_and_spacing(tmp_path):
    """Last snapshot (event 10), section 0.01 m^2, fraction 0.5 (projected area >= 0.005):
    area 0.008 x |1| counts (x = 0.2), 0.006 x |0.5| = 0.003 does not, 0.01 x |-0.9| = 0.009
    counts (x = 0.7): 2 cracks, spacing 0.5 m; the row of event 5 is ignored. Through cracks of
    a 0.012 m^2 tie (area >= 0.006, |n_x| >= 0.7): the first and third. Written as cracks.csv
    and read back, the same rows."""
    rows = np.array([[5, 1, 3, 0.02, 0, 0, 0.4, 0, 0, 1, 0, 0],
                     [10, 1, 3, 0.008, 0, 0, 0.2, 0, 0, 1, 0, 0],
                     [10, 2, 3, 0.006, 0, 0, 0.5, 0, 0, 0.5, 0.866, 0],
                     [10, 4, 3, 0.010, 0, 0, 0.7, 0, 0, -0.9, 0.436, 0]], dtype=float)
    n, s = metrics.crack_stats(rows, 0.01, 0.5)
    assert n == 2 and s == pytest.approx(0.5, rel=1e-12)
    np.testing.assert_array_equal(metrics.through_cracks(rows[1:], 0.012)[:, 1], [1, 4])
    from tdem.cracks import cracks_csv
    (tmp_path / "cracks.csv").write_text(cracks_csv(rows))
    np.testing.assert_array_equal(read_cracks(tmp_path), rows)


def test_read_envelope_of_a_run_folder(tmp_path):
    """curve.csv written by tdem.io and read back as its envelope: that of the saw-tooth."""
    from tdem.io import curve_text
    (tmp_path / "curve.csv").write_text(curve_text(SAW))
    x, y = read_envelope(tmp_path)
    np.testing.assert_array_equal(y, [0, 10, 10, 12])


# ------------------------------------------------------------------ a member's cross-section
def two_beams():
    """Beam 0 from (0, 0) to (1, 0), beam 1 from (2, 0) to (3, 0): only beam 0 crosses x = 0.5."""
    from types import SimpleNamespace
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    return SimpleNamespace(points=pts, beam_nodes=np.array([[0, 1], [2, 3]]),
                           beam_normal=np.array([[1.0, 0.0], [1.0, 0.0]]),
                           beam_length=np.array([1.0, 1.0]))


def test_axial_force_and_the_moment_of_a_tension_below_the_point():
    """EA = 2e6 N, EI = 3e3 N m^2, l = 1 m, u_x(j) = 1e-4: N = 2e6 x 1e-4 = 200 N (tension).
    The beam pulls its left particle towards +x with 200 N, 1 m below the point (0.5, 1):
    a sagging moment of 200 x 1 = 200 N m on the left part. A rigid rotation (u = theta x
    (-y, x), r = theta) gives no force and no moment."""
    lat = two_beams()
    ea, ei = np.array([2e6, 2e6]), np.array([3e3, 3e3])
    alive = np.array([True, True])
    cut = metrics.cut_beams(lat, 0.5, alive)
    np.testing.assert_array_equal(cut, [0])
    assert metrics.cut_beams(lat, 0.5, np.array([False, True])).size == 0
    u = np.zeros((4, 3))
    u[1, 0] = 1e-4
    assert metrics.axial_forces(lat, ea, u, cut)[0] == pytest.approx(200.0, rel=1e-12)
    assert metrics.section_moments(lat, ea, ei, u, cut, (0.5, 1.0))[0] == pytest.approx(200.0, rel=1e-12)
    theta = 1e-3
    rigid = np.column_stack([-theta * lat.points[:, 1], theta * lat.points[:, 0], np.full(4, theta)])
    assert abs(metrics.section_moments(lat, ea, ei, rigid, cut, (0.5, 1.0))[0]) < 1e-12


def test_the_moment_of_a_beam_in_pure_bending():
    """End rotations -phi (left) and +phi (right), no transverse displacement: curvature
    2 phi / l, moment EI 2 phi / l = 3e3 x 2e-3 / 1 = 6 N m, sagging, the same about any point
    (no end force: the shear 6 EI / l^2 (r_i + r_j) is zero)."""
    lat = two_beams()
    ea, ei = np.array([2e6, 2e6]), np.array([3e3, 3e3])
    u = np.zeros((4, 3))
    u[0, 2], u[1, 2] = -1e-3, 1e-3
    for about in ((0.5, 0.0), (0.5, 1.0), (-3.0, 2.0)):
        assert metrics.section_moments(lat, ea, ei, u, [0], about)[0] == pytest.approx(6.0, rel=1e-12)


# ------------------------------------------------------------------ a tie's cracks
def layered_tie(excess_mm: dict[int, float], eps: float = 1e-4):
    """21 grid layers 0.1 m apart, one concrete particle each at x = 0.1 k, stretched by eps, with
    the given excess opening (mm) across gap k (between layers k and k + 1)."""
    from types import SimpleNamespace
    x = 0.1 * np.arange(21)
    jumps = np.zeros(20)
    for k, w in excess_mm.items():
        jumps[k] = w * 1e-3
    u = np.zeros((21, 3))
    u[:, 0] = eps * x + np.concatenate([[0.0], np.cumsum(jumps)])
    cells = np.zeros((21, 2), dtype=int)
    cells[:, 0] = np.arange(21)
    lat = SimpleNamespace(points=np.column_stack([x, np.zeros(21)]), cell_index=cells,
                          particle_bar=np.full(21, -1))
    return lat, u


def test_cracks_two_cells_apart_are_two_cracks():
    """Openings 0.10 and 0.08 mm across gaps 5 and 7 (2 cells apart, nothing across gap 6): two
    cracks at x = 0.55 and 0.75 m, spacing 0.20 m. A crack spread over gaps 12, 13, 14 (0.02,
    0.10, 0.03 mm) is one crack of 0.15 mm at the weighted mid-gap 0.1 x (12.5 x 0.02 + 13.5 x
    0.1 + 14.5 x 0.03) / 0.15 = 0.1 x 2.035 / 0.15 = 1.35667 m. Spacings 0.20 and 0.60667 m: mean
    0.40333, largest 0.60667 m;
    widths 0.10, 0.08, 0.15 mm: mean 0.11 mm, largest 0.15 mm."""
    lat, u = layered_tie({5: 0.10, 7: 0.08, 12: 0.02, 13: 0.10, 14: 0.03})
    st = metrics.tie_stage(lat, u, eps_ref_max=2e-4)
    np.testing.assert_allclose(st["x"], [0.55, 0.75, 1.356667], atol=1e-6)
    assert st["n"] == 3
    assert st["s_mean"] == pytest.approx(0.403333, rel=1e-5) and st["s_max"] == pytest.approx(0.606667, rel=1e-5)
    assert st["w_mean"] == pytest.approx(0.11e-3, rel=1e-6) and st["w_max"] == pytest.approx(0.15e-3, rel=1e-6)


def test_spacing_off_axis_and_seed_statistics():
    """Cracks at 0.3, 0.1, 0.6 m: spacings 0.2 and 0.3 (mean 0.25, largest 0.3); one crack: no
    spacing. Axes at 0, 30, 50 and 90 degrees from x: 2 of 4 lie more than 45 degrees off.
    Values 1, 2, 3 and nan: mean 2, sd 1."""
    assert metrics.spacing_stats(np.array([0.3, 0.1, 0.6])) == pytest.approx((3, 0.25, 0.3), rel=1e-12)
    n, s, m = metrics.spacing_stats(np.array([0.3]))
    assert n == 1 and np.isnan(s) and np.isnan(m)
    a = np.radians([0.0, 30.0, 50.0, 90.0])
    assert metrics.off_axis_share(np.column_stack([np.cos(a), np.sin(a)])) == 0.5
    assert metrics.mean_sd([1.0, 2.0, 3.0, np.nan]) == pytest.approx((2.0, 1.0), rel=1e-12)
    assert metrics.nearest(np.array([0.4, 0.52, 0.6]), 0.5) == 1


def test_cracks_three_gaps_apart_stay_two_over_a_raised_valley():
    """Excess 0.10, 0.07, 0.07, 0.09 mm across gaps 5 to 8: maxima at gaps 5 and 8 (3 cells
    apart) with a valley of 0.07 >= half the lower maximum. The default rule makes one crack of
    0.33 mm; with merge_gaps = 2 (tie_stage) they are two, gap 7 shared between them: widths
    0.10 + 0.07 + 0.035 = 0.205 mm and 0.035 + 0.09 = 0.125 mm (the sum is kept), at
    (0.55 x 0.10 + 0.65 x 0.07 + 0.75 x 0.035) / 0.205 = 0.61829 m and (0.75 x 0.035 + 0.85 x 0.09)
    / 0.125 = 0.822 m."""
    lat, u = layered_tie({5: 0.10, 6: 0.07, 7: 0.07, 8: 0.09})
    xs, ws, _, _ = metrics.axial_cracks(lat, u, 2e-4)
    np.testing.assert_allclose(ws, [0.33e-3], rtol=1e-6)
    xs, ws, _, _ = metrics.axial_cracks(lat, u, 2e-4, merge_gaps=2)
    np.testing.assert_allclose(ws, [0.205e-3, 0.125e-3], rtol=1e-6)
    np.testing.assert_allclose(xs, [0.618293, 0.822], atol=1e-6)
    assert metrics.tie_stage(lat, u, 2e-4)["n"] == 2


def run_folder(path, rows, beam_state=None):
    """A run folder with curve.csv (rows: event, load factor, displacement, force, beam) and,
    with ``beam_state``, a checkpoint.npz."""
    path.mkdir()
    (path / "curve.csv").write_text(io.curve_text(np.array(rows, float)))
    if beam_state is not None:
        np.savez(path / "checkpoint.npz", beam_state=np.array(beam_state, np.int8))
    return path


def test_compare_runs_of_two_code_versions(tmp_path):
    """Old load factors 2, 0, 4 and new 2, 0, 4.4: the zero row is skipped, the largest relative
    difference is 0.4 / 4 = 0.1; displacements 1, 2, 4 against 1, 2.5, 4: 0.25; forces equal: 0.
    Same events and beams, same final states. One event more: the events differ (nan); one
    checkpoint missing: no verdict on the broken beams (None)."""
    old = run_folder(tmp_path / "old", [[1, 2, 1, 5, 3], [2, 0, 2, 6, 7], [3, 4, 4, 7, 1]], [0, 2, 2])
    new = run_folder(tmp_path / "new", [[1, 2, 1, 5, 3], [2, 0, 2.5, 6, 7], [3, 4.4, 4, 7, 1]], [0, 2, 2])
    c = compare_runs(old, new)
    assert c["events"] == 3 and c["same_events"] and c["same_broken"] is True
    assert c["rel_diff"] == pytest.approx({"load_factor": 0.1, "displacement": 0.25, "force": 0.0}, rel=1e-12)
    more = run_folder(tmp_path / "more", [[1, 2, 1, 5, 3], [2, 0, 2, 6, 7], [3, 4, 4, 7, 1], [4, 1, 5, 2, 0]])
    c = compare_runs(old, more)
    assert not c["same_events"] and c["same_broken"] is None and np.isnan(c["rel_diff"]["force"])
    assert metrics.max_rel_diff(np.zeros(2), np.ones(2)) == 0.0
