"""Bond slip (``[[rebar]] bond = "slip"``): MC2010's tau(s) on zero-length bond links between the
bar particles and their steel nodes, carried as secant steps."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import CONCRETE, assert_same_run, scene
from tdem import references
from tdem.bond import BondLaw, BondLinks, steel_nodes
from tdem.errors import TdemError
from tdem.lattice import KIND_BOND, KIND_STEEL, Lattice
from tdem.run import prepare, run_scene

PHI, F_CM = 0.016, 39e6


def law(**kw) -> BondLaw:
    p = references.mc2010_bond_parameters(F_CM, PHI, c_clear=0.6 * PHI)
    p.update(kw)
    return BondLaw(**p, s0=p["s1"] / 100)


def test_mc2010_parameters_are_the_codes_table():
    """Table 6.1-1, good bond, pull-out: tau_max = 2.5 sqrt(f_cm[MPa]), s1 1 mm, s2 2 mm,
    s3 = c_clear, alpha 0.4, tau_f = 0.4 tau_max; splitting (6.1-5) by hand for phi 16 mm,
    c_min 33.5 mm, c_max 40 mm, f_cm 39 MPa."""
    p = references.mc2010_bond_parameters(F_CM, PHI, c_clear=0.01)
    assert p["tau_max"] == pytest.approx(2.5 * np.sqrt(39.0) * 1e6, rel=1e-14)
    assert (p["s1"], p["s2"], p["s3"], p["alpha"]) == (1e-3, 2e-3, 0.01, 0.4)
    assert p["tau_f"] == pytest.approx(0.4 * p["tau_max"], rel=1e-14)
    sp = references.mc2010_bond_parameters(F_CM, PHI, "splitting", c_min=0.0335, c_max=0.040)
    tau = 6.5 * (39 / 25) ** 0.25 * (25 / 16) ** 0.2 * (33.5 / 16) ** 0.33 * (40 / 33.5) ** 0.1 * 1e6
    assert sp["tau_max"] == pytest.approx(tau, rel=1e-12)
    assert sp["s1"] == sp["s2"] == pytest.approx(1e-3 * (tau / p["tau_max"]) ** 2.5, rel=1e-12)
    assert sp["s3"] == pytest.approx(1.2 * sp["s1"]) and sp["tau_f"] == 0.0


def test_the_law_and_its_secants():
    """tau(s) on its four branches; breakpoints increasing, hitting s1, s2, s3; each secant
    tau(s_k) / s_k smaller than the one before (every step a downdate) and within tol of
    tau over the slips [s_(k-1), s_k] it covers on the rise and the plateau."""
    b = law()
    assert b.tau(b.s1) == b.tau_max and b.tau(1.5e-3) == b.tau_max
    assert b.tau(b.s1 / 32) == pytest.approx(b.tau_max / 32 ** 0.4, rel=1e-14)
    mid = (b.s2 + b.s3) / 2
    assert b.tau(mid) == pytest.approx((b.tau_max + b.tau_f) / 2, rel=1e-14)
    assert b.tau(2 * b.s3) == b.tau_f
    s, k = b.breakpoints(), b.secants()
    assert np.all(np.diff(s) > 0) and np.all(np.diff(k) < 0)
    for x in (b.s1, b.s2, b.s3):
        assert np.min(np.abs(s - x)) <= 1e-15 * x
    cover = s[1:] <= b.s2 * (1 + 1e-12)
    ratio = k[1:][cover] * s[:-1][cover] / b.tau(s[:-1][cover])
    assert np.all(ratio >= 1 - b.tol - 1e-12) and np.all(ratio <= 1 + 1e-12)


def two_node(length=0.05):
    """A concrete particle held fixed and a steel node at the same place pulled along the
    link's tangent x by a unit slip, its other dofs free (held by the link's springs)."""
    from tdem.assembly import make_dofmap
    from tdem.model import Model
    t = np.array([1.0, 0.0, 0.0])
    zero3, one = np.zeros((0, 3)), np.ones(1)
    lat = Lattice(3, 1.0, np.ones(3), np.zeros((2, 3)), np.zeros((2, 3), dtype=np.int64),
                  np.array([1.0, 0.0]), np.array([0, 0]), np.array([[0, 1]]), one * length,
                  t[None], np.zeros(1), np.zeros((1, 3)), np.array([KIND_BOND], dtype=np.int8),
                  np.array([0]), zero3, np.zeros(2, dtype=np.int64), np.zeros(0, dtype=np.int64),
                  np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(1, dtype=np.int64),
                  np.zeros(0, dtype=np.int64))
    b = law()
    s, k = b.breakpoints(), b.secants()
    area = np.pi * PHI * length
    links = BondLinks(np.array([0]), np.array([0]), t[None], one * length, one * area, one * 1e9,
                      one * 1e5, np.append(s[:-1], np.inf)[None], k[None])
    z = np.zeros(1)
    model = Model(lat, z, z, z, z, z, bond=links)        # a link's stiffness is all its own
    cons = [(np.array([0]), c, 0.0, "support") for c in range(6)]
    cons += [(np.array([1]), 0, 1.0, "load")]
    return model, make_dofmap(6, 2, cons), b, area


def test_a_bond_link_follows_mc2010_at_its_secant_points():
    """Each event of a lone link is its next secant step, at the slip s_k of a breakpoint, with
    the force pi phi l tau(s_k) of MC2010's curve there (closed form, to 1e-12); the reactions of
    tdem.forces give the same force."""
    from tdem import forces
    from tdem.prediction import Predictor
    model, dm, b, area = two_node()
    pred = Predictor(model, dm)
    s = b.breakpoints()
    for k in range(len(s) - 1):
        ev = pred.step()
        assert ev.kind == "bond" and ev.beam == 0
        assert ev.load_factor == pytest.approx(s[k], rel=1e-12)
        assert ev.force == pytest.approx(area * float(b.tau(s[k])), rel=1e-12)
        sec = forces.sections(model, pred.state.beam_state, bond_stage=pred.state.bond_stage - 1)
        nodal = forces.nodal_forces(model.lattice, sec, ev.load_factor * ev.u1)
        assert float(nodal[1, :3] @ model.bond.tangent[0]) == pytest.approx(ev.force, rel=1e-12)
    with pytest.raises(StopIteration):
        pred.step()


def slip_tie(cells=(10, 3), seed=1, link="composite", y=0.06, **bond) -> dict:
    """A small 2D tie: a 0.5 x 0.12 m plate, one 16 mm bar along it (at height y) with bond slip."""
    return {"name": "tie", "dim": 2, "seed": seed,
            "geometry": {"box": [0.5, 0.12], "thickness": 0.1},
            "lattice": {"cells": list(cells)}, "concrete": dict(CONCRETE),
            "rebar": [{"points": [[0.0, y], [0.5, y]], "diameter": PHI, "link": link,
                       "bond": "slip", "bond_f_cm": F_CM, **bond}],
            "support": [{"region": "x_min", "fix": ["ux"]},
                        {"region": {"point": [0.0, 0.0]}, "fix": ["uy", "rz"]}],
            "load": [{"region": "x_max", "displacement": {"ux": 1e-4}}],
            "analysis": {"max_events": 120, "stop_displacement": 0.002},
            "output": {"every": 20, "vtu": True, "render": True}}


def test_steel_nodes_sit_beside_the_bar_particles():
    """One steel node per bar particle, at its place with no volume, linked to it by one bond
    link (tangent x, length the bar it carries: they add up to the bar); the steel beams join
    the steel nodes only; the rigid default has no node and no link."""
    p = prepare(scene(slip_tie()))
    lat = p.lattice
    node = steel_nodes(lat)
    links = np.flatnonzero(lat.beam_kind == KIND_BOND)
    i, j = lat.beam_nodes[links].T
    assert node.sum() == len(links) > 0 and np.all(node[j]) and not np.any(node[i])
    assert np.array_equal(lat.points[i], lat.points[j]) and np.all(lat.particle_volume[j] == 0)
    np.testing.assert_allclose(lat.beam_normal[links], [[1.0, 0.0]] * len(links), atol=1e-12)
    assert lat.beam_length[links].sum() == pytest.approx(0.5, rel=1e-12)
    steel = lat.beam_kind == KIND_STEEL
    assert np.all(node[lat.beam_nodes[steel]])
    rigid = slip_tie()
    rigid["rebar"][0] = {k: v for k, v in rigid["rebar"][0].items() if not k.startswith("bond")}
    r = prepare(scene(rigid)).lattice
    assert not np.any(r.beam_kind == KIND_BOND) and r.particle_count == lat.particle_count - len(links)


@pytest.mark.parametrize("link", ["composite", "embedded"])
def test_the_slip_candidate_is_exact_against_a_brute_force_search(link):
    """At each event the bond candidate's load factor is the smallest lambda at which some
    link's slip |lambda t . (u_node - u_particle - theta_particle x r)| (r the arm from the
    particle to the node: 0 beside a bar particle) reaches its stage's breakpoint, found by a
    bisection on the slips of the displacement field (1e-12 relative)."""
    from tdem.prediction import Predictor
    p = prepare(scene(slip_tie(link=link, y=0.05)))
    pred = Predictor(p.model, p.dofmap)
    b = p.model.bond
    nodes = p.lattice.beam_nodes[b.beams]
    r = p.lattice.points[nodes[:, 1]] - p.lattice.points[nodes[:, 0]]
    assert (np.abs(r).max() > 0.005) == (link == "embedded")
    seen = 0
    for _ in range(60):
        u, ev = pred.solve_drift()
        lam, beam = pred.law("bond").candidate(pred, ev)
        th = u[nodes[:, 0], 2]
        point = u[nodes[:, 0], :2] + th[:, None] * np.column_stack([-r[:, 1], r[:, 0]])
        slip = np.abs(np.einsum("ij,ij->i", u[nodes[:, 1], :2] - point, b.tangent))
        target = b.target(pred.state.bond_stage)
        reached = lambda x: np.any(x * slip >= target)          # noqa: E731
        lo, hi = 0.0, 1.0
        while not reached(hi):
            hi *= 2
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if reached(mid) else (mid, hi)
        assert lam == pytest.approx(hi, rel=1e-12)
        first = np.flatnonzero(hi * slip >= target * (1 - 1e-12))
        assert beam == b.beams[first].min()
        event = pred.step()
        seen += event.kind == "bond"
    assert seen >= 10


@pytest.mark.parametrize("link", ["composite", "embedded"])
def test_bond_slip_resume_is_byte_identical(tmp_path, link):
    doc = slip_tie(link=link)
    doc["output"] = {"every": 20, "vtu": False, "render": False}
    full = tmp_path / "full"
    s = run_scene(scene(doc), full)
    assert s["bond_steps"] > 10
    part = tmp_path / "part"
    run_scene(scene(doc), part, max_events=57)
    run_scene(scene(doc), part, resume=True)
    assert_same_run(full, part)


@pytest.fixture(scope="module")
def slip_run(tmp_path_factory):
    """The small slip tie run once, with VTU and renders: (its folder, its summary)."""
    out = tmp_path_factory.mktemp("slip") / "run"
    return out, run_scene(scene(slip_tie()), out)


def test_outputs_of_a_slip_run(slip_run):
    """VTU (a vertex per particle and steel node, a line per beam and link), renders, cracks,
    reactions: written, and the reactions balance (the x_max load against the x_min support)."""
    from tdem.io import read_npz
    out, s = slip_run
    assert s["events"] > 50 and s["bond_links"] > 0 and s["bond_steps"] > 0
    import meshio
    vtus = sorted((out / "vtu").glob("particles_*.vtu"))
    lat = read_npz(out / "lattice.npz")
    mesh = meshio.read(vtus[-1])
    assert len(mesh.points) == len(lat["points"])
    assert sum(len(c.data) for c in mesh.cells if c.type == "line") == len(lat["beam_nodes"])
    assert any(out.rglob("*.png"))
    rows = np.genfromtxt(out / "reactions.csv", delimiter=",", names=True, dtype=None, encoding=None)
    last = rows[rows["event"] == rows["event"].max()]
    fx = {r["region"]: r["Fx"] for r in last}
    assert fx["load[0]"] == pytest.approx(-fx["support[0]"], rel=1e-9)


@pytest.mark.parametrize("key, value, match", [
    ("bond", "glue", "rebar[0].bond: must be"),
    ("bond_f_cm", None, "rebar[0].bond_f_cm: missing required key"),
    ("bond_s1", -1.0, "rebar[0].bond_s1: must be > 0"),
    ("bond_s2", 0.5e-3, "rebar[0].bond_s2: must be >= bond_s1"),
    ("bond_tau_f", 1e9, "rebar[0].bond_tau_f: must be <= bond_tau_max"),
    ("bond_failure", "splitting", "rebar[0].bond_c_min: missing required key"),
    ("bond_c_min", 0.03, 'rebar[0].bond_c_min: needs bond_failure = "splitting"'),
    ("bond_confinement", "stirrups", 'rebar[0].bond_confinement: needs bond_failure = "splitting"'),
    ("link", "replace", 'rebar[0].bond: bond = "slip" needs link'),
    ("bond_tol", 0.9, "rebar[0].bond_tol: must be in"),
])
def test_bad_bond_keys_are_refused(key, value, match):
    doc = slip_tie()
    if value is None:
        del doc["rebar"][0][key]
    else:
        doc["rebar"][0][key] = value
    with pytest.raises(TdemError, match=match.replace("[", r"\[").replace("]", r"\]")):
        scene(doc)


def test_bond_keys_need_bond_slip(tmp_path):
    """A bond_ key on a rigid bar: exit 2, one line naming it (the command line, no traceback)."""
    import subprocess
    import sys
    from helpers import write_scene
    doc = slip_tie()
    del doc["rebar"][0]["bond"]
    path = write_scene(tmp_path, doc)
    p = subprocess.run([sys.executable, "-c", "import sys; from tdem.cli import main; sys.exit(main())",
                        "run", str(path), "-o", str(tmp_path / "o")], capture_output=True, text=True)
    lines = [x for x in p.stderr.splitlines() if x.strip()]
    assert p.returncode == 2 and len(lines) == 1 and "Traceback" not in p.stderr
    assert lines[0].startswith("error: ") and 'rebar[0].bond_f_cm: needs bond = "slip"' in lines[0]


def test_crack_measures_leave_the_steel_nodes_out(slip_run):
    """The tie's crack measures (tdem.metrics.axial_cracks) and the intact share of
    tdem.studies.bond_tie give the same on the lattice with its steel nodes as on the lattice
    without them (the nodes come last: the same particles, the same displacements); no bond link
    is ever broken, and cracks.csv holds only concrete facets."""
    from dataclasses import replace
    from tdem import metrics
    from tdem.io import read_npz
    from tdem.studies.bond_tie import intact_share
    out = slip_run[0]
    lat = prepare(scene(slip_tie())).lattice
    snaps = sorted((out / "snapshots").glob("snapshot_*.npz"))
    s = read_npz(snaps[-1])
    u = float(s["load_factor"]) * s["u1"]
    n0 = int(np.flatnonzero(steel_nodes(lat))[0])
    assert not np.any(steel_nodes(lat)[:n0]) and np.all(steel_nodes(lat)[n0:])
    bare = replace(lat, points=lat.points[:n0], cell_index=lat.cell_index[:n0],
                   particle_bar=lat.particle_bar[:n0], particle_volume=lat.particle_volume[:n0])
    a, b = (metrics.axial_cracks(x, v, 1e-4, merge_gaps=2) for x, v in ((lat, u), (bare, u[:n0])))
    assert len(a[0]) > 0
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    broken = np.flatnonzero(s["beam_state"] == 1)
    assert len(broken) and not np.any(lat.beam_kind[broken] == KIND_BOND)


def test_a_fragment_holding_steel_nodes_is_pinned():
    """Cutting out a block that holds a short slipping bar (its particles, steel nodes, steel
    and bond links): the block is a load-free fragment, pinned, its links set aside, and the next
    solve is in equilibrium."""
    from tdem.model import BeamState
    from tdem.prediction import Predictor
    doc = slip_tie(cells=(10, 4))
    doc["rebar"].append({"points": [[0.2, 0.105], [0.3, 0.105]], "diameter": PHI, "link": "composite",
                         "bond": "slip", "bond_f_cm": F_CM})
    p = prepare(scene(doc))
    lat = p.lattice
    block = np.flatnonzero((lat.points[:, 0] > 0.15) & (lat.points[:, 0] < 0.35) & (lat.points[:, 1] > 0.09))
    inside = np.zeros(lat.particle_count, bool)
    inside[block] = True
    assert np.any(steel_nodes(lat)[block])
    pred = Predictor(p.model, p.dofmap)
    cut = np.flatnonzero(inside[lat.beam_nodes[:, 0]] != inside[lat.beam_nodes[:, 1]])
    assert not np.any(lat.beam_kind[cut] == KIND_BOND)
    for e in cut:
        assert not pred.remove(int(e))
    assert len(pred.state.pins) >= 1 and np.all(pred.state.pinned[block])
    links = np.flatnonzero((lat.beam_kind == KIND_BOND) & inside[lat.beam_nodes[:, 0]])
    assert len(links) and np.all(pred.state.beam_state[links] == BeamState.FRAGMENT)
    u, ev = pred.solve_drift()
    assert pred.state.max_residual < 1e-9
    assert np.abs(u[block]).max() < 1e-9 * np.abs(u).max()


def test_bond_slip_under_the_facet_law_keeps_every_traction_finite():
    """A bar's own nodes have no volume: under failure = "traction" their concrete stress is
    zero (not 0 / 0), so every facet traction stays finite while bond and facet events mix."""
    from tdem.prediction import Predictor
    doc = slip_tie()
    doc["concrete"] = {**doc["concrete"], "failure": "traction"}
    p = prepare(scene(doc))
    pred = Predictor(p.model, p.dofmap)
    tr = pred.law("traction")
    kinds = set()
    with np.errstate(all="raise"):
        for _ in range(40):
            kinds.add(pred.step().kind)
            assert np.isfinite(tr.sigma_n).all() and np.isfinite(tr.tau).all()
    assert "traction" in kinds


def test_embedded_bars_move_no_nucleus():
    """link = "embedded": the concrete particles are the plain lattice's, to the bit; a steel node
    per stretch of the bar in a cell, on the bar, in its host's cell (its nearest nucleus) for
    every stretch kept; the links' lengths add up to the bar; the steel beams join the nodes."""
    from scipy.spatial import cKDTree
    doc = slip_tie(cells=(12, 4), link="embedded", y=0.047)
    lat = prepare(scene(doc)).lattice
    plain = dict(doc)
    plain.pop("rebar")
    bare = prepare(scene(plain)).lattice
    n0 = bare.particle_count
    np.testing.assert_array_equal(lat.points[:n0], bare.points)
    node = steel_nodes(lat)
    assert not np.any(node[:n0]) and np.all(node[n0:])
    links = np.flatnonzero(lat.beam_kind == KIND_BOND)
    host, ids = lat.beam_nodes[links].T
    np.testing.assert_allclose(lat.points[ids, 1], 0.047, atol=1e-15)
    assert lat.beam_length[links].sum() == pytest.approx(0.5, rel=1e-12)
    assert np.all(lat.beam_length[links] >= 0.25 * 0.5 / 12 * (1 - 1e-12))
    _, near = cKDTree(bare.points).query(lat.points[ids])
    assert np.mean(near == host) >= 0.9 and len(np.unique(host)) == len(host)
    steel = lat.beam_kind == KIND_STEEL
    assert np.all(node[lat.beam_nodes[steel]]) and steel.sum() == len(links) - 1


