"""Engineering measures and the Python API (docs/engineering.md): crack widths at the bar level
and the tension face on a manufactured crack, the engineering crack count and spacing, the
EC2 / MC2010 section values against hand calculations, the service point in summary.json
(also after a resume), the force-drop stop of reinforced members, progress lines, tdem.run and
tdem.load."""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import tdem
from helpers import plate, scene, write_scene
from tdem import cli, cracks, metrics, references
from tdem.cracks import MemberFrame, crack_stage, crack_widths, member_frame
from tdem.errors import TdemError
from tdem.results import read_table
from tdem.run import ENVELOPE_WINDOW, force_dropped, prepare, run_scene
from tdem.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "tdem" / "scenes" / "default.toml"
COLUMNS = cracks.WIDTH_COLUMNS


def regular_beam() -> dict:
    """A plain 1.0 x 0.1 m beam (0.1 m thick) on a regular 20 x 10 grid: facets between
    neighbours in a row are vertical, 10 mm long, at x = 0.05 k."""
    data = plate((20, 10), randomness=0.0)
    data["geometry"]["box"] = [1.0, 0.1]
    return data


@pytest.fixture(scope="module")
def grid():
    return prepare(scene(regular_beam())).lattice


def cut(lat, column: int, rows) -> np.ndarray:
    """The beams between grid column ``column`` and the next, in the given grid rows."""
    ci = lat.cell_index[lat.beam_nodes]
    same_row = ci[:, 0, 1] == ci[:, 1, 1]
    return np.flatnonzero(same_row & (ci[:, 0, 0] == column) & (ci[:, 1, 0] == column + 1)
                          & np.isin(ci[:, 0, 1], list(rows)))


def opened(lat, cuts: list[tuple[int, float]]) -> np.ndarray:
    """u (N, 3): right of each cut (column, w0) a rigid shift u_x = w0 (1 - y / 0.1): a
    crack opening w0 (1 - y / h) at height y, as a flexural crack opens."""
    u = np.zeros((lat.particle_count, 3))
    for column, w0 in cuts:
        right = lat.cell_index[:, 0] > column
        u[right, 0] += w0 * (1 - lat.points[right, 1] / 0.1)
    return u


FRAME = MemberFrame(axis=0, depth=1, h=0.1, width=0.1, band=0.01, faces=(0.0,), levels=(0.02,),
                    bending=True)


def test_widths_of_a_manufactured_crack(grid):
    """A crack through the whole depth at x = 0.5 m (column 9 | 10) opening w0 (1 - y / h),
    w0 = 1 mm: one crack of 10 facets at x = 0.5, reach h, an engineering crack; its width at
    the tension face (the facet of row 0, centroid y = 5 mm: 0.95 w0), at the bar level
    y = 20 mm (the facets within one cell: rows 1 and 2, centroids 15 and 25 mm: the larger,
    0.85 w0) and its largest opening (row 0)."""
    beams = cut(grid, 9, range(10))
    broken = np.full(grid.beam_count, -1)
    broken[beams] = 3
    rows = crack_widths(grid, FRAME, opened(grid, [(9, 1e-3)]), beams, broken, 7, 1234.0)
    r = dict(zip(COLUMNS, rows[0]))
    assert len(rows) == 1 and r["event"] == 7 and r["force_N"] == 1234.0 and r["crack"] == 3
    assert r["facets"] == 10 and r["x_m"] == pytest.approx(0.5, abs=1e-12)
    assert r["reach_m"] == pytest.approx(0.1, abs=1e-12) and r["reach_share"] == pytest.approx(1.0)
    assert r["engineering"] == 1
    assert r["w_face_m"] == pytest.approx(0.95e-3, rel=1e-9)
    assert r["w_bar_m"] == pytest.approx(0.85e-3, rel=1e-9)
    assert r["opening_max_m"] == pytest.approx(0.95e-3, rel=1e-9)


