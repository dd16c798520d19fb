"""calibrate's fracture energy fit (--GF), the criterion flag (--failure), the table's `cell` and
its warning, and calibrate's guards (f_c / f_t band, the seeds' spread)."""
from __future__ import annotations

import logging
from pathlib import Path
from dataclasses import replace

import numpy as np
import pytest

from helpers import scene, write_scene
from tdem.calibrate import (RATIO_BAND, SPREAD_LIMIT, calibrate_strength, concrete_toml,
                            prism_sample, ratio_warning, spread_warning)
from tdem.errors import TdemError
from tdem.geometry import check_table_cell, make_solid
from tdem.material import run_strength
from tdem.model import build_model
from tdem.references import mc2010_fracture_energy
from tdem.scene import CELL_FACTOR, Concrete, load_concrete, load_scene

BASE = Concrete(E_b=40e9, alpha=0.76, eps_cr=1e-4, theta_cr=8e-3, nu_b=0.2)


def test_the_saw_tooth_keeps_the_scale_invariance_the_fit_uses():
    """eps_cr, theta_cr x s with G_F x s^2 (s = 2: exact in binary): the same events, f_t x s,
    the dissipated energy x s^2, to round-off."""
    solid, lat = prism_sample(2, (16, 8), 0.01, 3)
    a = replace(BASE, G_F=8.0)
    b = replace(BASE, eps_cr=2 * BASE.eps_cr, theta_cr=2 * BASE.theta_cr, G_F=32.0)
    ra = run_strength(build_model(lat, a), solid, 0, "tension", "frictionless", 5000, 0.02)
    rb = run_strength(build_model(lat, b), solid, 0, "tension", "frictionless", 5000, 0.02)
    assert ra["events"] == rb["events"] > 50
    np.testing.assert_array_equal(ra["rows"][:, 4], rb["rows"][:, 4])
    assert rb["peak_stress"] == pytest.approx(2 * ra["peak_stress"], rel=1e-12)
    assert rb["fracture_energy"] == pytest.approx(4 * ra["fracture_energy"], rel=1e-9)


def test_a_fracture_energy_below_the_brittle_lattice_is_out_of_reach():
    with pytest.raises(TdemError) as err:
        calibrate_strength(2, 32e9, 0.2, 2.6e6, 30e6, 0.01, n=5, seeds=1, gf=1.0)
    assert err.value.key == "--GF" and "dissipates at least" in err.value.message


def test_the_energy_fit_meets_its_target_on_its_own_tests():
    """A small fit (10 x 5 cells, one seed): G_F written, the fracture-energy test (5 x 20 cells,
    read to MC2010's w_c = 5 G_F / f_t) with the fitted table dissipating the target within the
    fit's tolerance on its own seed (chaos of the post-peak path aside: the re-run at the fitted
    scale is a new floating-point path, 15 %)."""
    gf = 60.0
    r = calibrate_strength(2, 32e9, 0.2, 2.6e6, 20e6, 0.01, n=5, seeds=1, gf=gf)
    assert r["G_F"] > 0 and r["G_F_target"] == gf and r["failure"] == "strain"
    assert r["f_t"]["mean"] == pytest.approx(2.6e6, rel=0.05)
    assert r["fracture_test"]["cells"] == [5, 20]
    assert r["fracture_test"]["opening"] == pytest.approx(5 * gf / 2.6e6, rel=1e-12)
    assert r["fracture_energy"]["mean"] == r["fracture_test"]["per_seed"][0]
    assert r["fracture_energy"]["mean"] == pytest.approx(gf, rel=0.15)


def test_the_table_carries_failure_g_f_and_cell(tmp_path):
    result = {"E_b": 40e9, "alpha": 0.8, "eps_cr": 1e-4, "theta_cr": 8e-3, "nu_b": 0.2, "G_F": 20.0,
              "failure": "strain", "cell": 0.01, "seeds": 3, "seconds": 1.0,
              **{k: {"mean": 1.0} for k in ("E", "nu", "f_t", "f_c", "fracture_energy")}}
    path = tmp_path / "c.toml"
    path.write_text(concrete_toml(result, "tdem calibrate --GF 140"))
    c = load_concrete(path)
    assert (c.G_F, c.cell) == (20.0, 0.01)
    assert 'failure = "strain"' in path.read_text()


def plate_scene(cells, cell=None) -> dict:
    concrete = {"E_b": 40e9, "alpha": 0.85, "eps_cr": 1.2e-4, "theta_cr": 8e-4}
    if cell is not None:
        concrete["cell"] = cell
    return {"name": "p", "dim": 2, "geometry": {"box": [0.2, 0.1], "thickness": 0.1},
            "lattice": {"cells": list(cells)}, "concrete": concrete,
            "support": [{"region": "x_min", "fix": ["ux", "uy"]}],
            "load": [{"region": "x_max", "displacement": {"ux": 1e-5}}]}


