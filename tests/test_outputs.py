"""What a run reports, checked against closed forms and independent code paths:
the force column, the crack table, the VTU files read back with meshio, the default scene,
`tdem calibrate` and `tdem run` of a homogenize scene, and every shipped scene for a few events.

The regular lattice (randomness 0) is the hand-worked reference used here: its nuclei sit at the
cell centres, its facets are the cell faces, so a stretch along x loads only the x-beams, each of
section h_y t (2D) or h_y h_z (3D) and length h_x, in rows of n_x - 1 beams in series. Its force
under an imposed end displacement u is exactly F = n_y E_b h_y t / ((n_x - 1) h_x) u, and its
homogenized E is E_b (nu = 0).
"""
from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import meshio
import numpy as np
import pytest

from helpers import assert_same_run, bar3d, plate, punch_beam, scene, write_scene
from tdem.assembly import assemble
from tdem.cracks import crack_table
from tdem.io import load_lattice, read_curve, read_npz
from tdem.run import prepare, run_scene
from tdem.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
TDEM = [sys.executable, "-m", "tdem.cli"]
ENV = dict(os.environ, CI="1")


def regular(data: dict) -> dict:
    data["lattice"]["randomness"] = 0.0
    return data


def json_line(stdout: str) -> dict:
    """The JSON line the command prints (`tdem run` prints the output folder after it)."""
    return json.loads(next(line for line in stdout.splitlines() if line.startswith("{")))


# ------------------------------------------------------------------ the force column
def test_force_of_a_regular_plate_is_the_closed_form(tmp_path):
    """Plate 0.2 x 0.1 m, t = 0.1 m, 16 x 8 regular cells, E_b = 40 GPa: n_y = 8 rows of
    n_x - 1 = 15 beams of E_b h_y t / h_x = 40e9 x 0.0125 x 0.1 / 0.0125 = 4e9 N/m each:
    k = 8 x 4e9 / 15 = 2.1333e9 N/m. F / u at the first event equals it to 1e-9."""
    run_scene(scene(regular(plate((16, 8), max_events=1))), tmp_path / "o")
    c = read_curve(tmp_path / "o" / "curve.csv")
    assert c[0, 3] / c[0, 2] == pytest.approx(8 * 4e9 / 15, rel=1e-9)


def test_force_is_the_reaction_of_the_host_assembled_matrix(tmp_path):
    """A random plate: the force of every recorded event equals the sum of the x reactions
    (K u, K assembled by scipy from the element matrices, not the Taichi kernels) over the
    loaded particles, u = lambda u1 from the snapshot (1e-9)."""
    data = plate((16, 8), max_events=4)
    data["output"]["every"] = 1
    run_scene(scene(data), tmp_path / "o")
    p = prepare(scene(data))
    k = assemble(p.model, np.ones(p.lattice.beam_count, bool))
    c = read_curve(tmp_path / "o" / "curve.csv")
    snap = read_npz(tmp_path / "o" / "snapshots" / "snapshot_0000001.npz")
    assert np.all(snap["beam_state"] == 0)
    u = float(snap["load_factor"]) * snap["u1"]
    reaction = (k @ u.ravel()).reshape(-1, 3)
    loaded = p.dofmap.load_particles
    assert c[0, 3] == pytest.approx(reaction[loaded, 0].sum(), rel=1e-9)
    assert c[0, 2] == pytest.approx(float(snap["load_factor"]) * 1e-5, rel=1e-12)


