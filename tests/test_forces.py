"""Beam forces and reactions (tdem.forces) against closed forms: a bar in tension (N = EA u / l),
a cantilever under a tip load (V = P, M = P l at the clamp, 0 at the tip), the element matrices;
and in a run: reactions that balance, equal the curve's force and the forces carried across a
section, in reactions.csv and the particles VTU."""
from __future__ import annotations

import numpy as np
import pytest

from tdem import forces, io
from tdem.beams import element_matrices
from tdem.run import run_scene
from tdem.scene import load_scene

EA, EI, GJ, L = 2.0e8, 3.0e4, 2.5e4, 0.25


def one_beam(dim: int, axis: np.ndarray, u_tip: np.ndarray):
    """A beam of length L from the origin along ``axis``, end j displaced by ``u_tip`` (nd,)."""
    nd = 3 if dim == 2 else 6
    u = np.zeros((2, nd))
    u[1] = u_tip
    return (dim, axis[None, :], np.array([L]), np.array([EA]), np.array([EI]), np.array([GJ]),
            u, np.array([[0, 1]]))


class FakeLattice:
    """The fields of a Lattice that tdem.forces reads, for one beam."""

    def __init__(self, dim, axis):
        self.dim, self.beam_count, self.particle_count = dim, 1, 2
        self.beam_normal, self.beam_length = axis[None, :], np.array([L])
        self.beam_nodes = np.array([[0, 1]])
        self.beam_kind, self.beam_bar = np.array([1], np.int8), np.array([0])


def sections_of(ea=EA) -> forces.Sections:
    return forces.Sections(np.array([ea]), np.array([EI]), np.array([GJ]), np.zeros(1))


@pytest.mark.parametrize("dim", [2, 3])
def test_bar_in_tension_carries_ea_u_over_l(dim):
    """A bar stretched by u along its axis: N = EA u / l, no shear, no moment; steel stress
    N / A_s; the end particles' forces are -N n and +N n."""
    axis = np.array([0.6, 0.8, 0.0][:dim])
    nd = 3 if dim == 2 else 6
    tip = np.zeros(nd)
    tip[:dim] = 1e-4 * axis
    lat = FakeLattice(dim, axis)
    f = forces.beam_forces(lat, sections_of(), one_beam(dim, axis, tip)[6])
    assert f["N"][0] == pytest.approx(EA * 1e-4 / L, rel=1e-12)
    assert abs(f["V"][0]) < 1e-6 and f["M"][0] < 1e-9
    area = np.pi * 0.012 ** 2 / 4
    assert forces.steel_stress(lat, f["N"], np.array([area]))[0] == pytest.approx(f["N"][0] / area)
    nodal = forces.nodal_forces(lat, sections_of(), one_beam(dim, axis, tip)[6])
    np.testing.assert_allclose(nodal[1, :dim], f["N"][0] * axis, rtol=1e-12)
    np.testing.assert_allclose(nodal[0, :dim], -f["N"][0] * axis, rtol=1e-12)


@pytest.mark.parametrize("dim", [2, 3])
def test_cantilever_under_a_tip_load(dim):
    """Clamped at i, tip load P across the axis: the tip moves P l^3 / 3EI and turns
    P l^2 / 2EI; then V = P, the moment is P l at the clamp and 0 at the tip, no axial force."""
    p = 1500.0
    axis = np.array([1.0, 0.0, 0.0][:dim])
    nd = 3 if dim == 2 else 6
    tip = np.zeros(nd)
    tip[1] = p * L ** 3 / (3 * EI)
    tip[2 if dim == 2 else 5] = p * L ** 2 / (2 * EI)        # rotation about z
    lat = FakeLattice(dim, axis)
    u = one_beam(dim, axis, tip)[6]
    f = forces.beam_forces(lat, sections_of(), u)
    assert abs(f["N"][0]) < 1e-9
    assert abs(f["V"][0]) == pytest.approx(p, rel=1e-10)
    assert abs(f["M_i"][0]) == pytest.approx(p * L, rel=1e-10)
    assert abs(f["M_j"][0]) < 1e-9 * p * L
    assert f["M"][0] == pytest.approx(p * L, rel=1e-10)
    nodal = forces.nodal_forces(lat, sections_of(), u)
    assert nodal[1, 1] == pytest.approx(p, rel=1e-10)           # the tip load
    assert nodal[0, 1] == pytest.approx(-p, rel=1e-10)          # the clamp's reaction
    assert abs(nodal[0, 2 if dim == 2 else 5]) == pytest.approx(p * L, rel=1e-10)
    if dim == 2:          # M = EI v'' in the beam's (n, t) frame: P l at the clamp, bent towards t
        assert f["V"][0] == pytest.approx(p) and f["M_i"][0] == pytest.approx(p * L)
    else:
        assert abs(f["T"][0]) < 1e-9


@pytest.mark.parametrize("dim", [2, 3])
def test_end_forces_are_the_element_matrices_times_u(dim):
    rng = np.random.default_rng(3)
    b, nd = 9, 3 if dim == 2 else 6
    n = rng.normal(size=(b, dim))
    n /= np.linalg.norm(n, axis=1)[:, None]
    length, ea, ei, gj = rng.uniform(0.5, 2.0, (4, b))
    u = rng.normal(size=(2 * b, nd))
    nodes = np.arange(2 * b).reshape(b, 2)
    ke = element_matrices(dim, n, length, ea, ei, gj if dim == 3 else 0 * gj)
    want = np.einsum("bij,bj->bi", ke, u[nodes].reshape(b, 2 * nd))
    f_i, m_i, f_j, m_j = forces.end_forces(dim, n, length, ea, ei, gj if dim == 3 else 0 * gj, u, nodes)
    got = np.concatenate([f_i, m_i.reshape(b, -1), f_j, m_j.reshape(b, -1)], axis=1)
    np.testing.assert_allclose(got, want, atol=1e-12 * np.abs(want).max())