def test_micro_cracks_do_not_count_and_spacing_is_between_neighbours(grid):
    """Three full-depth cracks at x = 0.25, 0.5, 0.8 m, a two-facet crack over rows 0-1 (reach
    20 mm = 20 % of h, under the 25 % share) and a one-facet crack in row 5 (off the bands):
    5 macro-cracks, 1 of one facet, 3 engineering cracks, spacings 0.25 and 0.30 m (mean 0.275,
    largest 0.30); the widths over the engineering cracks only."""
    parts = {4: range(10), 9: range(10), 15: range(10), 12: range(2), 6: [5]}
    w0 = {4: 1e-3, 9: 2e-3, 15: 3e-3, 12: 4e-3, 6: 5e-3}
    beams = np.concatenate([cut(grid, c, r) for c, r in parts.items()])
    broken = np.full(grid.beam_count, -1)
    for k, c in enumerate(parts):
        broken[cut(grid, c, parts[c])] = k + 1
    rows = crack_widths(grid, FRAME, opened(grid, list(w0.items())), beams, broken, 9, 10.0)
    by_x = {round(r[4], 6): r for r in rows}
    assert by_x[0.65][7] == 0 and by_x[0.65][6] == pytest.approx(0.2)   # 2 facets, 20 mm
    assert by_x[0.35][3] == 1 and np.isnan(by_x[0.35][8]) and np.isnan(by_x[0.35][9])
    stage = dict(zip(cracks.STAGE_COLUMNS, crack_stage(rows, 9, 2.0, 1e-3, 10.0, True)))
    assert (stage["cracks"], stage["one_facet_cracks"], stage["engineering_cracks"]) == (5, 1, 3)
    assert stage["s_rm_m"] == pytest.approx(0.275) and stage["s_max_m"] == pytest.approx(0.30)
    assert stage["w_face_max_m"] == pytest.approx(0.95 * 3e-3, rel=1e-9)
    assert stage["w_face_mean_m"] == pytest.approx(0.95 * 2e-3, rel=1e-9)
    assert stage["w_bar_max_m"] == pytest.approx(0.85 * 3e-3, rel=1e-9)
    assert stage["service"] == 1


@pytest.mark.parametrize("path, want", [
    (DEFAULT, dict(axis=0, depth=1, h=0.2, width=0.1, band=0.01, faces=(0.0,), levels=(0.03,),
                   bending=True)),
    (ROOT / "scenes" / "tie2d.toml", dict(axis=0, depth=1, h=0.1, width=0.1, band=0.01,
                                          faces=(0.0, 0.1), levels=(0.05,), bending=False)),
    (ROOT / "scenes" / "pera_3pb_small.toml", dict(axis=0, depth=1, h=0.5, width=0.2,
                                                   faces=(0.0,), levels=(0.032,), bending=True)),
    (ROOT / "scenes" / "mivelaz_tie_small.toml", dict(axis=0, depth=2, h=0.42, width=1.0,
                                                      faces=(0.0, 0.42), levels=(0.048, 0.372),
                                                      bending=False)),
])
def test_member_frame_of_shipped_scenes(path, want):
    """The default beam: its axis x, depth y, tension face y = 0 (the bar's side), bar level
    30 mm; the 2D tie: a bar at mid-depth, both faces; the 3D beam: depth along its load (y),
    width z; the 3D tie: pulled along x, depth across its two bar layers (z, the smaller
    lateral size), both faces and both layers. Stirrups are not longitudinal bars."""
    s = load_scene(path)
    frame = member_frame(s, np.zeros(s.dim), np.array(s.geometry.box))
    for key, value in want.items():
        assert getattr(frame, key) == pytest.approx(value), key