# ------------------------------------------------------------------ the crack table
@pytest.mark.parametrize("dim", [2, 3])
def test_crack_table_of_a_hand_made_crack(dim):
    """A regular lattice cut by the plane x = L/2: particles beyond it moved by the jump
    (w, s) (w = 1e-4 m normal, s = 3e-5 m sliding), all of them by a rigid shift c on top.
    The crack crossing it has n_y (n_y n_z) facets of total area H t (H B), every opening is w
    (the normal part of the jump; a rigid shift opens nothing), its centroid is (L/2, H/2, B/2)
    and its normal +x. The same jump reversed closes the crack: openings 0."""
    data = regular(plate((16, 8)) if dim == 2 else bar3d((8, 4, 4)))
    lat = prepare(scene(data)).lattice
    nd = 3 if dim == 2 else 6
    size = np.array(data["geometry"]["box"])
    x = lat.points[:, 0]
    far = x > size[0] / 2
    cross = np.flatnonzero(far[lat.beam_nodes[:, 0]] != far[lat.beam_nodes[:, 1]])
    w, s = 1e-4, 3e-5
    u = np.zeros((lat.particle_count, nd))
    u[:, :dim] = 7e-3 * np.arange(1, dim + 1)                   # the rigid shift c
    u[far, 0] += w
    u[far, 1] += s
    broken_event = np.zeros(lat.beam_count, dtype=np.int64)
    broken_event[cross] = np.arange(3, 3 + len(cross))
    rows, ids, opening = crack_table(lat, u, cross, broken_event, 40)
    area = size[1] * (data["geometry"]["thickness"] if dim == 2 else size[2])
    facets = 8 if dim == 2 else 16
    centre = np.zeros(3)
    centre[:dim] = size / 2
    np.testing.assert_allclose(opening, w, rtol=1e-9)
    assert rows.shape == (1, 12) and np.all(ids == 3)
    assert rows[0, :3].tolist() == [40, 3, facets]
    np.testing.assert_allclose(rows[0, 3], area, rtol=1e-12)
    np.testing.assert_allclose(rows[0, 4:6], [w, w], rtol=1e-9)
    np.testing.assert_allclose(rows[0, 6:9], centre, atol=1e-12)
    np.testing.assert_allclose(rows[0, 9:12], [1.0, 0.0, 0.0], atol=1e-12)
    u[far, 0] -= 2 * w
    _, _, closed = crack_table(lat, u, cross, broken_event, 40)
    np.testing.assert_array_equal(closed, 0.0)