@pytest.mark.parametrize("dim", [2, 3])
def test_bond_links_on_their_arms_strain_under_no_rigid_motion(dim):
    """An embedded bar's links (rigid bond, and slip at random stages): K of the links alone
    times every rigid motion is zero (1e-12 of K's scale), and tdem.forces' K u equals the
    assembled K u for a random u (1e-12)."""
    from dataclasses import replace
    from tdem import forces
    from tdem.assembly import assemble, rigid_modes
    if dim == 2:
        doc = slip_tie(cells=(10, 3), link="embedded", y=0.047)
    else:
        doc = {"name": "bar3", "dim": 3, "seed": 2, "geometry": {"box": [0.4, 0.12, 0.12]},
               "lattice": {"cells": [6, 2, 2]}, "concrete": dict(CONCRETE),
               "rebar": [{"points": [[0.0, 0.05, 0.07], [0.4, 0.07, 0.05]], "diameter": PHI,
                          "link": "embedded", "bond": "slip", "bond_f_cm": F_CM}],
               "support": [{"region": "x_min", "fix": ["ux", "uy", "uz", "rx", "ry", "rz"]}],
               "load": [{"region": "x_max", "displacement": {"ux": 1e-4}}]}
    p = prepare(scene(doc))
    m, lat = p.model, p.lattice
    rng = np.random.default_rng(3)
    stage = rng.integers(0, 6, m.bond.count)
    m = replace(m, bond=m.bond.at(stage))
    only = lat.beam_kind == KIND_BOND
    k = assemble(m, only)
    modes = rigid_modes(lat.points, dim, center=lat.points.mean(axis=0) + 0.3)
    assert np.abs(k @ modes).max() <= 1e-12 * abs(k).max() * np.abs(modes).max()
    u = rng.standard_normal((lat.particle_count, 3 if dim == 2 else 6)) * 1e-4
    sec = forces.sections(m, np.zeros(lat.beam_count, dtype=np.int32), bond_stage=stage)
    want = (assemble(m) @ u.ravel()).reshape(u.shape)
    got = forces.nodal_forces(lat, sec, u)
    np.testing.assert_allclose(got, want, atol=1e-12 * np.abs(want).max())