def test_section_values_against_hand_calculation():
    """The default beam's section (b 0.1, h 0.2 m, one phi 10 at 30 mm, E_c 32 GPa, E_s 200 GPa):
    the cracked section's x from b x^2 / 2 = n A_s (d - x); h_c,ef = (h - x) / 3 (below
    2.5 (h - d) = 75 mm); rho_eff, cover 25 mm; EC2 s_r,max = 3.4 c + 0.425 k1 k2 phi / rho_eff
    with k2 = 0.5 (bending); w_k and MC2010 w_d at sigma_s = 300 MPa, f_ct = 2.6 MPa."""
    s = load_scene(DEFAULT)
    frame = member_frame(s, np.zeros(2), np.array(s.geometry.box))
    steel = metrics.tension_reinforcement(s, frame, 32e9)
    n, a_s, b, d = 200 / 32, math.pi * 0.01 ** 2 / 4, 0.1, 0.17
    x = (-n * a_s + math.sqrt((n * a_s) ** 2 + 2 * b * n * a_s * d)) / b
    assert steel["d"] == pytest.approx(d) and steel["x"] == pytest.approx(x, rel=1e-9)
    assert steel["h_c_ef"] == pytest.approx((0.2 - x) / 3, rel=1e-9)
    rho = a_s / (b * (0.2 - x) / 3)
    assert steel["rho_eff"] == pytest.approx(rho, rel=1e-9) and steel["cover"] == pytest.approx(0.025)
    got = references.code_crack_widths(300e6, 0.025, 0.01, 2.6e6, rho, n, 200e9, bending=True)
    s_r = 3.4 * 0.025 + 0.425 * 0.8 * 0.5 * 0.01 / rho
    strain = max(300e6 - 0.6 * 2.6e6 / rho * (1 + n * rho), 0.6 * 300e6) / 200e9
    assert got["ec2_s_r_max"] == pytest.approx(s_r, rel=1e-12)
    assert got["ec2_w_k"] == pytest.approx(s_r * strain, rel=1e-12)
    l_s = 0.025 + 0.01 / (7.2 * rho)
    w_d = 2 * l_s * (300e6 - 0.6 * 2.6e6 / rho * (1 + n * rho)) / 200e9
    assert got["mc2010_w_d"] == pytest.approx(w_d, rel=1e-12)
    assert references.ec2_effective_height(0.42, 0.372) == pytest.approx(2.5 * 0.048)


def test_bar_stress_is_bilinear():
    """E eps up to f_y / E, then f_y + E_h (eps - eps_y), in tension and compression."""
    bar = replace(load_scene(DEFAULT).rebars[0], E_h=2e9)       # f_y 500 MPa, E 200 GPa
    got = metrics.bar_stress(bar, np.array([1e-3, 2.5e-3, 4.5e-3, -4.5e-3]))
    np.testing.assert_allclose(got, [200e6, 500e6, 504e6, -504e6], rtol=1e-12)


# ------------------------------------------------------------------ runs
@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """The default beam to 900 events with service_force = 20 kN (the service event is the
    one nearest 20 kN before the peak; the peak is later)."""
    out = tmp_path_factory.mktemp("default") / "out"
    s = load_scene(DEFAULT)
    s = replace(s, analysis=replace(s.analysis, max_events=900),
                output=replace(s.output, service_force=20e3, vtu=False, render=False))
    run_scene(s, out)
    return out


def test_service_point_is_the_event_nearest_the_force_before_the_peak(default_run):
    """summary.json's service: the event whose force is nearest 20 kN among the events up to
    the peak; crack_stages.csv marks it; its widths and spacing are that row's; EC2 and MC2010
    come with the concrete that tdem calibrate measured (the scene's calibrate lines: f_t 2.6
    MPa, E 32 GPa) and the steel stress the bar carries there."""
    s = json.loads((default_run / "summary.json").read_text())
    curve = read_table(default_run / "curve.csv")
    up_to_peak = curve[: int(np.argmax(curve["force"])) + 1]
    want = up_to_peak[np.argmin(np.abs(up_to_peak["force"] - 20e3))]
    sv = s["service"]
    assert (sv["event"], sv["force"], sv["displacement"]) == (want["event"], want["force"],
                                                              want["displacement"])
    stages = read_table(default_run / "crack_stages.csv")
    row = stages[stages["service"] == 1]
    assert len(row) == 1 and row["event"][0] == want["event"]
    assert sv["w_max"] == row["w_face_max_m"][0] and sv["s_rm"] == row["s_rm_m"][0]
    assert sv["engineering_cracks"] == row["engineering_cracks"][0] >= 2
    assert (sv["f_ct"], sv["E_c"], sv["concrete_source"]) == (2.6e6, 3.2e10, "calibrate")
    assert 100e6 < sv["sigma_s"] < 500e6 and sv["ec2_k2"] == 0.5
    assert 0 < sv["ec2_w_k"] < 1e-3 and 0 < sv["mc2010_w_d"] < 1e-3 and sv["beyond_peak"] is False