# ------------------------------------------------------------------ the default scene and VTU
@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """`tdem` with no argument, in an empty folder: the shipped default scene, whole."""
    cwd = tmp_path_factory.mktemp("default")
    r = subprocess.run(TDEM, cwd=cwd, env=ENV, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return cwd / "out" / "default", r.stdout


def test_default_scene_runs_whole(default_run):
    """The default beam runs to its own stop, writes every output, and reports on stdout what
    summary.json holds; peak_force is the curve's maximum; the renders exist."""
    out, stdout = default_run
    summary = json.loads((out / "summary.json").read_text())
    printed = json_line(stdout)
    assert printed == {k: summary[k] for k in printed}
    assert summary["scene"] == "default" and summary["stop_reason"] == "force_drop"
    c = read_curve(out / "curve.csv")
    assert len(c) == summary["events"] > 100
    assert summary["peak_force"] == c[:, 3].max() > 0
    assert summary["steel_beams"] > 0 and np.all(np.isfinite(c))
    assert list((out / "renders").glob("*.png"))


def test_default_scene_can_be_run_again(default_run, tdem_cli):
    """`tdem` a second time in the same folder (the README's first command, repeated): exit 0,
    the finished run reported again and every file left as it was (the first `tdem` is the
    executable, this one runs in this process)."""
    out, stdout = default_run
    before = {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    rc, again, stderr = tdem_cli([], out.parent.parent)
    assert rc == 0, stderr
    assert json_line(again) == json_line(stdout)
    assert {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()} == before


def test_vtu_files_read_back(default_run):
    """Every VTU of the default run, read with meshio: particle positions, displacement and
    rotation equal lambda u1 of the snapshot of the same event (1e-12); the line cells are the
    beams with their kind and broken flag; the crack file holds one cell per beam broken before
    that event, with its opening <(u_j - u_i) . n>+ computed here with numpy."""
    out, _ = default_run
    lat = load_lattice(out)
    pvd = (out / "tdem.pvd").read_text()
    snaps = sorted((out / "snapshots").glob("snapshot_*.npz"))
    assert len(snaps) >= 2
    for snap in snaps:
        tag = snap.stem.rsplit("_", 1)[1]
        assert f"vtu/particles_{tag}.vtu" in pvd and f"vtu/cracks_{tag}.vtu" in pvd
        s = read_npz(snap)
        u = float(s["load_factor"]) * s["u1"]
        m = meshio.read(out / "vtu" / f"particles_{tag}.vtu")
        np.testing.assert_array_equal(m.points[:, :2], lat.points)
        np.testing.assert_allclose(m.point_data["displacement"][:, :2], u[:, :2], rtol=1e-12, atol=0)
        np.testing.assert_allclose(m.point_data["rotation"][:, 2], u[:, 2], rtol=1e-12, atol=0)
        lines = m.cells_dict["line"]
        np.testing.assert_array_equal(lines, lat.beam_nodes)
        line_block = [b.type for b in m.cells].index("line")
        np.testing.assert_array_equal(m.cell_data["kind"][line_block], lat.beam_kind)
        np.testing.assert_array_equal(m.cell_data["broken"][line_block], s["beam_state"] == 1)
        broken = np.flatnonzero((s["broken_event"] > 0) & (s["broken_event"] < int(s["event"])))
        cr = meshio.read(out / "vtu" / f"cracks_{tag}.vtu")
        i, j = lat.beam_nodes[broken].T
        want = np.maximum(np.sum((u[j, :2] - u[i, :2]) * lat.beam_normal[broken], axis=1), 0)
        got = np.concatenate(cr.cell_data["opening"]) if broken.size else np.zeros(0)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-18)


def test_resume_after_a_fragment_pin_is_byte_identical(tmp_path):
    """The punch beam (tests/helpers.punch_beam) detaches (and pins) a fragment before event
    200 (at event 149 on the machine this was written on; where near-ties go the other way, at
    another): stopped at the first snapshot after the pin and resumed, it equals the run never
    stopped, to the byte, through 200: curve, cracks, and every array of its snapshots (the
    pinned particles among them) and of its checkpoint."""
    doc = punch_beam()
    doc["analysis"]["max_events"] = 200
    doc["output"] = {"every": 40, "vtu": False, "render": False}
    sc = scene(doc, "default.toml")
    full = run_scene(sc, tmp_path / "full")
    assert full["events"] == 200 and full["fragments"] >= 1
    snaps = tmp_path / "full" / "snapshots"
    pinned = [k for k in (40, 80, 120, 160) if read_npz(snaps / f"snapshot_{k:07d}.npz")["pinned"].any()]
    stop = pinned[0] if pinned else 199          # a pin between 160 and 199: stop at 199
    part = run_scene(sc, tmp_path / "part", max_events=stop)
    assert part["fragments"] >= 1 and part["events"] == stop
    run_scene(sc, tmp_path / "part", resume=True)
    for name in ("curve.csv", "cracks.csv"):
        assert (tmp_path / "full" / name).read_bytes() == (tmp_path / "part" / name).read_bytes()
    assert read_npz(snaps / "snapshot_0000200.npz")["pinned"].any()
    assert_same_run(tmp_path / "full", tmp_path / "part")    # every snapshot and checkpoint array


# ------------------------------------------------------------------ calibrate, homogenize scenes
def homogenize_scene(tmp_path: Path, concrete: dict, cells, randomness: float, seed: int) -> Path:
    data = {"name": "hom", "dim": 2, "seed": seed, "geometry": {"box": [1.0, 1.0], "thickness": 1.0},
            "lattice": {"cells": list(cells), "randomness": randomness}, "concrete": concrete,
            "analysis": {"kind": "homogenize"}}
    return write_scene(tmp_path, data, f"hom_{seed}_{randomness}.toml")


def tdem_json(tdem_cli, args: list[str], cwd: Path) -> dict:
    """The JSON line of `tdem ARGS`, run in this process (conftest's tdem_cli), exit 0."""
    rc, stdout, stderr = tdem_cli(args, cwd)
    assert rc == 0, stderr
    return json_line(stdout)


def test_tdem_run_of_a_homogenize_scene_is_the_closed_form(tmp_path, tdem_cli):
    """`tdem run` of a regular 12 x 12 lattice in homogenize mode: E_x = E_y = E_b = 40 GPa and
    nu = 0 (the x-beams carry the stretch alone), to 1e-9, in stdout and summary.json."""
    path = homogenize_scene(tmp_path, {"E_b": 40e9, "alpha": 0.85, "eps_cr": 1e-4, "theta_cr": 1e-3},
                            (12, 12), 0.0, 1)
    printed = tdem_json(tdem_cli, ["run", str(path), "-o", str(tmp_path / "o")], tmp_path)
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert printed["E_x"] == summary["E_x"] == pytest.approx(40e9, rel=1e-9)
    assert summary["E_y"] == pytest.approx(40e9, rel=1e-9)
    assert abs(summary["nu_x"]) < 1e-9 and summary["stop_reason"] == "homogenized"


def test_homogenize_run_writes_the_contract_fields_and_empty_tables(tmp_path, tdem_cli):
    """A homogenize run has no event: summary.json still holds every field docs/user-guide.md lists
    (the event ones as for a run without events, the solves' residual), and curve.csv and
    cracks.csv hold their headers only."""
    path = homogenize_scene(tmp_path, {"E_b": 40e9, "alpha": 0.85, "eps_cr": 1e-4, "theta_cr": 1e-3},
                            (10, 10), 1.0, 3)
    tdem_json(tdem_cli, ["run", str(path), "-o", str(tmp_path / "o")], tmp_path)
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    for key in ("scene", "dim", "particles", "beams", "dofs", "events", "stop_reason", "peak_force",
                "displacement_at_peak", "max_residual", "refactorizations", "wall_seconds",
                "seconds_per_event", "E_x", "E_y", "nu_x", "nu_y"):
        assert key in s, key
    assert s["events"] == 0 and s["peak_force"] == 0.0 and s["refactorizations"] == 0
    assert 0 <= s["max_residual"] < 1e-10
    assert (tmp_path / "o" / "curve.csv").read_text() == "event,load_factor,displacement,force,beam\n"
    assert (tmp_path / "o" / "cracks.csv").read_text().startswith("event,crack,facets,area,")
    assert len((tmp_path / "o" / "cracks.csv").read_text().splitlines()) == 1


def test_homogenize_run_writes_its_state_as_event_0(tmp_path, tdem_cli):
    """A homogenize run writes what docs/user-guide.md lists for `tdem run`: lattice.npz, the
    snapshot of event 0 (the tension test along x, every beam intact), its particles' VTU in
    tdem.pvd, the crack pictures (no curve.png: there is no curve), and `tdem render` reads it. On
    the regular 12 x 12 grid (nu = 0) the x test is u_x = STRAIN (x - x_first) / (x_last - x_first),
    u_y = 0, and the y test (displacement_y) the same along y, to 1e-12; the x beams' P is (eps /
    eps_cr)^2 with eps = 1e-4 / (11 / 12): 1.190, the y beams' below 1e-12 (round-off). Without vtu
    and render: no VTU, no pictures."""
    import tomllib
    from tdem.homogenize import STRAIN
    path = homogenize_scene(tmp_path, {"E_b": 40e9, "alpha": 0.85, "eps_cr": 1e-4, "theta_cr": 1e-3},
                            (12, 12), 0.0, 1)
    out = tmp_path / "o"
    tdem_json(tdem_cli, ["run", str(path), "-o", str(out)], tmp_path)
    snap = read_npz(out / "snapshots" / "snapshot_0000000.npz")
    assert int(snap["event"]) == 0 and not snap["beam_state"].any() and (snap["broken_event"] == -1).all()
    pvd = (out / "tdem.pvd").read_text()
    assert 'file="vtu/particles_0000000.vtu"' in pvd and "cracks" not in pvd
    assert sorted(f.name for f in (out / "vtu").iterdir()) == ["particles_0000000.vtu"]
    m = meshio.read(out / "vtu" / "particles_0000000.vtu")
    x = m.points[:, :2]
    for name, axis in (("displacement", 0), ("displacement_y", 1)):
        lo, hi = x[:, axis].min(), x[:, axis].max()
        expect = np.zeros_like(x)
        expect[:, axis] = STRAIN * (x[:, axis] - lo) / (hi - lo)
        assert np.abs(m.point_data[name][:, :2] - expect).max() < 1e-12 * STRAIN
    beams = m.cells_dict["line"]
    along_x = np.abs(x[beams[:, 1], 1] - x[beams[:, 0], 1]) < 1e-12
    p = m.cell_data_dict["P"]["line"]
    assert p[along_x] == pytest.approx((1e-4 * 12 / 11 / 1e-4) ** 2, rel=1e-9)
    assert np.abs(p[~along_x]).max() < 1e-12
    assert sorted(f.name for f in (out / "renders").iterdir()) == ["cracks_0.png", "cracks_final.png"]
    r = subprocess.run(TDEM + ["render", str(out), "-o", str(tmp_path / "h.png")], cwd=tmp_path, env=ENV,
                       capture_output=True, text=True)
    assert r.returncode == 0 and (tmp_path / "h.png").stat().st_size > 1000, r.stderr
    assert "Warning" not in r.stderr
    rc, _, stderr = tdem_cli(["render", str(out), "--event", "0", "-o", str(tmp_path / "h0.png")], tmp_path)
    assert rc == 0 and (tmp_path / "h0.png").read_bytes() == (tmp_path / "h.png").read_bytes(), stderr
    doc = tomllib.loads(path.read_text()) | {"output": {"vtu": False, "render": False}}
    quiet = write_scene(tmp_path, doc, "quiet.toml")
    tdem_json(tdem_cli, ["run", str(quiet), "-o", str(tmp_path / "q")], tmp_path)
    assert not (tmp_path / "q" / "vtu").exists() and not (tmp_path / "q" / "renders").exists()
    assert not (tmp_path / "q" / "tdem.pvd").exists() and (tmp_path / "q" / "lattice.npz").is_file()


def test_every_file_in_the_pvd_reads_back_and_crack_means_stay_below_their_max(tmp_path):
    """The punched beam (tests/helpers.punch_beam) with a snapshot every event, 40 events: the
    first snapshot has no broken facet, so it has no cracks VTU (meshio cannot read one without
    cells) and tdem.pvd lists its particles alone; every file tdem.pvd lists reads back with
    meshio; in cracks.csv no crack's mean opening exceeds its largest (the area-weighted mean of
    one facet rounded above it on 15 of these 458 rows before)."""
    data = punch_beam() | {"output": {"every": 1, "vtu": True, "render": False}}
    data["analysis"] = {"max_events": 40}
    run_scene(scene(data), tmp_path / "o")
    out = tmp_path / "o"
    assert not (out / "vtu" / "cracks_0000001.vtu").exists() and (out / "vtu" / "cracks_0000002.vtu").is_file()
    files = re.findall(r'file="([^"]+)"', (out / "tdem.pvd").read_text())
    assert "vtu/particles_0000001.vtu" in files and "vtu/cracks_0000001.vtu" not in files
    assert len(files) == 2 * 40 - 1
    for f in files:
        meshio.read(out / f)
    rows = np.loadtxt(out / "cracks.csv", delimiter=",", skiprows=1, ndmin=2)
    assert len(rows) > 100 and (rows[:, 4] <= rows[:, 5]).all()


def test_one_seed_has_no_sample_sd():
    """calibrate's mean and sd of one seed: sd is None (null in JSON), as in sweep.json."""
    from tdem.calibrate import _stats
    assert _stats([3.0]) == {"mean": 3.0, "sd": None}
    assert _stats([1.0, 3.0]) == {"mean": 2.0, "sd": pytest.approx(2 ** 0.5, rel=1e-15)}


def test_calibrate_prints_json_alone_with_the_seeds_scatter(tmp_path):
    """stdout of `tdem calibrate` (E and nu) is one JSON document, Taichi's banner kept off it;
    E and nu are the targets as the mean over seeds 1..N, with their sample sd."""
    r = subprocess.run(TDEM + ["calibrate", "--dim", "2", "--E", "30e9", "--nu", "0.2", "--cells", "8",
                               "--seeds", "2"], cwd=tmp_path, env=ENV, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    cal = json.loads(r.stdout)
    assert cal["seeds"] == 2 and cal["seed_numbers"] == [1, 2]
    assert cal["E"]["mean"] == pytest.approx(30e9, rel=1e-3)
    assert cal["nu"]["mean"] == pytest.approx(0.2, abs=1e-3)
    assert 0 < cal["E"]["sd"] < 0.1 * 30e9 and 0 < cal["nu"]["sd"] < 0.1


def test_tdem_calibrate_then_run_meets_the_target(tmp_path, tdem_cli):
    """`tdem calibrate` for E = 30 GPa, nu = 0.18 on 12 x 12 cells (seed 2), then `tdem run` of
    the same unit box as a homogenize scene with the E_b and alpha it printed: the axes' mean E
    and nu are the targets (1e-3)."""
    cal = tdem_json(tdem_cli, ["calibrate", "--dim", "2", "--E", "30e9", "--nu", "0.18", "--cells", "12",
                     "--seed", "2"], tmp_path)
    assert cal["E"]["mean"] == pytest.approx(30e9, rel=1e-3)
    assert cal["nu"]["mean"] == pytest.approx(0.18, abs=1e-3)
    concrete = {"E_b": cal["E_b"], "alpha": cal["alpha"], "eps_cr": 1e-4, "theta_cr": 1e-3}
    path = homogenize_scene(tmp_path, concrete, (12, 12), 1.0, 2)
    tdem_json(tdem_cli, ["run", str(path), "-o", str(tmp_path / "o")], tmp_path)
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert (s["E_x"] + s["E_y"]) / 2 == pytest.approx(30e9, rel=1e-3)
    assert (s["nu_x"] + s["nu_y"]) / 2 == pytest.approx(0.18, abs=1e-3)


# ------------------------------------------------------------------ every shipped scene
SHIPPED = sorted((ROOT / "scenes").glob("*.toml")) + [ROOT / "tdem" / "scenes" / "default.toml"]
# Large lattices run at half the cells along each axis (the physics is unchanged); the Pera beams
# keep their length resolution and their cells across the width, which their bearing boxes (one
# cell layer) and their stirrups' columns (clear of the bars' cells) need.
MAX_CELLS = 3000
REDUCED = {"pera_3pb": (150, 8, 3), "pera_beam": (162, 8, 3), "pera_beam_no_stirrups": (162, 8, 3),
           "pera_beam_member": (108, 8, 4)}


def small(sc):
    cells = sc.lattice.cells
    if math.prod(cells) > MAX_CELLS:
        cells = REDUCED.get(sc.name.replace("-", "_"), tuple(math.ceil(c / 2) for c in cells))
    return replace(sc, lattice=replace(sc.lattice, cells=cells),
                   output=replace(sc.output, vtu=False, render=False))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_shipped_scene_parses_and_runs(path, tmp_path):
    """Each shipped scene (large lattices at half the cells) runs 3 events: a finite curve with
    a positive force and load factor, the steel never breaking; homogenize scenes give E below E_b
    and above half of it, 0 < nu < 1/dim."""
    sc = small(load_scene(path))
    s = run_scene(sc, tmp_path / "o", max_events=3)
    if sc.analysis.kind == "homogenize":
        for axis in "xyz"[: sc.dim]:
            assert 0.5 * sc.concrete.E_b < s[f"E_{axis}"] < sc.concrete.E_b
            assert 0 < s[f"nu_{axis}"] < 1 / sc.dim
        return
    c = read_curve(tmp_path / "o" / "curve.csv")
    assert len(c) == s["events"] == 3 and np.all(np.isfinite(c))
    assert np.all(c[:, 1] > 0) and np.all(c[:, 3] > 0)
    lat = load_lattice(tmp_path / "o")
    assert not np.any(lat.beam_kind[c[:, 4].astype(int)] == 1)