def test_a_scene_whose_cells_differ_from_its_table_gets_a_warning(caplog):
    with caplog.at_level(logging.WARNING, logger="tdem.geometry"):
        s = scene(plate_scene((20, 10), cell=0.01))
        assert check_table_cell(s, make_solid(s)) == pytest.approx(1.0)
        assert not caplog.records
        s = scene(plate_scene((10, 5), cell=0.01))              # 20 mm cells: 2 x
        make_solid(s)
    assert len(caplog.records) == 1 and "2 x the 0.01 m" in caplog.records[0].getMessage()
    assert 2.0 > CELL_FACTOR
    s = scene(plate_scene((10, 5)))                              # no cell: no check
    assert check_table_cell(s, make_solid(s)) is None


@pytest.mark.parametrize("value, message", [
    (0.0, "concrete.cell: must be > 0"), ("a", "concrete.cell: must be a number"),
])
def test_the_cell_key_is_checked(value, message):
    with pytest.raises(TdemError, match=message):
        scene(plate_scene((20, 10), cell=value))


def test_an_unknown_failure_criterion_is_refused():
    doc = plate_scene((20, 10))
    doc["concrete"]["failure"] = "rankine"
    with pytest.raises(TdemError, match='concrete.failure: must be "strain" or "traction"'):
        scene(doc)


def test_the_guards():
    lo, hi = RATIO_BAND
    assert ratio_warning(2.9e6, 38e6) is None
    assert ratio_warning(1e6, 100e6).startswith("--fc / --ft = 100 is outside 6-20")
    assert ratio_warning(1e6, (lo - 0.5) * 1e6) is not None and ratio_warning(1e6, hi * 1e6) is None
    assert spread_warning({"f_c": {"mean": 1.0, "sd": 0.1}}) is None
    assert "scatter by 20 %" in spread_warning({"f_c": {"mean": 1.0, "sd": SPREAD_LIMIT + 0.05}})
    assert spread_warning({"f_c": {"mean": 1.0, "sd": None}}) is None


def test_mc2010_biaxial_ratio():
    # fib Model Code 2010, 5.1.5.1: f_c2c = (1.2 - f_ck / 1000) f_ck; f_cm 38 MPa, f_ck 30 MPa: 1.17
    from tdem.references import mc2010_biaxial_ratio
    assert mc2010_biaxial_ratio(38e6) == pytest.approx(1.17, rel=1e-12)
    assert mc2010_biaxial_ratio(88e6) == pytest.approx(1.12, rel=1e-12)


def test_mc2010_fracture_energy():
    # fib Model Code 2010 eq. 5.1-9: 73 f_cm^0.18, f_cm = 38 MPa (C30/37): 140.5 J/m^2
    assert mc2010_fracture_energy(38e6) == pytest.approx(73.0 * 38.0 ** 0.18, rel=1e-12)
    assert 140.0 < mc2010_fracture_energy(38e6) < 141.0


@pytest.mark.parametrize("argv, flag, message", [
    (["--GF", "140"], "--GF", "needs --ft and --fc"),
    (["--failure", "traction"], "--failure", "needs --ft and --fc"),
    (["--ft", "2.6e6", "--fc", "3e7", "--GF", "0.5"], "--GF", "must be a fracture energy in [1, 1e4]"),
    (["--ft", "2.6e6", "--fc", "3e7", "--failure", "traction", "--GF", "2e4"], "--GF",
     "must be a fracture energy in [1, 1e4]"),
    (["--fc2c", "35e6"], "--fc2c", "needs --ft and --fc"),
    (["--ft", "2.6e6", "--fc", "3e7", "--fc2c", "35e6"], "--fc2c", "fits the facet law's cap: it needs --failure traction"),
    (["--ft", "2.6e6", "--fc", "3e7", "--failure", "traction", "--fc2c", "25e6"], "--fc2c",
     "must be 1 to 2 times --fc"),
])
def test_calibrate_flags_are_checked_before_any_work(argv, flag, message, tdem_cli, tmp_path,
                                                     monkeypatch):
    monkeypatch.setattr("tdem.calibrate.calibrate_strength",
                        lambda *a, **k: pytest.fail("the fit started"))
    monkeypatch.setattr("tdem.traction_fit.identify", lambda *a, **k: pytest.fail("the fit started"))
    rc, out, err = tdem_cli(["calibrate", "--dim", "2", "--E", "32e9", "--nu", "0.2",
                             "--cells", "4", "-o", tmp_path / "c.toml", *argv])
    assert rc == 2 and out == "" and err.count("\n") == 1
    assert err.startswith(f"error: command line: {flag}: {message}")
    assert not (tmp_path / "c.toml").exists()


class _PowerPrism:
    """A stand-in for the strength prisms: f_t = 1 and f_c = r^0.8 at ratio r (theta_cr / eps_cr
    of the concrete), counting its tests."""

    def __init__(self):
        self.ratios = []

    def tests(self, concrete, events, drops, modes=("tension", "compression")):
        r = concrete.theta_cr / concrete.eps_cr
        self.ratios.append(r)
        return [({"peak_stress": 1.0, "fracture_energy": 0.0}, {"peak_stress": r ** 0.8})]