def test_tables_agree_with_cracks_csv(default_run):
    """crack_widths.csv lists at each snapshot the cracks of cracks.csv (same ids, facets and
    largest openings); crack_stages.csv counts them; the summary's crack keys are the last
    row's; the engineering count leaves out the cracks of one facet."""
    widths, stages = read_table(default_run / "crack_widths.csv"), read_table(default_run / "crack_stages.csv")
    rows = read_table(default_run / "cracks.csv")
    for ev in np.unique(rows["event"]):
        w, c = widths[widths["event"] == ev], rows[rows["event"] == ev]
        np.testing.assert_array_equal(w["crack"], c["crack"])
        np.testing.assert_array_equal(w["facets"], c["facets"])
        np.testing.assert_array_equal(w["opening_max_m"], c["opening_max"])
        st = stages[stages["event"] == ev][0]
        assert st["cracks"] == len(w) and st["engineering_cracks"] == int(w["engineering"].sum())
        assert st["one_facet_cracks"] == int(np.sum(w["facets"] == 1))
    assert not np.any((widths["facets"] == 1) & (widths["engineering"] == 1))
    s = json.loads((default_run / "summary.json").read_text())
    last = stages[-1]
    assert s["engineering_cracks"] == last["engineering_cracks"] < last["cracks"]
    assert s["crack_spacing"] == last["s_rm_m"] and s["crack_width_face_max"] == last["w_face_max_m"]


def test_no_output_file_holds_a_nan(default_run):
    """Measures that do not exist (a crack that does not reach the bar level, a spacing with
    one crack) are empty fields, read back as NaN; no file of the run holds the text nan."""
    texts = {p.name: p.read_text() for p in default_run.glob("*.csv")}
    texts["summary.json"] = (default_run / "summary.json").read_text()
    assert {"crack_widths.csv", "crack_stages.csv", "curve.csv"} <= set(texts)
    assert not [name for name, text in texts.items() if "nan" in text.lower()]
    widths = read_table(default_run / "crack_widths.csv")
    empty = sum(line.count(",,") + line.endswith(",")
                for line in texts["crack_widths.csv"].splitlines()[1:])
    assert empty > 0 and np.isnan(widths["w_bar_m"]).sum() + np.isnan(widths["w_face_m"]).sum() >= empty


def test_service_point_survives_a_resume(tmp_path):
    """A run with a service force stopped at 40 events and resumed to 80 writes the summary,
    crack_widths.csv and crack_stages.csv of the run never stopped."""
    s = load_scene(ROOT / "scenes" / "tie2d.toml")
    s = replace(s, lattice=replace(s.lattice, cells=(50, 5)),
                analysis=replace(s.analysis, max_events=80),
                output=replace(s.output, every=20, vtu=False, render=False, service_force=15e3))
    whole = run_scene(s, tmp_path / "whole")
    run_scene(s, tmp_path / "parts", max_events=40)
    resumed = run_scene(s, tmp_path / "parts", resume=True)
    assert resumed["service"] == whole["service"] and resumed["service"]["event"] > 1
    for name in ("crack_widths.csv", "crack_stages.csv"):
        assert (tmp_path / "whole" / name).read_bytes() == (tmp_path / "parts" / name).read_bytes()


def test_service_force_key_and_option_are_checked(tmp_path, tdem_cli):
    path = write_scene(tmp_path, plate((8, 4), max_events=3) | {"output": {"f_ct": 2e6}})
    rc, _, err = tdem_cli(["run", str(path), "-o", str(tmp_path / "o")])
    assert rc == 2 and err.strip() == (f"error: {path}: output.f_ct: needs service_force (the "
                                       "force of the code checks it enters), got 2000000.0")
    path = write_scene(tmp_path, plate((8, 4), max_events=3) | {"output": {"service_force": -1}})
    rc, _, err = tdem_cli(["run", str(path), "-o", str(tmp_path / "o")])
    assert rc == 2 and "output.service_force: must be > 0, got -1" in err
    path = write_scene(tmp_path, plate((8, 4), max_events=3))
    rc, _, err = tdem_cli(["run", str(path), "-o", str(tmp_path / "o"), "--service-force", "0"])
    assert rc == 2 and err.startswith("error: command line: --service-force: must be a force")
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ the force-drop stop
def curve_rows(forces, stiffness=1e8) -> list[list[float]]:
    """Curve rows whose displacements follow the forces on a secant that falls with each row:
    the first rows at ``stiffness``, the later ones on a cracked member (a tenth of it)."""
    rows = []
    for k, f in enumerate(forces):
        secant = stiffness if k < 3 else stiffness / 10
        rows.append([k + 1, 1.0, f / secant, f, 0])
    return rows