def test_an_embedded_bar_adds_its_steel_to_the_plain_lattice():
    """Rigid bond, link = "embedded": the tie's first stiffness is the plain plate's plus the
    steel's E_s A_s / L, from above within 3 % (the bar moves no nucleus, so the concrete is the
    plain lattice's; measured +2.2 % at 20 x 5 cells and +1.3 % at 40 x 10: the stiff links hold
    the lattice's non-affine relaxation along the bar, a share that falls with the cell size)."""
    from tdem.prediction import Predictor
    doc = slip_tie(cells=(20, 5), link="embedded", y=0.047)
    del doc["rebar"][0]["bond"], doc["rebar"][0]["bond_f_cm"]
    plain = {k: v for k, v in doc.items() if k != "rebar"}

    def k0(d):
        p = prepare(scene(d))
        ev = Predictor(p.model, p.dofmap).step()
        return ev.force / ev.displacement
    steel = 200e9 * np.pi * PHI ** 2 / 4 / 0.5
    assert 1.0 <= k0(doc) / (k0(plain) + steel) <= 1.03


def test_an_embedded_bar_takes_no_interface_threshold():
    doc = slip_tie(link="embedded")
    doc["rebar"][0]["theta_cr_interface"] = 0.01
    with pytest.raises(TdemError, match=r"rebar\[0\]\.theta_cr_interface: an embedded bar"):
        scene(doc)


