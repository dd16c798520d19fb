"""The fracture energy fit under the facet-traction law (``tdem calibrate ... --failure traction
--GF``): the scale invariance it rests on, the command on a tiny prism, its exits, and the
tables' header."""
from __future__ import annotations

import tomllib

import numpy as np
import pytest

from tdem.calibrate import concrete_toml, prism_sample
from tdem.facet_law import cap_cohesion
from tdem.fracture_test import run_fracture
from tdem.material import run_strength
from tdem.model import build_model
from tdem.scene import Concrete


def facet(s: float, g: float | None) -> Concrete:
    """A facet-law concrete at scale s: every strength x s, G_F x s^2 (eps_cr = sigma_t / E_b)."""
    e_b, st, sc = 40e9, 1e6 * s, 13e6 * s
    return Concrete(E_b=e_b, alpha=0.76, eps_cr=st / e_b, theta_cr=sc / e_b, nu_b=0.2,
                    failure="traction", sigma_t=st, cohesion=cap_cohesion(sc / 1.2, 0.5), mu=0.5,
                    sigma_c=sc, rings=0, G_F=None if g is None else s * s * g)


def test_the_facet_law_with_its_saw_tooth_keeps_the_scale_invariance_the_fit_uses():
    """Strengths x s and G_F x s^2 (s = 2: exact in binary): the fracture-energy test read to
    the opening x s takes the same events, its peak x s and its work of fracture x s^2; the
    tension prism's f_t x s. The energy fit at unit scale and the scale for f_t commute."""
    g = 3.0
    fs, fl = prism_sample(2, (5, 20), 0.01, 2)
    a = run_fracture(build_model(fl, facet(1.0, g)), fs, 4e-5, 4000)
    b = run_fracture(build_model(fl, facet(2.0, g)), fs, 8e-5, 4000)
    assert a["events"] == b["events"] > 40 and a["stop_reason"] == b["stop_reason"] == "opening"
    np.testing.assert_array_equal(a["rows"][:, 4], b["rows"][:, 4])
    assert b["peak_stress"] == pytest.approx(2 * a["peak_stress"], rel=1e-12)
    assert b["work_of_fracture"] == pytest.approx(4 * a["work_of_fracture"], rel=1e-9)
    ps, pl = prism_sample(2, (10, 5), 0.01, 2)
    ta = run_strength(build_model(pl, facet(1.0, g)), ps, 0, "tension", "frictionless", 4000, 0.3)
    tb = run_strength(build_model(pl, facet(2.0, g)), ps, 0, "tension", "frictionless", 4000, 0.3)
    assert ta["events"] == tb["events"] and tb["peak_stress"] == pytest.approx(2 * ta["peak_stress"], rel=1e-12)
    # the saw-tooth is what makes the energy: the brittle law dissipates less on the same box
    brittle = run_fracture(build_model(fl, facet(1.0, None)), fs, 4e-5, 4000)
    assert brittle["work_of_fracture"] < 0.8 * a["work_of_fracture"]


def test_calibrate_fits_the_fracture_energy_of_the_facet_law(tdem_cli, tmp_path):
    """A tiny fit (10 x 5 cells, one seed, target 60 J/m^2): the table holds failure =
    "traction", the facet law's keys, G_F with what it holds for, and the header's G_F is the
    fracture-energy test's work (5 x 20 cells, read to MC2010's w_c = 5 G_F / f_t), within 15 %
    of the target on its own seed; f_t is met by the scale."""
    gf, ft = 60.0, 2.6e6
    path = tmp_path / "c.toml"
    rc, out, err = tdem_cli(["calibrate", "--dim", "2", "--E", "32e9", "--nu", "0.2", "--ft", ft,
                             "--fc", "30e6", "--cells", "5", "--seeds", "1", "--failure", "traction",
                             "--GF", gf, "-o", path])
    assert rc == 0, err
    import json
    r = json.loads(out)
    text = path.read_text()
    table = tomllib.loads(text)["concrete"]
    assert table["failure"] == "traction" and table["G_F"] == r["G_F"] > 0
    assert {"sigma_t", "cohesion", "mu", "sigma_c", "rings", "cell"} <= set(table)
    assert r["G_F_target"] == gf and r["fracture_test"]["cells"] == [5, 20]
    assert r["fracture_test"]["opening"] == pytest.approx(5 * gf / ft, rel=1e-12)
    assert r["fracture_energy"]["mean"] == r["fracture_test"]["per_seed"][0]
    assert r["fracture_energy"]["mean"] == pytest.approx(gf, rel=0.15)
    assert r["f_t"]["mean"] == pytest.approx(ft, rel=0.05)
    # the strengths keep the facet law's shape: sigma_c / sigma_t and the cohesion of the cap
    assert table["sigma_c"] / table["sigma_t"] == pytest.approx(table["theta_cr"] / table["eps_cr"], rel=1e-12)
    assert f"G_F {r['fracture_energy']['mean']:.4g} J/m^2" in text.splitlines()[1]
    assert f"fitted for a work of fracture of {gf:g} J/m^2 at cell = 0.01 m" in text
    assert "biaxial" in r and "measured_brittle" in r["biaxial"]


def test_a_fracture_energy_below_the_brittle_facet_lattice_is_one_line_exit_2(tdem_cli, tmp_path):
    rc, out, err = tdem_cli(["calibrate", "--dim", "2", "--E", "32e9", "--nu", "0.2", "--ft", "2.6e6",
                             "--fc", "30e6", "--cells", "5", "--seeds", "1", "--failure", "traction",
                             "--GF", "1", "-o", tmp_path / "c.toml"])
    assert rc == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("error: command line: --GF: out of reach: at this cell size the lattice "
                          "dissipates at least")
    assert not (tmp_path / "c.toml").exists()


def result(failure: str, **extra) -> dict:
    return {"E_b": 40e9, "alpha": 0.8, "eps_cr": 1e-4, "theta_cr": 8e-3, "nu_b": 0.2,
            "failure": failure, "cell": 0.01, "seeds": 3, "seconds": 1.0,
            **{k: {"mean": 2.0} for k in ("E", "nu", "f_t", "f_c")},
            "fracture_energy": {"mean": 6.4e8}, **extra}


def test_the_header_names_a_g_f_only_where_one_was_measured():
    """The facet law's table without --GF has no G_F figure (its prism's tension test runs on
    along the bridging tail); with --GF it is the fracture-energy test's; the strain
    criterion's table keeps its prism's."""
    facet_keys = {"sigma_t": 1e6, "cohesion": 3e6, "mu": 0.5, "sigma_c": 1.3e7, "rings": 0}
    head = concrete_toml(result("traction", **facet_keys), "tdem calibrate").splitlines()[1]
    assert "G_F" not in head and head.startswith("# measured: E 2 Pa, nu 2, f_t 2 Pa, f_c 2 Pa (mean")
    gf = result("traction", **facet_keys, G_F=5.0, G_F_target=140.0, fracture_test={})
    gf["fracture_energy"] = {"mean": 139.0}
    assert "f_c 2 Pa, G_F 139 J/m^2 (mean of 3 seeds" in concrete_toml(gf, "tdem calibrate")
    assert "G_F 6.4e+08 J/m^2 (mean" in concrete_toml(result("strain"), "tdem calibrate")