def stops(forces, reinforced, drop=0.5, strength_test=False) -> int | None:
    """The first event at which force_dropped holds (None: none), the peak as run.py keeps it."""
    rows, peak = [], (0.0, 0.0)
    for row in curve_rows(forces):
        rows.append(row)
        if row[3] > peak[0]:
            peak = (row[3], row[2])
        if force_dropped(rows, peak, drop, strength_test, reinforced):
            return int(row[0])
    return None


def test_first_crack_of_a_reinforced_member_does_not_stop_it():
    """Uncracked to 10 kN, the first crack drops the force to 4.5 kN (45 %), the bars take it
    up to 30 kN, then the member fails (2 kN): plain, the run stops at the first crack; with
    steel bars at the failure, the event the rule for plain members gives once the peak is the
    cracked member's."""
    forces = [9e3, 9.5e3, 10e3, 4.5e3, 6e3, 12e3, 20e3, 30e3, 28e3, 2e3, 2e3]
    assert stops(forces, reinforced=False) == 4
    assert stops(forces, reinforced=True) == 10


def test_a_reinforced_member_that_never_recovers_stops_on_its_envelope():
    """After its first crack the force stays at 40 % of the cracking peak: the run stops once
    the largest force of the last ENVELOPE_WINDOW events is below half the peak."""
    forces = [9e3, 9.5e3, 10e3] + [4e3] * 40
    assert stops(forces, reinforced=True) == 3 + ENVELOPE_WINDOW


def test_reinforced_beam_runs_past_its_first_crack(tmp_path):
    """The default beam with stop_force_drop = 0.5: the plain rule would stop at its first
    crack (the first event below half the running peak, which comes from the uncracked beam);
    the run goes on until the force exceeds the cracking peak and then falls below half of it."""
    s = load_scene(DEFAULT)
    s = replace(s, analysis=replace(s.analysis, stop_force_drop=0.5, max_events=400),
                output=replace(s.output, vtu=False, render=False))
    summary = run_scene(s, tmp_path / "o")
    c = read_table(tmp_path / "o" / "curve.csv")
    running = np.maximum.accumulate(c["force"])
    first_fall = int(np.flatnonzero(c["force"] < 0.5 * running)[0])
    k0 = c["force"][0] / c["displacement"][0]
    at = int(np.argmax(c["force"][: first_fall + 1]))
    assert c["force"][at] / c["displacement"][at] > 0.8 * k0       # the peak was uncracked
    assert summary["stop_reason"] == "force_drop" and summary["events"] > first_fall + 1
    assert summary["peak_force"] > c["force"][at]


# ------------------------------------------------------------------ progress
LINE = re.compile(r"^plate: event (\d+), load factor \S+, force (\S+) kN, displacement (\S+) mm, "
                  r"(\d+) broken beams, \S+ events/s$")


def test_progress_lines_when_stderr_is_not_a_terminal(tmp_path, capsys, monkeypatch):
    """`tdem run` with stderr captured (not a terminal) and CI unset: one line every
    output.every events with the event's force in kN and displacement in mm (4 significant
    digits) and the broken beams, then the end of the run in engineering units; stdout adds
    that end line to its JSON."""
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.setattr(cli, "init_taichi", lambda arch: None)
    data = plate((16, 8), max_events=20)
    data["output"]["every"] = 10
    path = write_scene(tmp_path, data)
    assert cli.main(["run", str(path), "-o", str(tmp_path / "o")]) == 0
    out, err = capsys.readouterr()
    lines = err.splitlines()
    c = read_table(tmp_path / "o" / "curve.csv")
    got = [LINE.match(x) for x in lines[:-1]]
    assert [int(m[1]) for m in got] == [10, 20]
    for m in got:
        row = c[c["event"] == int(m[1])][0]
        assert m[2] == f"{row['force'] / 1e3:.4g}" and m[3] == f"{row['displacement'] * 1e3:.4g}"
        assert int(m[4]) == int(m[1])                 # one beam a break in this plate
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    end = (f"20 events, stop max_events, peak {s['peak_force'] / 1e3:.4g} kN at "
           f"{s['displacement_at_peak'] * 1e3:.4g} mm")
    assert lines[-1].startswith(f"plate: done: {end}, ") and lines[-1].endswith(" events/s")
    assert f"plate: {end}" in out.splitlines()