def test_the_embedded_tie_is_the_fine_tie_with_embedded_bars():
    """scenes/mivelaz_tie_embedded.toml is scenes/mivelaz_tie_fine.toml with every bar embedded
    (what tools/validate/tie.py --variants embedded-rigid runs and documents)."""
    from pathlib import Path
    root = Path(__file__).resolve().parents[1] / "scenes"

    def body(name):
        text = (root / name).read_text()
        return text[text.index("\nname = "):].split("\n", 2)[2]
    fine = body("mivelaz_tie_fine.toml")
    assert fine.count('link = "composite"\n') == 24
    assert body("mivelaz_tie_embedded.toml") == fine.replace('link = "composite"\n', 'link = "embedded"\n')


def test_a_closed_embedded_stirrup_is_a_loop_of_steel_nodes():
    """A closed bar (a stirrup around a 3D box's section), embedded: its links' lengths add up to
    its perimeter, its steel beams close the loop (as many as its nodes), every node lies on the
    bar, and the lattice carries load (the first event is a break)."""
    from tdem.prediction import Predictor
    loop = [[0.15, 0.03, 0.03], [0.15, 0.17, 0.03], [0.15, 0.17, 0.17], [0.15, 0.03, 0.17], [0.15, 0.03, 0.03]]
    doc = {"name": "stirrup", "dim": 3, "seed": 4, "geometry": {"box": [0.3, 0.2, 0.2]},
           "lattice": {"cells": [6, 4, 4]}, "concrete": dict(CONCRETE),
           "rebar": [{"points": loop, "diameter": 0.008, "link": "embedded"}],
           "support": [{"region": "x_min", "fix": ["ux", "uy", "uz", "rx", "ry", "rz"]}],
           "load": [{"region": "x_max", "displacement": {"ux": 1e-4}}]}
    p = prepare(scene(doc))
    lat = p.lattice
    links = np.flatnonzero(lat.beam_kind == KIND_BOND)
    steel = np.flatnonzero(lat.beam_kind == KIND_STEEL)
    assert lat.beam_length[links].sum() == pytest.approx(4 * 0.14, rel=1e-12)
    assert len(steel) == len(links) >= 4
    nodes = lat.points[lat.beam_nodes[links, 1]]
    on_edge = np.isclose(nodes[:, 1], 0.03) | np.isclose(nodes[:, 1], 0.17) | \
        np.isclose(nodes[:, 2], 0.03) | np.isclose(nodes[:, 2], 0.17)
    assert np.all(np.isclose(nodes[:, 0], 0.15)) and np.all(on_edge)
    assert Predictor(p.model, p.dofmap).step().kind == "strain"