@pytest.mark.parametrize("tol", [0.0, 0.01])
def test_the_ratio_root_find_stops_at_the_first_test_within_its_tolerance(tol):
    """f_c / f_t = r^0.8, target 13.1: the root is r = 13.1^1.25 = 24.99. Brent's method (tol 0)
    ends within 1e-3 of it in log r; with tol 0.01 the search returns the first tested r whose
    f_c / f_t is within 1 % of the target, after fewer tests."""
    from tdem.calibrate import _StrengthFit
    prism = _PowerPrism()
    fit = _StrengthFit(prism, 1e9, 0.3, 10, {}, 1.0, 13.1, tol=tol)
    r = fit.ratio(None, start=80.0, step=2.0)
    root = 13.1 ** 1.25
    if tol:
        first = next(x for x in prism.ratios if abs(x ** 0.8 / 13.1 - 1) <= tol)
        assert r == first and abs(r ** 0.8 / 13.1 - 1) <= tol
        assert prism.ratios[-1] == first            # no test after it
    else:
        assert abs(np.log(r / root)) < 2e-3
        assert len(prism.ratios) > 4


def test_the_saw_tooth_refit_takes_its_own_tolerance():
    """fit_energy's refit passes GF_RATIO_TOL (5 % in 3D) over the fit's own 1 %. On the r^0.8
    stub from r = 80 by factors of 2 the tests are 80, 40, 20, then Brent's 23.94 (f_c / f_t
    3.2 % under the target) and 24.94 (0.04 % under): 5 % ends at the fourth, 1 % at the fifth."""
    from tdem.calibrate import GF_RATIO_TOL, _StrengthFit
    assert GF_RATIO_TOL == {2: 0.0, 3: 0.05}
    counts = {}
    for tol in (0.01, 0.05):
        prism = _PowerPrism()
        fit = _StrengthFit(prism, 1e9, 0.3, 10, {}, 1.0, 13.1, tol=0.01)
        r = fit.ratio(None, start=80.0, step=2.0, tol=tol)
        assert abs(r ** 0.8 / 13.1 - 1) <= tol and prism.ratios[-1] == r
        counts[tol] = len(prism.ratios)
    assert counts == {0.01: 5, 0.05: 4}


def test_an_energy_fit_that_settles_outside_its_tolerance_says_so():
    """An energy fit whose refit moves nothing stops at its second round (a third would repeat
    it) and, its tests 4 % short of the target (GF_TOL 3 %), warns with the energy it reached."""
    from tdem.calibrate import GF_TOL, _StrengthFit, fit_energy
    prism = _PowerPrism()
    prism.dim = 3
    fit = _StrengthFit(prism, 1e9, 0.3, 10, {}, 1.0, 13.1, gf=100.0, tol=0.01)
    calls = []
    fit.energy = lambda r, gf: calls.append(r) or 10.0          # the same G_F every round
    fit.tension = lambda r, g: (1.0, 96.0)                        # W / f_t^2 = 0.96 gf / f_t^2
    r0 = 13.1 ** 1.25
    r, g, warnings = fit_energy(fit, r0)
    assert GF_TOL == 0.03 and g == 10.0 and len(calls) == 2
    assert abs(r ** 0.8 / 13.1 - 1) <= 0.05
    assert warnings == ["--GF: after 2 energy fits the fracture-energy tests of the fit's seeds "
                        "dissipate 96 J/m^2, -4.0 % of the target 100 (tolerance 3 %): the energy "
                        "line and the refit of theta_cr / eps_cr settled there; `fracture_energy` "
                        "in the JSON is what the table gives"]


def test_bad_input_found_in_the_set_up_prints_its_error_line_alone(tmp_path, tdem_cli):
    """The cell warning of a scene whose table was fitted at other cells is held while the run
    sets up: a scene refused later in the set-up (contact with the facet law) prints only its
    one error line; a scene that runs prints the warning (once) and runs."""
    import tomllib
    from tdem.io import scene_toml
    root = Path(__file__).resolve().parents[1]
    table = tomllib.loads((root / "scenes" / "concrete" / "c30_2d_traction.toml").read_text())["concrete"]
    data = plate_scene((10, 5)) | {"concrete": table, "analysis": {"max_events": 3, "contact": "axial"},
                                   "output": {"vtu": False, "render": False}}
    path = tmp_path / "s.toml"
    path.write_text(scene_toml(data))
    rc, _, err = tdem_cli(["run", path, "-o", tmp_path / "o"])
    assert rc == 2 and err.splitlines() == [
        f"error: {path}: analysis.contact: is not available with failure = \"traction\", got 'axial'"]
    del data["analysis"]["contact"]
    path.write_text(scene_toml(data))
    rc, _, err = tdem_cli(["run", path, "-o", tmp_path / "o2"])
    lines = err.splitlines()
    assert rc == 0 and len(lines) == 1 and "lattice.cells: cells of 0.02 m" in lines[0], err