def test_progress_bar_runs_over_the_target_displacement(tmp_path):
    """On a terminal the bar's total is stop_displacement (mm) and its count the largest
    displacement reached; without stop_displacement, max_events and the events."""
    import io as stdio
    from tdem.run import Progress
    s = scene(plate((8, 4), max_events=40, stop_displacement=2e-5))
    stream = stdio.StringIO()
    bar = Progress(s, 40, "bar", stream)
    bar.start(0, [])

    class Ev:
        index, load_factor, force = 1, 1.0, 5e3
        displacement = 1.5e-5
    bar.event(Ev, np.zeros(3))
    assert bar.bar.total == pytest.approx(0.02) and bar.bar.n == pytest.approx(0.015)
    bar.close(None)
    assert "plate" in stream.getvalue() and "mm" in stream.getvalue()
    counted = Progress(replace(s, analysis=replace(s.analysis, stop_displacement=None)), 40,
                       "bar", stdio.StringIO())
    counted.start(7, [])
    assert (counted.bar.total, counted.bar.n) == (40, 7)


def test_calibrate_lines(capsys, monkeypatch):
    """`tdem calibrate` off a terminal: one line per virtual test, the elastic fit's and the
    strength tests' values in words, then the JSON on stdout."""
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.setattr(cli, "init_taichi", lambda arch: None)
    rc = cli.main(["calibrate", "--dim", "2", "--E", "32e9", "--nu", "0.2", "--ft", "2.6e6",
                   "--fc", "15e6", "--cells", "4", "--seeds", "1"])
    out, err = capsys.readouterr()
    assert rc == 0
    lines = [x for x in err.splitlines() if not x.startswith("warning: ")]
    warned = [x for x in err.splitlines() if x.startswith("warning: ")]
    assert warned[0].startswith("warning: --fc / --ft = 5.77 is outside 6-20")   # 15 / 2.6
    assert all(x.startswith("calibrate: ") and re.search(r"\(\d+ s\)$", x) for x in lines)
    assert any("elastic fit done: alpha = " in x for x in lines)
    tests = [x for x in lines if re.match(r"calibrate: strength test \d+: theta_cr / eps_cr = ", x)]
    assert len(tests) >= 2 and "MPa" in tests[0]
    assert json.loads(out.splitlines()[-1])["f_t"]["mean"] == pytest.approx(2.6e6, rel=1e-6)


# ------------------------------------------------------------------ the Python API
def test_import_is_light():
    code = "import sys, tdem; print('taichi' in sys.modules, 'numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_run_and_load_return_named_arrays(tmp_path):
    """tdem.run of a scene dict: the summary, the curve and the cracks as named columns, equal
    to the files; tdem.load of the folder gives the same."""
    data = plate((16, 8), max_events=18)
    data["output"]["every"] = 6
    got = tdem.run(data, out=tmp_path / "o", progress=None)
    assert got.summary == json.loads((tmp_path / "o" / "summary.json").read_text())
    assert got.curve.dtype.names == ("event", "load_factor", "displacement", "force", "beam")
    assert got.curve["event"].dtype == np.int64 and len(got.curve) == 18
    assert got.curve["force"].max() == got.summary["peak_force"]
    assert got.cracks.dtype.names == cracks.CRACK_COLUMNS
    assert set(got.crack_widths["event"]) <= set(got.crack_stages["event"]) == {6, 12, 18}
    again = tdem.load(tmp_path / "o")
    assert again.summary == got.summary and np.array_equal(again.curve, got.curve)
    assert np.array_equal(again.cracks, got.cracks)