def test_torsion_of_a_twisted_bar():
    """A 3D bar twisted by phi about its axis: T = GJ phi / l, no bending."""
    axis = np.array([0.0, 0.0, 1.0])
    tip = np.zeros(6)
    tip[5] = 2e-3
    f = forces.beam_forces(FakeLattice(3, axis), sections_of(), one_beam(3, axis, tip)[6])
    assert abs(f["T"][0]) == pytest.approx(GJ * 2e-3 / L, rel=1e-12)
    assert f["M"][0] < 1e-9 and abs(f["N"][0]) < 1e-9


TIE = """name = "forces-tie"
dim = 2
seed = 2

[geometry]
box = [0.3, 0.1]
thickness = 0.1

[lattice]
cells = [30, 10]

[concrete]
E_b = 40e9
alpha = 0.85
eps_cr = 1.2e-4
theta_cr = 8.0e-4

[[rebar]]
points = [[0.0, 0.05], [0.3, 0.05]]
diameter = 0.010
f_y = 500e6

[[support]]
region = "x_min"
fix = ["ux"]

[[support]]
region = { point = [0.0, 0.0] }
fix = ["uy"]

[[load]]
region = "x_max"
displacement = { ux = 1.0e-5 }

[analysis]
max_events = 40

[output]
every = 10
vtu = true
render = false
"""


@pytest.fixture(scope="module")
def tie(tmp_path_factory):
    folder = tmp_path_factory.mktemp("forces")
    (folder / "tie.toml").write_text(TIE)
    out = folder / "out"
    run_scene(load_scene(folder / "tie.toml"), out)
    return out


def test_reactions_balance_and_equal_the_curve(tie):
    """Per snapshot: the load region's Fx is the curve's force, the supports' reactions
    balance it (sum 0), and reactions.csv lists every support and load in scene order."""
    rows = forces.read_reactions(tie / "reactions.csv")
    curve = io.read_curve(tie / "curve.csv")
    events = sorted({r[0] for r in rows})
    assert events == [10, 20, 30, 40]
    for ev in events:
        mine = [r for r in rows if r[0] == ev]
        assert [r[2] for r in mine] == ["support[0]", "support[1]", "load[0]"]
        assert [r[3] for r in mine] == ["support", "support", "load"]
        force = curve[curve[:, 0] == ev, 3][0]
        assert mine[2][5] == pytest.approx(force, rel=1e-9)
        total = np.sum([r[5:8] for r in mine], axis=0)
        assert np.abs(total).max() < 1e-7 * force


def test_vtu_beam_forces_carry_the_load_across_a_section(tie):
    """The beam forces of the particles VTU, summed over the beams cut by the plane x = 0.15 m
    (F_j = N n + V t of each beam pointing to the right), equal the load's reaction; the steel
    stress is N / A_s on the bar and 0 elsewhere."""
    import meshio
    lat = io.load_lattice(tie)
    rows = forces.read_reactions(tie / "reactions.csv")
    for ev in (10, 40):
        mesh = meshio.read(tie / "vtu" / f"particles_{ev:07d}.vtu")
        cells = {k: v[1] for k, v in mesh.cell_data.items()}
        assert set(cells) >= {"N", "V", "M", "M_i", "M_j", "steel_stress", "kind", "broken", "P"}
        x = lat.points[lat.beam_nodes, 0]
        cut = (np.minimum(x[:, 0], x[:, 1]) < 0.15) & (np.maximum(x[:, 0], x[:, 1]) >= 0.15)
        n = lat.beam_normal
        t = np.column_stack([-n[:, 1], n[:, 0]])
        f_j = cells["N"][:, None] * n + cells["V"][:, None] * t
        sign = np.where(x[:, 1] > x[:, 0], 1.0, -1.0)      # F_i = -F_j when j is on the left
        carried = np.sum((sign[:, None] * f_j)[cut], axis=0)
        load = [r for r in rows if r[0] == ev and r[2] == "load[0]"][0]
        assert carried[0] == pytest.approx(load[5], rel=1e-8)
        assert abs(carried[1]) < 1e-6 * load[5]
        steel = lat.beam_kind == 1
        area = np.pi * 0.01 ** 2 / 4
        np.testing.assert_allclose(cells["steel_stress"][steel], cells["N"][steel] / area, rtol=1e-12)
        assert np.all(cells["steel_stress"][~steel] == 0)
        assert np.all(cells["N"][cells["broken"] == 1] == 0)
        react = mesh.point_data["reaction"]
        assert react[:, 0].sum() == pytest.approx(0.0, abs=1e-7 * load[5])


def test_scene_record_is_written(tie):
    from tdem.record import read_scene_record
    rec = read_scene_record(tie)
    assert rec["name"] == "forces-tie" and rec["lattice"]["cells"] == [30, 10]
    assert rec["concrete"]["E_b"] == 40e9 and rec["concrete_source"] is None
    assert rec["supports"][1]["region"]["point"] == [0.0, 0.0] and "path" not in rec
