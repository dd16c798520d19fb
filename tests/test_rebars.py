"""Reinforcement bars without extra dofs: snapping, steel/interface beams, tie and pull-out."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from sksparse.cholmod import cholesky

from helpers import CONCRETE, scene
from tdem.errors import TdemError
from tdem.geometry import polyline_closest
from tdem.homogenize import homogenize
from tdem.io import read_curve
from tdem.lattice import KIND_INTERFACE, KIND_STEEL
from tdem.prediction import Predictor
from tdem.run import prepare, run_scene
from tdem.scene import load_scene


def block(dim=2, cells=None, bars=(), **extra) -> dict:
    box = [1.0, 1.0] if dim == 2 else [1.0, 1.0, 1.0]
    d = {"name": "block", "dim": dim, "seed": 3, "geometry": {"box": box},
         "lattice": {"cells": cells or ([24, 24] if dim == 2 else [8, 8, 8])},
         "concrete": dict(CONCRETE), "analysis": {"kind": "homogenize"},
         "rebar": [{"points": b, "diameter": 0.02, **extra} for b in bars]}
    return d


BARS_2D = {
    "straight": [[[0.0, 0.31], [1.0, 0.31]]],
    "bent": [[[0.0, 0.2], [0.5, 0.2], [0.8, 0.7], [0.8, 1.0]]],
    "two": [[[0.0, 0.3], [1.0, 0.3]], [[0.0, 0.7], [1.0, 0.7]]],
}
BARS_3D = {
    "straight": [[[0.0, 0.3, 0.3], [1.0, 0.3, 0.3]]],
    "bent": [[[0.0, 0.2, 0.2], [0.6, 0.2, 0.2], [0.6, 0.8, 0.7]]],
    "stirrup": [[[0.5, 0.2, 0.2], [0.5, 0.8, 0.2], [0.5, 0.8, 0.8], [0.5, 0.2, 0.8], [0.5, 0.2, 0.2]]],
}
CASES = [(2, k) for k in BARS_2D] + [(3, k) for k in BARS_3D]


@pytest.mark.parametrize("dim,case", CASES)
def test_bar_nuclei_lie_on_their_bars_and_form_steel_chains(dim, case):
    bars = (BARS_2D if dim == 2 else BARS_3D)[case]
    p = prepare(scene(block(dim, bars=bars)))
    lat, m = p.lattice, p.model
    for b, pts in enumerate(bars):
        poly = np.asarray(pts)
        members = np.flatnonzero(lat.particle_bar == b)
        foot, s = polyline_closest(lat.points[members], poly)
        np.testing.assert_allclose(lat.points[members], foot, atol=1e-12)
        steel = np.flatnonzero((lat.beam_kind == KIND_STEEL) & (lat.beam_bar == b))
        closed = np.allclose(poly[0], poly[-1])
        assert len(steel) == len(members) - (0 if closed else 1)     # a chain (a loop if closed)
        nodes = lat.beam_nodes[steel]
        assert np.all(lat.particle_bar[nodes] == b)
        degree = np.bincount(nodes.ravel(), minlength=lat.particle_count)[members]
        assert degree.max() == 2 and (closed or np.sum(degree == 1) == 2)
        phi = 0.02
        np.testing.assert_allclose(m.ea[steel], 200e9 * np.pi * phi**2 / 4, rtol=1e-14)
        np.testing.assert_allclose(m.ei[steel], 200e9 * np.pi * phi**4 / 64, rtol=1e-14)
        assert np.all(m.inv_eps_cr[steel] == 0) and np.all(m.inv_theta_cr[steel] == 0)
        # the bar crosses no cell that was left unsnapped: every sample's nearest nucleus is a member
        t = np.linspace(0, 1, 400)[:, None]
        samples = np.concatenate([a + t * (c - a) for a, c in zip(poly[:-1], poly[1:])])
        d2 = ((samples[:, None, :] - lat.points[None]) ** 2).sum(-1)
        nearest = np.argmin(d2, axis=1)
        assert np.all(np.isin(nearest, members))


def test_interface_beams_use_their_rotation_threshold():
    p = prepare(scene(block(2, bars=BARS_2D["straight"], theta_cr_interface=2e-4)))
    lat, m = p.lattice, p.model
    iface = lat.beam_kind == KIND_INTERFACE
    on_bar = lat.particle_bar >= 0
    touching = on_bar[lat.beam_nodes[:, 0]] | on_bar[lat.beam_nodes[:, 1]]
    assert np.array_equal(iface, touching & (lat.beam_kind != KIND_STEEL))
    np.testing.assert_allclose(m.inv_theta_cr[iface], 1 / 2e-4)
    np.testing.assert_allclose(m.inv_eps_cr[iface], 1 / CONCRETE["eps_cr"])
    np.testing.assert_allclose(m.inv_theta_cr[lat.beam_kind == 0], 1 / CONCRETE["theta_cr"])


def test_steel_false_moves_nuclei_but_keeps_concrete():
    p = prepare(scene(block(2, bars=BARS_2D["two"], steel=False)))
    assert np.all(p.lattice.beam_kind == 0)
    assert np.sum(p.lattice.particle_bar >= 0) > 40


@pytest.mark.parametrize("dim", [2, 3])
def test_remeshing_changes_e_by_less_than_one_percent(dim):
    cells = [48, 48] if dim == 2 else [10, 10, 10]
    bars = BARS_2D["two"] if dim == 2 else [[[0.0, y, z], [1.0, y, z]] for y in (0.27, 0.73)
                                            for z in (0.27, 0.73)]
    ref = prepare(scene(block(dim, cells)))
    bar = prepare(scene(block(dim, cells, bars=bars, steel=False)))
    r0, r1 = homogenize(ref.model, ref.solid), homogenize(bar.model, bar.solid)
    for axis in "xyz"[:dim]:
        assert abs(r1[f"E_{axis}"] / r0[f"E_{axis}"] - 1) < 0.01
        assert abs(r1[f"nu_{axis}"] - r0[f"nu_{axis}"]) < 0.01


def test_gaps_in_a_bar_chain_are_filled_on_the_bar():
    """Neighbouring bars closer than a cell steal cells from each other; nuclei added on the bar
    link the chains again (MODEL.md section 6: consecutive particles must share a facet)."""
    bars = [[[0.0, y], [1.0, y]] for y in (0.45, 0.5, 0.55)]       # 0.05 apart, cells 1/16
    p = prepare(scene(block(2, [16, 16], bars=bars)))
    lat = p.lattice
    for b, pts in enumerate(bars):
        members = np.flatnonzero(lat.particle_bar == b)
        foot, _ = polyline_closest(lat.points[members], np.asarray(pts))
        np.testing.assert_allclose(lat.points[members], foot, atol=1e-12)
        steel = np.flatnonzero((lat.beam_kind == KIND_STEEL) & (lat.beam_bar == b))
        assert len(steel) == len(members) - 1
    assert lat.particle_count > 16 * 16 - 3 * 16        # merges drop some, gap nuclei add some


def test_the_close_bars_case_needs_the_gap_filling(monkeypatch):
    import tdem.lattice
    monkeypatch.setattr(tdem.lattice, "GAP_ROUNDS", 0)
    bars = [[[0.0, y], [1.0, y]] for y in (0.45, 0.5, 0.55)]
    with pytest.raises(TdemError, match="share no facet"):
        prepare(scene(block(2, [16, 16], bars=bars)))


def test_unlinked_consecutive_bar_particles_are_an_error(monkeypatch):
    # a bar along a diagonal of the regular grid: consecutive cells touch at a corner only;
    # with gap filling switched off the chain cannot be linked
    import tdem.lattice
    monkeypatch.setattr(tdem.lattice, "GAP_ROUNDS", 0)
    data = block(2, [10, 10], bars=[[[0.0, 0.0], [1.0, 1.0]]])
    data["lattice"]["randomness"] = 0.0
    with pytest.raises(TdemError, match=r"rebar\[0\]: consecutive bar particles share no facet"):
        prepare(scene(data))


@pytest.fixture(scope="module")
def tie_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tie")
    s = load_scene("scenes/tie2d.toml")
    return s, run_scene(s, out), read_curve(out / "curve.csv")


def test_steel_never_breaks_and_the_tie_stiffens_towards_es_as(tie_run):
    s, summary, curve = tie_run
    lat = prepare(s).lattice
    steel = np.flatnonzero(lat.beam_kind == KIND_STEEL)
    assert not np.any(np.isin(curve[:, 4].astype(int), steel))
    assert summary["stop_reason"] == "displacement" and summary["events"] > 300
    d, f = curve[:, 2], curve[:, 3]
    first_crack = f[0]
    assert f[-1] > 1.3 * first_crack                   # rises past the first cracking force
    es_as_l = 200e9 * np.pi * 0.016**2 / 4 / 1.0
    late = d > 0.6e-3
    slope = np.polyfit(d[late], f[late], 1)[0]
    assert slope == pytest.approx(es_as_l, rel=0.08)   # measured: 0.988 E_s A_s / L


def test_drift_after_1000_events_of_a_real_run():
    """1,000 downdates of the cracking tie against fresh factorizations.

    After 1,000 cracks the tie's K is ill-conditioned: two fresh factorizations that differ only
    in their ordering already disagree by ~7e-8. The downdated factor must agree with a fresh
    one to 1e-9, or at least as well as two fresh ones agree with each other, and so must the
    next critical beam and load factor.
    """
    s = load_scene("scenes/tie2d.toml")
    p = prepare(s)
    pred = Predictor(p.model, p.dofmap)
    for _ in range(1000):
        pred.step()
    assert pred.refactorizations == 0 and pred.factor.updates == 1000 + len(pred.pins)
    k = pred.current_k_ff()
    ref = cholesky(k)(pred.rhs)
    natural = cholesky(k, ordering_method="natural")(pred.rhs)
    got = pred.factor.solve(pred.rhs)
    rel = lambda x, y: np.linalg.norm(x - y) / np.linalg.norm(y)  # noqa: E731
    assert rel(got, ref) < max(1e-9, rel(natural, ref))
    lams = []
    for u_free in (got, ref, natural):
        u = p.dofmap.scatter(u_free)
        lam = pred.kernels.critical(u, pred.beam_state, False)
        lams.append(pred.kernels.argmin(lam))
    (l_got, b_got), (l_ref, b_ref), (l_nat, _) = lams
    assert b_got == b_ref
    assert abs(l_got - l_ref) <= max(1e-9 * l_ref, 2 * abs(l_nat - l_ref))
    assert pred.max_residual < 1e-10


def test_pullout_peak_falls_with_the_interface_threshold(tmp_path):
    base = load_scene("scenes/pullout2d.toml")
    base = replace(base, lattice=replace(base.lattice, cells=(36, 24)))
    peaks = []
    for th in (2e-4, 4e-4, 8e-4):
        s = replace(base, rebars=(replace(base.rebars[0], theta_cr_interface=th),))
        peaks.append(run_scene(s, tmp_path / f"t{th}")["peak_force"])
    assert peaks[0] < peaks[1] < peaks[2]


def test_bar_path_loaded_with_trimesh(tmp_path):
    """A bar given as a path file (DXF, read by trimesh) equals the same bar given as points."""
    import trimesh
    pts = np.array([[0.0, 0.2], [0.5, 0.2], [0.8, 0.7], [0.8, 1.0]])
    path = trimesh.load_path(pts)
    (tmp_path / "bar.dxf").write_text(path.export(file_type="dxf"))
    by_file = block(2, bars=[])
    by_file["rebar"] = [{"path": "bar.dxf", "diameter": 0.02}]
    s_file = scene(by_file, str(tmp_path / "scene.toml"))
    np.testing.assert_allclose(s_file.rebars[0].points, pts, atol=1e-12)
    lat_file = prepare(s_file).lattice
    lat_pts = prepare(scene(block(2, bars=[pts.tolist()]))).lattice
    np.testing.assert_array_equal(lat_file.points, lat_pts.points)
    np.testing.assert_array_equal(lat_file.beam_kind, lat_pts.beam_kind)
