"""Virtual strength tests (analysis.kind = "uniaxial") and the identification of eps_cr and
theta_cr from f_t and f_c (tdem calibrate --ft --fc)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from helpers import CONCRETE, assert_same_run, scene, write_scene
from tdem.calibrate import calibrate_strength, _Prism
from tdem.errors import TdemError
from tdem.homogenize import homogenize
from tdem.material import dissipated_energy, envelope_fell, run_strength
from tdem.model import build_model
from tdem.run import prepare, run_scene

TDEM = [sys.executable, "-m", "tdem.cli"]


def prism(mode="tension", platens="frictionless", cells=(20, 10), **analysis) -> dict:
    return {"name": "prism", "dim": 2, "seed": 1,
            "geometry": {"box": [0.2, 0.1], "thickness": 0.1},
            "lattice": {"cells": list(cells)}, "concrete": dict(CONCRETE),
            "analysis": {"kind": "uniaxial", "axis": "x", "mode": mode, "platens": platens,
                         "max_events": 2000, "stop_force_drop": 0.3, **analysis},
            "output": {"every": 1000, "vtu": False, "render": False}}


def test_dissipated_energy_of_a_hand_worked_saw_tooth():
    # d = 1, 2, 3 mm; F = 10, 5, 3 N: secants 10, 2.5, 1 N/mm. The breaks at d = 1 and 2 release
    # (10 - 2.5) 1^2 / 2 + (2.5 - 1) 2^2 / 2 = 3.75 + 3 = 6.75 N mm; the last point's break is
    # after the stop and not counted.
    d = np.array([1.0, 2.0, 3.0]) * 1e-3
    f = np.array([10.0, 5.0, 3.0])
    assert dissipated_energy(d, f) == pytest.approx(6.75e-3, rel=1e-12)
    assert dissipated_energy(d[:1], f[:1]) == pytest.approx(0.0, abs=1e-15)
    # separated at the last point (s_4 = 0): its break releases 3 x 3 / 2 = 4.5 N mm more, and
    # the sum is W_ext = (10 x 1 + 2.5 x 3 + 1 x 5) / 2 = 11.25 N mm
    assert dissipated_energy(d, f, separated=True) == pytest.approx(11.25e-3, rel=1e-12)
    assert dissipated_energy(d[:1], f[:1], separated=True) == pytest.approx(5e-3, rel=1e-12)


def test_envelope_stop_ignores_one_trough():
    f = [1.0] * 30 + [0.1] + [0.9] * 24
    assert not envelope_fell(f[-25:], 1.0, 0.3)          # one trough below 30 % of the peak
    assert envelope_fell([0.2] * 25, 1.0, 0.3)


def test_tension_summary_matches_its_curve_and_the_homogenized_modulus(tmp_path):
    s = run_scene(scene(prism()), tmp_path / "t")
    curve = np.loadtxt(tmp_path / "t" / "curve.csv", delimiter=",", skiprows=1).reshape(-1, 5)
    area = 0.1 * 0.1
    k = int(np.argmax(curve[:, 3]))
    assert s["peak_stress"] == pytest.approx(curve[k, 3] / area, rel=1e-12)
    pipe = prepare(scene(prism()))
    length = pipe.uniaxial.length
    assert s["strain_at_peak"] == pytest.approx(curve[k, 2] / length, rel=1e-12)
    # the intact modulus along x equals the homogenization's (same boundary conditions)
    h = homogenize(pipe.model, pipe.solid)
    assert s["E"] == pytest.approx(h["E_x"], rel=1e-9)
    assert s["nu"] == pytest.approx(h["nu_x"], rel=1e-9)
    # E is the slope of the first, elastic point: stress / strain
    assert s["E"] == pytest.approx(curve[0, 3] / area / (curve[0, 2] / length), rel=1e-9)
    # up to the stop: a break-through's last break releases the rest, so then it is W_ext
    d, f = curve[:, 2], curve[:, 3]
    w_ext = np.sum(f / d * (d ** 2 - np.concatenate([[0.0], d[:-1]]) ** 2)) / 2
    stored = 0.0 if s["stop_reason"] == "disconnected" else f[-1] * d[-1] / 2
    assert s["fracture_energy"] == pytest.approx((w_ext - stored) / area, rel=1e-12)
    assert s["stop_reason"] in ("force_drop", "disconnected") and s["fracture_energy"] > 0


def test_strengths_scale_exactly_with_both_thresholds():
    """P(s eps_cr, s theta_cr): every critical load factor times s, so the same event sequence
    and every stress times s."""
    pipe = prepare(scene(prism("compression")))
    c = pipe.scene.concrete
    a = run_strength(pipe.model, pipe.solid, 0, "compression", max_events=400)
    m2 = build_model(pipe.lattice, replace(c, eps_cr=2 * c.eps_cr, theta_cr=2 * c.theta_cr))
    b = run_strength(m2, pipe.solid, 0, "compression", max_events=400)
    assert b["events"] == a["events"]
    assert np.array_equal(a["rows"][:, 4], b["rows"][:, 4])
    assert b["peak_stress"] == pytest.approx(2 * a["peak_stress"], rel=1e-9)
    assert b["fracture_energy"] == pytest.approx(4 * a["fracture_energy"], rel=1e-9)


def test_compression_is_stronger_than_tension_and_fixed_platens_stronger_still():
    pt = prepare(scene(prism()))
    ft = run_strength(pt.model, pt.solid, 0, "tension")["peak_stress"]
    fc = run_strength(pt.model, pt.solid, 0, "compression")["peak_stress"]
    fcf = run_strength(pt.model, pt.solid, 0, "compression", "fixed")["peak_stress"]
    assert 2.0 < fc / ft < 10.0
    assert fcf > fc


def test_calibration_round_trip_on_held_out_seeds():
    """Fit on seeds 1-2 of a 16 x 8 prism, check on seeds 3-4: E and nu within 2 %, f_t within
    6 % and f_c within 10 % of the targets (the held-out seeds' scatter at this small size)."""
    r = calibrate_strength(2, 32e9, 0.2, 2.6e6, 20e6, 0.01, n=8, seeds=2)
    assert r["f_t"]["mean"] == pytest.approx(2.6e6, rel=1e-6)
    assert r["f_c"]["mean"] == pytest.approx(20e6, rel=0.02)
    held = _Prism(2, 8, 0.01, [3, 4])
    from tdem.scene import Concrete
    c = Concrete(E_b=r["E_b"], alpha=r["alpha"], eps_cr=r["eps_cr"], theta_cr=r["theta_cr"], nu_b=0.2)
    res = held.tests(c, 3000)
    assert np.mean([t["E"] for t, _ in res]) == pytest.approx(32e9, rel=0.02)
    assert np.mean([t["nu"] for t, _ in res]) == pytest.approx(0.2, rel=0.02)
    assert np.mean([t["peak_stress"] for t, _ in res]) == pytest.approx(2.6e6, rel=0.06)
    assert np.mean([k["peak_stress"] for _, k in res]) == pytest.approx(20e6, rel=0.10)


def test_calibrate_writes_a_concrete_table_a_scene_accepts(tmp_path, tdem_cli):
    """`tdem calibrate --ft --fc -o FILE` (in this process): the table it writes is the one it
    prints, and a scene reads it."""
    out = tmp_path / "concrete.toml"
    rc, stdout, stderr = tdem_cli(["calibrate", "--dim", "2", "--E", "32e9", "--nu", "0.2", "--ft", "2.6e6",
                                   "--fc", "15e6", "--cells", "6", "--seeds", "1", "-o", str(out)])
    assert rc == 0, stderr
    printed = json.loads(stdout.strip().splitlines()[-1])
    assert printed["f_t"]["mean"] == pytest.approx(2.6e6, rel=1e-6)
    doc = prism()
    del doc["concrete"]
    path = write_scene(tmp_path, doc)
    path.write_text(path.read_text() + "\n" + out.read_text())
    from tdem.scene import load_scene
    c = load_scene(path).concrete
    assert c.eps_cr == pytest.approx(printed["eps_cr"], rel=1e-15)
    assert c.theta_cr == pytest.approx(printed["theta_cr"], rel=1e-15)


@pytest.mark.parametrize("argv, flag", [
    (["--ft", "2.6e6"], "--fc"),
    (["--ft", "-1", "--fc", "3e7"], "--ft"),
    (["--ft", "2.6e6", "--fc", "1e6"], "--fc"),          # f_c < f_t: out of this model's reach
    (["--ft", "2.6e6", "--fc", "3e7", "--cell", "0"], "--cell"),
])
def test_calibrate_rejects_bad_strength_flags(argv, flag, tmp_path):
    p = subprocess.run(TDEM + ["calibrate", "--dim", "2", "--E", "32e9", "--nu", "0.2", "--cells", "4",
                               "--seeds", "1", "-o", str(tmp_path / "c.toml")] + argv,
                       capture_output=True, text=True, timeout=300, env=dict(os.environ, CI="1"))
    lines = [ln for ln in p.stderr.splitlines() if not ln.startswith(("[Taichi]", "warning:"))]
    assert p.returncode == 2 and len(lines) == 1 and flag in lines[0], p.stderr
    assert not (tmp_path / "c.toml").exists()


@pytest.mark.parametrize("path, value, key", [
    (("analysis", "axis"), "w", "analysis.axis"),
    (("analysis", "mode"), "shear", "analysis.mode"),
    (("analysis", "platens"), "glued", "analysis.platens"),
])
def test_uniaxial_keys_reject_bad_values(path, value, key):
    doc = prism()
    doc[path[0]][path[1]] = value
    with pytest.raises(TdemError, match=key.replace(".", r"\.")):
        scene(doc)


def test_uniaxial_keys_belong_to_the_uniaxial_kind_and_imply_the_supports():
    doc = prism()
    doc["analysis"]["kind"] = "fracture"
    with pytest.raises(TdemError, match=r"analysis\.axis"):
        scene(doc)
    doc = prism()
    doc["support"] = [{"region": "x_min", "fix": ["ux"]}]
    with pytest.raises(TdemError, match="support"):
        scene(doc)
    doc = prism()
    doc["analysis"]["axis"] = "z"
    with pytest.raises(TdemError, match=r"analysis\.axis"):
        scene(doc)


def test_cell_size_changes_only_the_fracture_energy():
    """All lengths times 2: the same events and strengths, G_F times 2 (a brittle beam
    dissipates in proportion to its facet)."""
    from tdem.calibrate import _Prism
    from tdem.scene import Concrete
    c = Concrete(**CONCRETE, nu_b=0.2)
    out = []
    for h in (0.01, 0.02):
        (solid, lat), = _Prism(2, 6, h, [1]).samples
        out.append(run_strength(build_model(lat, c), solid, 0, "tension", max_events=300))
    assert np.array_equal(out[0]["rows"][:, 4], out[1]["rows"][:, 4])
    assert out[1]["peak_stress"] == pytest.approx(out[0]["peak_stress"], rel=1e-9)
    assert out[1]["fracture_energy"] == pytest.approx(2 * out[0]["fracture_energy"], rel=1e-9)


def test_a_strength_test_resumes_byte_identical(tmp_path):
    """A compression test stopped after 60 events and resumed ends as the uninterrupted one:
    the same curve and the same strength summary (timings apart)."""
    doc = prism("compression")
    run_scene(scene(doc), tmp_path / "full")
    run_scene(scene(doc), tmp_path / "part", max_events=60)
    resumed = run_scene(scene(doc), tmp_path / "part", resume=True)
    assert (tmp_path / "part" / "curve.csv").read_bytes() == (tmp_path / "full" / "curve.csv").read_bytes()
    full = json.loads((tmp_path / "full" / "summary.json").read_text())
    for key in ("peak_stress", "strain_at_peak", "E", "nu", "fracture_energy", "stop_reason", "events"):
        assert resumed[key] == full[key], key
    assert_same_run(tmp_path / "full", tmp_path / "part")


def test_a_calibrated_table_loads_as_the_scene_reads_it(tmp_path):
    from tdem.scene import load_concrete
    c = load_concrete(Path(__file__).resolve().parents[1] / "scenes" / "concrete" / "mivelaz_2d.toml")
    assert c.E_b == pytest.approx(39773562695.866264, rel=1e-15) and c.nu_b == 0.2 and c.G_F is None
    bad = tmp_path / "bad.toml"
    bad.write_text("[concrete]\nE_b = 40e9\nalpha = 0.85\neps_cr = -1.0\ntheta_cr = 8e-4\n")
    with pytest.raises(TdemError, match=r"concrete\.eps_cr"):
        load_concrete(bad)


@pytest.mark.parametrize("path", sorted((Path(__file__).resolve().parents[1] / "scenes" / "concrete")
                                        .glob("*.toml")), ids=lambda p: p.stem)
def test_every_shipped_table_is_what_its_first_line_asked_for(path):
    """A shipped concrete table loads as a scene reads it, its first line is the `tdem calibrate`
    command that wrote it (to this very file), and the table holds what that command asks for:
    its dimension's cell size (`cell`, where the table records it), the criterion, and a G_F
    exactly when the command gave --GF."""
    import shlex
    from tdem.scene import load_concrete
    c = load_concrete(path)
    words = shlex.split(path.read_text().splitlines()[0].lstrip("# "))
    assert words[:2] == ["tdem", "calibrate"]
    opt = {w: words[i + 1] for i, w in enumerate(words[:-1]) if w.startswith("--")}
    root = Path(__file__).resolve().parents[1]
    assert (root / words[words.index("-o") + 1]).resolve() == path
    assert c.failure == opt.get("--failure", "strain")
    assert (c.G_F is not None) == ("--GF" in opt)
    if c.cell is not None:
        assert c.cell == float(opt["--cell"])
    assert path.stem.startswith(f"{path.stem.split('_')[0]}_{opt['--dim']}d")
    assert ("_gf" in path.stem) == ("--GF" in opt) and ("_traction" in path.stem) == ("--failure" in opt)


def test_the_in_memory_loop_refuses_an_event_beyond_the_displacement_limit():
    """event_loop stops at the first event whose displacement passes the limit, without
    recording it (stop "displacement_limit"), which counts as a separation for the energy."""
    from types import SimpleNamespace
    from tdem.material import SEPARATED, event_loop
    steps = iter([1e-3, 2e-3, 3e7, 4e-3])

    class Fake:
        state = SimpleNamespace(events=0)

        def step(self):
            self.state.events += 1
            return SimpleNamespace(index=self.state.events, load_factor=1.0, displacement=next(steps),
                                   force=1.0, beam=0, disconnected=False)
    rows, reason, _ = event_loop(Fake(), 10, lambda ev: False, "force_drop", limit=0.04)
    assert reason == "displacement_limit" and "displacement_limit" in SEPARATED
    assert rows[:, 2].tolist() == [1e-3, 2e-3]


def test_a_prism_left_hanging_by_a_sliver_of_a_facet_stops_at_the_displacement_limit():
    """The Mivelaz 2D --GF table's tension prism, seed 8, run to separation: near its end (here,
    event 1050) the loaded end is held only by one beam whose facet is a 9 um sliver (EA 35 kN,
    EI 1.7e-9 N m^2) at its last tooth; it slides across that beam at no force, and the next
    event needed 3e7 m. The test stops there: no event beyond 10 % of the prism's length, and
    the energy to separation stays that of the curve (the unguarded loop read 5e11 J/m^2)."""
    from tdem.calibrate import GF_DROP, GF_EVENTS_FACTOR, STRENGTH_EVENTS, prism_sample
    from tdem.material import SEPARATED, run_strength
    from tdem.model import build_model
    from tdem.scene import load_concrete
    c = load_concrete(Path(__file__).resolve().parents[1] / "scenes" / "concrete" / "mivelaz_2d_gf.toml")
    solid, lat = prism_sample(2, (40, 20), 0.01, 8)
    r = run_strength(build_model(lat, c), solid, 0, "tension", "frictionless",
                     STRENGTH_EVENTS[2] * GF_EVENTS_FACTOR, GF_DROP)
    assert r["stop_reason"] in SEPARATED + ("force_drop",)
    assert r["rows"][:, 2].max() <= 0.1 * 0.4
    assert 0 < r["fracture_energy"] < 2000.0