def test_api_errors_carry_the_command_line_message(tmp_path, tdem_cli):
    data = plate((8, 4), max_events=3)
    data["concrete"]["E_b"] = -3.0
    path = write_scene(tmp_path, data)
    rc, _, err = tdem_cli(["run", str(path), "-o", str(tmp_path / "cli")])
    with pytest.raises(TdemError) as exc:
        tdem.run(path, out=tmp_path / "api")
    assert rc == 2 and err.strip() == f"error: {exc.value}"
    with pytest.raises(TdemError, match=r"^<scene dict>: concrete.E_b: must be > 0, got -3.0$"):
        tdem.run(data, out=tmp_path / "api")
    with pytest.raises(TdemError, match="not a finished tdem run folder"):
        tdem.load(tmp_path)
    assert not (tmp_path / "api").exists() and not (tmp_path / "cli").exists()


@pytest.mark.parametrize("kwargs,key", [
    ({"max_events": 0}, "max_events"), ({"max_events": -1}, "max_events"),
    ({"max_events": 1.5}, "max_events"), ({"max_events": True}, "max_events"),
    ({"max_events": "5"}, "max_events"), ({"arch": "foo"}, "arch"),
    ({"service_force": "1e3"}, "service_force"), ({"service_force": float("nan")}, "service_force"),
    ({"service_force": -1.0}, "service_force"), ({"out": 5}, "out")])
def test_api_keyword_errors_are_tdem_errors(tmp_path, kwargs, key):
    """tdem.run's keywords are checked as the command line checks its options: a TdemError
    naming the keyword, and no folder."""
    data = plate((8, 4), max_events=3)
    kwargs = {"out": tmp_path / "o", **kwargs}
    with pytest.raises(TdemError, match=rf"^tdem.run: {key}: "):
        tdem.run(data, progress=None, **kwargs)
    assert not (tmp_path / "o").exists()


def test_a_failed_call_can_be_made_again(tmp_path, monkeypatch):
    """A call that fails inside, after checkpoints were written, leaves nothing of its run (the
    folder it made goes too), and the same call then runs."""
    from tdem.run import FractureRun
    data = plate((16, 8), max_events=12)
    data["output"]["every"] = 4

    def fail(self, summary):
        raise MemoryError("stand-in")

    monkeypatch.setattr(FractureRun, "_finish", fail)
    with pytest.raises(MemoryError):
        tdem.run(data, out=tmp_path / "o", progress=None)
    assert not (tmp_path / "o").exists()
    monkeypatch.undo()
    assert tdem.run(data, out=tmp_path / "o", progress=None).summary["events"] == 12


def test_a_homogenize_run_loads_with_empty_tables(tmp_path):
    """A homogenize run has no event: its curve, cracks and crack tables are empty named
    arrays (their headers only in the files)."""
    data = {"name": "hom", "dim": 2, "geometry": {"box": [1.0, 1.0], "thickness": 1.0},
            "lattice": {"cells": [6, 6]}, "analysis": {"kind": "homogenize"},
            "concrete": {"E_b": 40e9, "alpha": 0.85, "eps_cr": 1e-4, "theta_cr": 1e-3},
            "output": {"render": False, "vtu": False}}
    got = tdem.run(data, out=tmp_path / "o", progress=None)
    assert got.summary["stop_reason"] == "homogenized" and "E_x" in got.summary
    assert [len(t) for t in (got.curve, got.cracks, got.crack_widths, got.crack_stages)] == [0] * 4
    assert got.crack_widths.dtype.names == COLUMNS
    assert (tmp_path / "o" / "crack_stages.csv").read_text() == ",".join(cracks.STAGE_COLUMNS) + "\n"


def test_a_bad_value_is_quoted_as_the_file_wrote_it(tmp_path, tdem_cli):
    """The error line gives the value as written: an integer stays an integer (INTERFACE's own
    example), a float keeps its point."""
    for value, shown in ((-3, "-3"), (-3.0, "-3.0"), (5, "5")):
        data = plate((8, 4), max_events=3)
        data["concrete"]["E_b"] = value
        path = write_scene(tmp_path, data)
        rc, _, err = tdem_cli(["run", str(path), "-o", str(tmp_path / "o")])
        reason = "must be > 0" if value < 0 else "must be in [100000, 1e+13] Pa"
        assert rc == 2 and err.strip() == f"error: {path}: concrete.E_b: {reason}, got {shown}"
