"""Reinforcement bars without extra dofs: snapping, steel/interface beams, tie and pull-out."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from sksparse.cholmod import cholesky

from helpers import CONCRETE, assert_same_run, scene
from tdem.errors import TdemError
from tdem.geometry import polyline_closest
from tdem.homogenize import homogenize
from tdem.io import read_curve
from tdem.lattice import KIND_INTERFACE, KIND_STEEL
from tdem.prediction import Predictor
from tdem.run import prepare, run_scene
from tdem.scene import load_scene

SCENES = Path(__file__).resolve().parents[1] / "scenes"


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


@pytest.mark.parametrize("dim,case", [(2, "bent"), (3, "straight"), (3, "stirrup")])
def test_parallel_link_keeps_the_concrete_link_beside_the_steel_beam(dim, case):
    """link = "parallel": same nuclei and facets as "replace"; the facet beams between
    consecutive bar particles turn interface (concrete section, the bar's theta_cr_interface) and
    the steel beams are appended after the facet beams, between the same pairs, with no facet."""
    bars = (BARS_2D if dim == 2 else BARS_3D)[case]
    rep = prepare(scene(block(dim, bars=bars)))
    par = prepare(scene(block(dim, bars=bars, link="parallel", theta_cr_interface=3e-4)))
    conc = prepare(scene(block(dim, bars=bars, steel=False)))
    lr, lp = rep.lattice, par.lattice
    nf = conc.lattice.beam_count
    np.testing.assert_array_equal(lp.points, lr.points)
    np.testing.assert_array_equal(lp.beam_nodes[:nf], lr.beam_nodes)
    steel_r = np.flatnonzero(lr.beam_kind == KIND_STEEL)
    steel_p = np.flatnonzero(lp.beam_kind == KIND_STEEL)
    order = lambda idx, nodes: idx[np.lexsort(nodes[idx].T[::-1])]      # noqa: E731
    steel_r, steel_p = order(steel_r, lr.beam_nodes), order(steel_p, lp.beam_nodes)
    assert len(steel_p) == len(steel_r) > 3 and steel_p.min() == nf and \
        lp.beam_count == nf + len(steel_r)
    np.testing.assert_array_equal(lp.beam_nodes[steel_p], lr.beam_nodes[steel_r])
    assert np.all(lp.beam_facet[steel_p] == 0) and np.all(np.diff(lp.facet_ptr)[steel_p] == 0)
    assert len(lp.facet_ptr) == lp.beam_count + 1
    np.testing.assert_allclose(lp.beam_length[steel_p], lr.beam_length[steel_r], rtol=1e-15)
    np.testing.assert_allclose(np.abs((lp.beam_normal[steel_p] * lr.beam_normal[steel_r]).sum(1)), 1)
    # the concrete links between bar particles are interface beams with the concrete section
    assert np.all(lp.beam_kind[steel_r] == KIND_INTERFACE)
    np.testing.assert_allclose(par.model.ea[steel_r], conc.model.ea[steel_r], rtol=1e-15)
    np.testing.assert_allclose(par.model.inv_theta_cr[steel_r], 1 / 3e-4)
    np.testing.assert_allclose(par.model.inv_eps_cr[steel_r], 1 / CONCRETE["eps_cr"])
    np.testing.assert_allclose(par.model.ea[steel_p], rep.model.ea[steel_r], rtol=1e-15)
    assert np.all(par.model.inv_eps_cr[steel_p] == 0) and np.all(par.model.inv_theta_cr[steel_p] == 0)
    # every other beam is the same in both
    others = np.setdiff1d(np.arange(nf), steel_r)
    np.testing.assert_array_equal(lp.beam_kind[others], lr.beam_kind[others])
    np.testing.assert_array_equal(par.model.ea[others], rep.model.ea[others])


def test_parallel_link_adds_the_steel_to_the_remeshed_concrete():
    """Homogenized E_x along four bars: parallel - remeshed concrete = E_s A_s / A, the steel
    term itself (4 x 200 GPa x pi 0.02^2 / 4 / 1 m^2 = 251.3 MPa) within 5 % (measured +1.2 %:
    the bars' bending adds little); replace below the remeshed concrete (the steel beams are
    softer than the concrete links they replace)."""
    bars = [[[0.0, y, z], [1.0, y, z]] for y in (0.3125, 0.6875) for z in (0.3125, 0.6875)]
    cells = [8, 8, 8]
    e = {}
    for key, extra in {"conc": dict(steel=False), "rep": {}, "par": dict(link="parallel")}.items():
        p = prepare(scene(block(3, cells, bars=bars, **extra)))
        e[key] = homogenize(p.model, p.solid)["E_x"]
    steel = 4 * 200e9 * np.pi * 0.02**2 / 4 / 1.0
    assert steel == pytest.approx(251.327e6, rel=1e-5)
    assert e["par"] - e["conc"] == pytest.approx(steel, rel=0.05)
    assert e["rep"] < e["conc"] < e["par"]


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
    link the chains again (docs/model.md, section 6: consecutive particles must share a facet)."""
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
    with pytest.raises(TdemError, match=r"rebar\[0\]: two consecutive particles of the bar share no facet"):
        prepare(scene(data))


@pytest.fixture(scope="module")
def tie_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tie")
    s = load_scene(SCENES / "tie2d.toml")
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


def test_parallel_tie_cracks_the_concrete_across_the_bar_while_the_steel_holds(tmp_path):
    """tie2d with link = "parallel": the concrete links between bar particles crack (the facet
    of a crack crosses the bar), the steel beams beside them never break, the ParaView files and
    the render are written (the steel beams have no facet polygon), and the tie still stiffens
    towards E_s A_s / L once cracked."""
    s = load_scene(SCENES / "tie2d.toml")
    s = replace(s, rebars=tuple(replace(b, link="parallel") for b in s.rebars),
                output=replace(s.output, every=200))
    summary = run_scene(s, tmp_path)
    curve = read_curve(tmp_path / "curve.csv")
    lat = prepare(s).lattice
    steel = np.flatnonzero(lat.beam_kind == KIND_STEEL)
    broken = curve[:, 4].astype(int)
    assert summary["stop_reason"] == "displacement" and not np.any(np.isin(broken, steel))
    on_bar = lat.particle_bar >= 0
    across = broken[on_bar[lat.beam_nodes[broken, 0]] & on_bar[lat.beam_nodes[broken, 1]]]
    assert len(across) >= 3          # concrete across the bar broke at least at 3 crack sites
    assert (tmp_path / "tdem.pvd").is_file() and any((tmp_path / "renders").glob("*.png"))
    d, f = curve[:, 2], curve[:, 3]
    late = d > 0.6e-3
    slope = np.polyfit(d[late], f[late], 1)[0]
    assert slope == pytest.approx(200e9 * np.pi * 0.016**2 / 4 / 1.0, rel=0.10)


def test_parallel_tie_resumes_byte_identical(tmp_path):
    """The appended steel beams are rebuilt identically on --resume: an interrupted parallel run
    ends with the curve and cracks of an uninterrupted one."""
    s = load_scene(SCENES / "tie2d.toml")
    s = replace(s, rebars=tuple(replace(b, link="parallel") for b in s.rebars),
                analysis=replace(s.analysis, max_events=120),
                output=replace(s.output, every=25, vtu=False, render=False))
    run_scene(s, tmp_path / "full")
    run_scene(s, tmp_path / "part", max_events=55)
    run_scene(s, tmp_path / "part", resume=True)
    assert len((tmp_path / "full/curve.csv").read_bytes().splitlines()) == 121   # header + 120
    for name in ("curve.csv", "cracks.csv"):
        assert (tmp_path / "full" / name).read_bytes() == (tmp_path / "part" / name).read_bytes()
    assert_same_run(tmp_path / "full", tmp_path / "part")


def test_drift_after_1000_events_of_a_real_run():
    """1,000 downdates of the cracking tie, each carrying the forward solve of the tracked rhs
    (the fused path, Factor.solution), against fresh factorizations.

    After 1,000 cracks the tie's K is ill-conditioned: two fresh factorizations that differ only
    in their ordering already disagree by ~7e-8. The downdated factor must agree with a fresh
    one to 1e-9, or at least as well as two fresh ones agree with each other, and so must the
    next critical beam and load factor.
    """
    s = load_scene(SCENES / "tie2d.toml")
    p = prepare(s)
    pred = Predictor(p.model, p.dofmap)
    for _ in range(1000):
        pred.step()
    assert pred.state.refactorizations == 0 and pred.factor.updates == 1000 + len(pred.state.pins)
    k = pred.current_k_ff()
    ref = cholesky(k)(pred.state.rhs)
    natural = cholesky(k, ordering_method="natural")(pred.state.rhs)
    got = pred.factor.solution()
    rel = lambda x, y: np.linalg.norm(x - y) / np.linalg.norm(y)  # noqa: E731
    assert rel(got, ref) < max(1e-9, rel(natural, ref))          # measured 7.6e-9 (natural 7.2e-8)
    assert rel(got, pred.factor.solve(pred.state.rhs)) < max(1e-9, rel(natural, ref))   # 1.0e-9
    lams = []
    for u_free in (got, ref, natural):
        u = p.dofmap.scatter(u_free)
        lam = pred.kernels.critical(u, pred.state.beam_state, False)
        lams.append(pred.kernels.argmin(lam))
    (l_got, b_got), (l_ref, b_ref), (l_nat, _) = lams
    assert b_got == b_ref
    assert abs(l_got - l_ref) <= max(1e-9 * l_ref, 2 * abs(l_nat - l_ref))
    assert pred.state.max_residual < 1e-10


def test_pullout_peak_falls_with_the_interface_threshold(tmp_path):
    base = load_scene(SCENES / "pullout2d.toml")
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


def test_a_bar_path_leaving_the_solid_names_its_path(tmp_path):
    """A path file whose polyline leaves the box: the error names rebar[0].path and the file as
    the scene wrote it, not points the file never showed."""
    import trimesh
    from tdem.errors import TdemError
    path = trimesh.load_path(np.array([[0.0, 0.2], [1.5, 0.2]]))
    (tmp_path / "bar.dxf").write_text(path.export(file_type="dxf"))
    doc = block(2, bars=[])
    doc["rebar"] = [{"path": "bar.dxf", "diameter": 0.02}]
    with pytest.raises(TdemError, match=r"rebar\[0\]\.path: rebar leaves the solid \[0, box\], "
                       r"got 'bar\.dxf'$"):
        scene(doc, str(tmp_path / "scene.toml"))


def test_a_steel_beam_twists_with_g_from_the_steels_poisson_ratio():
    """Torsion of one steel beam: a bar on the axis of two regular 3D cells (0.02 x 0.01 x 0.01
    m) puts both nuclei on it, so the only beam is steel: phi 8 mm, J = 2 I = pi phi^4 / 32,
    G = E_s / (2 (1 + nu_s)), nu_s = 0.3. Clamped at x_min and twisted at x_max, the unit solution's
    torque over the twist is G J / l (l = 0.01 m); EA / l and EI for the axial and bending
    rows."""
    phi, e_s, length = 0.008, 200e9, 0.01
    data = {"name": "twist", "dim": 3, "seed": 1, "geometry": {"box": [0.02, 0.01, 0.01]},
            "lattice": {"cells": [2, 1, 1], "randomness": 0.0}, "concrete": dict(CONCRETE),
            "rebar": [{"points": [[0.0, 0.005, 0.005], [0.02, 0.005, 0.005]], "diameter": phi}],
            "support": [{"region": "x_min", "fix": ["ux", "uy", "uz", "rx", "ry", "rz"]}],
            "load": [{"region": "x_max", "displacement": {"ux": 1e-6, "rx": 1e-3}}],
            "analysis": {"max_events": 1}}
    p = prepare(scene(data))
    lat = p.lattice
    assert lat.beam_count == 1 and lat.beam_kind[0] == KIND_STEEL
    assert lat.beam_length[0] == pytest.approx(length, rel=1e-12)
    u, forces = Predictor(p.model, p.dofmap).solve()
    end = int(np.argmax(lat.points[:, 0]))
    area, inertia = np.pi * phi**2 / 4.0, np.pi * phi**4 / 64.0
    g = e_s / (2.0 * (1.0 + 0.3))
    assert forces[end, 3] / u[end, 3] == pytest.approx(g * 2.0 * inertia / length, rel=1e-12)
    assert forces[end, 0] / u[end, 0] == pytest.approx(e_s * area / length, rel=1e-12)
    assert p.model.ei[0] == pytest.approx(e_s * inertia, rel=1e-12)
