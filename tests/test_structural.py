"""Structural cases on the reduced scenes: the Mivelaz tie piece and the coarse Pera beam.

Physics, each with its tolerance and the value measured when the test was written (no golden
values of the implementation: tools/dev/check_identical.py guards the behaviour of refactors). The
reference formulas and crack measures are tdem.references and tdem.metrics, the ones
tools/validate/run_structural.py (the validation tool) uses, so the tests and docs/validation.md cannot
drift apart.

Two expectations of structural engineering fail with the steel-beam rule of docs/model.md, section 6
(link = "replace": a steel beam replaces the concrete link of the bar particles instead of adding to
it); they are kept as strict xfails so that a change of the rule shows up here. With
link = "parallel" the tie meets its 5 % (test_parallel_tie_precracking_stiffness_is_the_
transformed_section); the reduced beam does not (+29 %, docs/model.md), so its xfail has no
parallel counterpart.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tdem import metrics, references
from tdem.studies import variants
from tdem.io import load_lattice, read_curve
from tdem.lattice import KIND_STEEL
from tdem.results import snapshots
from tdem.run import run_scene
from tdem.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
TIE_SMALL, BEAM_SMALL = ROOT / "scenes/mivelaz_tie_small.toml", ROOT / "scenes/pera_3pb_small.toml"


def _run(path: Path, out: Path, every: int):
    """Run a scene with its own physics; only the output is lighter (no vtu, no render)."""
    scene = load_scene(path)
    scene = replace(scene, output=replace(scene.output, every=every, vtu=False, render=False))
    summary = run_scene(scene, out)
    return scene, summary, read_curve(out / "curve.csv"), load_lattice(out)


# ============================================================================ tie
@pytest.fixture(scope="module")
def tie(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tie")
    scene, summary, curve, lat = _run(TIE_SMALL, tmp / "run", every=100)
    length, width, thick = scene.geometry.box
    e_c, _ = variants.modulus_x(variants.plain_variant(TIE_SMALL))
    e_comp, _ = variants.modulus_x(variants.plain_variant(TIE_SMALL, rebars=True))
    strength = variants.lattice_tensile_strength(TIE_SMALL, [1.0, width, thick], [12, 12, 5], tmp / "plain")
    return {"scene": scene, "summary": summary, "curve": curve, "lat": lat, "out": tmp / "run",
            "E_c": e_c, "E_comp": e_comp, "f_t": strength["f_t"], "A_c": width * thick,
            "A_s": variants.steel_area(scene), "E_s": scene.rebars[0].E, "L_n": variants.layer_length(lat)}


def test_tie_precracking_stiffness_is_the_reinforced_lattice_modulus(tie):
    """F/u before the first break equals E_x A_c / L_n of the homogenized reinforced lattice
    (independent code path: tdem.homogenize). Measured: +0.0 %."""
    c = tie["curve"]
    k0 = c[0, 3] / c[0, 2]
    assert k0 == pytest.approx(tie["E_comp"] * tie["A_c"] / tie["L_n"], rel=0.02)


@pytest.mark.xfail(strict=True, reason="docs/model.md, section 6 (link = \"replace\"): steel beams "
                   "replace the concrete link of the bar particles (2 of 5 layers here); measured "
                   "-37 %; link = \"parallel\" meets it (test above, docs/validation.md)")
def test_tie_precracking_stiffness_vs_transformed_section(tie):
    """The expectation: (E_c A_c + (E_s - E_c) A_s) / L within 10 %."""
    c = tie["curve"]
    k_tr = references.transformed_axial_stiffness(tie["E_c"], tie["A_c"], tie["E_s"], tie["A_s"], tie["L_n"])
    assert c[0, 3] / c[0, 2] == pytest.approx(k_tr, rel=0.10)


def _linked(path: Path, link: str = "parallel", steel: bool = True, kind=None) -> dict:
    d = variants.scene_data(path)
    for bar in d["rebar"]:
        bar["steel"] = steel
        if steel:
            bar["link"] = link
    if kind == "homogenize":
        d.pop("support"), d.pop("load")
        d["analysis"] = {"kind": "homogenize"}
    else:
        d["analysis"]["max_events"] = 1
        d["output"] = {"every": 1, "vtu": False, "render": False}
    return d


def test_parallel_tie_precracking_stiffness_is_the_transformed_section(tmp_path):
    """link = "parallel" (concrete links kept beside the steel beams): k0 = F/u at the first
    event against (E_c A_c + (E_s - E_c) A_s) / L_n within 5 %, E_c homogenized from the tie's
    own concrete lattice (the bar nuclei moved, no steel: measured +1.3 %). Against the E_c of
    the lattice before remeshing the bars add +9.6 %: moving 2 of 5 layers onto straight lines
    stiffens the concrete lattice by 8.8 % here (docs/validation.md)."""
    scene = variants.parse(_linked(TIE_SMALL), TIE_SMALL)
    summary = run_scene(scene, tmp_path)
    curve, lat = read_curve(tmp_path / "curve.csv"), load_lattice(tmp_path)
    assert summary["steel_beams"] == np.count_nonzero(lat.beam_kind == KIND_STEEL) > 0
    k0 = curve[0, 3] / curve[0, 2]
    e_rem, _ = variants.modulus_x(variants.parse(_linked(TIE_SMALL, steel=False, kind="homogenize"), TIE_SMALL))
    e_par, _ = variants.modulus_x(variants.parse(_linked(TIE_SMALL, kind="homogenize"), TIE_SMALL))
    length, width, thick = scene.geometry.box
    a_c, a_s, l_n = width * thick, variants.steel_area(scene), variants.layer_length(lat)
    assert k0 == pytest.approx(e_par * a_c / l_n, rel=0.02)          # same lattice, two code paths
    k_tr = references.transformed_axial_stiffness(e_rem, a_c, scene.rebars[0].E, a_s, l_n)
    assert k0 == pytest.approx(k_tr, rel=0.05)


def test_tie_first_cracking_force_is_the_lattice_capacity(tie):
    """Peak before the first 10 % force drop vs (f_t,lat / E_c) k0 L_n, f_t,lat from a virtual
    tension test of the plain lattice: within 15 % (measured +3.9 %); and below the elastic
    envelope, above the first beam break."""
    c = tie["curve"]
    f = c[:, 3]
    j = metrics.first_jump(f)
    f_cr = f[:j].max()
    k0 = f[0] / c[0, 2]
    capacity = tie["f_t"] / tie["E_c"] * k0 * tie["L_n"]
    assert f_cr == pytest.approx(capacity, rel=0.15)
    assert f[0] < f_cr


def test_tie_post_cracking_stiffness_tends_to_bare_steel(tie):
    """Slope of F(u) over the last 30 % of the run within [0.75, 1.1] E_s A_s / L_n (measured
    0.89), far below the uncracked k0 (measured k0 = 9.5 E_s A_s / L_n)."""
    c = tie["curve"]
    u, f = c[:, 2], c[:, 3]
    late = u >= 0.7 * u[-1]
    slope = np.polyfit(u[late], f[late], 1)[0]
    k_s = tie["E_s"] * tie["A_s"] / tie["L_n"]
    assert 0.75 * k_s < slope < 1.1 * k_s
    assert slope < 0.15 * f[0] / u[0]


def test_tie_steel_never_breaks_and_carries_the_load_past_cracking(tie):
    c, lat = tie["curve"], tie["lat"]
    steel = np.flatnonzero(lat.beam_kind == KIND_STEEL)
    assert not np.any(np.isin(c[:, 4].astype(int), steel))
    assert tie["summary"]["stop_reason"] == "displacement"
    assert c[-1, 3] > c[: metrics.first_jump(c[:, 3]), 3].max()


def test_tie_forms_several_cracks_at_about_the_eurocode_spacing(tie):
    """At 1 mm (0.8 per mille): at least 3 cracks (measured 3, at x = 0.24, 0.59, 1.00 m); their
    largest spacing within [0.6, 1.5] s_r,max = 0.407 m (measured 1.01)."""
    snaps = list(snapshots(tie["out"]))
    xs, ws, _, _ = metrics.axial_cracks(tie["lat"], snaps[-1]["u"], tie["f_t"] / tie["E_c"])
    assert len(xs) >= 3
    assert np.all(ws > 0)
    s_rmax = references.ec2_crack_spacing(0.040, 0.016, tie["A_s"] / (2 * 0.12 * 1.0))
    assert s_rmax == pytest.approx(0.4066, abs=1e-3)
    assert 0.6 * s_rmax < np.diff(np.sort(xs)).max() < 1.5 * s_rmax


# ============================================================================ beam
@pytest.fixture(scope="module")
def beam(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("beam")
    scene, summary, curve, lat = _run(BEAM_SMALL, tmp / "run", every=20)
    length, h, b = scene.geometry.box
    e_c, nu = variants.modulus_x(variants.plain_variant(BEAM_SMALL))
    strength = variants.lattice_tensile_strength(BEAM_SMALL, [0.5, h, b], [6, 6, 3], tmp / "plain")
    return {"scene": scene, "summary": summary, "curve": curve, "lat": lat, "out": tmp / "run",
            "E_c": e_c, "nu": nu, "f_t": strength["f_t"], "span": variants.support_span(scene, lat),
            "h": h, "k0_plain": variants.elastic_stiffness(variants.plain_variant(BEAM_SMALL, kind="keep"))}


def test_beam_plain_lattice_bends_as_a_timoshenko_beam(beam):
    """Same beam without bars: k0 within 20 % of L^3/(48 E I) + L/(4 kappa G A) (measured +11 %
    on this 6-cell-high mesh; +2 % on the full 15-cell mesh)."""
    sec = replace(variants.beam_section(beam["scene"], beam["E_c"], beam["nu"]), bars=())
    assert beam["k0_plain"] == pytest.approx(sec.stiffness(beam["span"]), rel=0.20)


@pytest.mark.xfail(strict=True, reason="docs/model.md, section 6: steel beams replace the concrete "
                   "link of the bar particles (2 of 3 particles of the top and bottom layers on "
                   "this mesh); measured -38 % (full mesh: -5 %)")
def test_beam_reinforced_stiffness_vs_transformed_section(beam):
    """The expectation for the reduced mesh: within 20 % of beam theory, bars included."""
    c = beam["curve"]
    sec = variants.beam_section(beam["scene"], beam["E_c"], beam["nu"])
    assert c[0, 3] / c[0, 2] == pytest.approx(sec.stiffness(beam["span"]), rel=0.20)


def _centroids(beam):
    c = beam["curve"]
    return beam["lat"].beam_centroid[c[:, 4].astype(int)]


def test_beam_first_break_off_the_supports_is_a_bottom_flexural_crack_at_mid_span(beam):
    """The first breaks sit at the support lines (bearing under one row of fixed particles);
    the first one more than 0.3 m from the ends is in the bottom quarter, within L/4 of
    mid-span (measured: event 5, x = 2.53 m, y = 0.007 m), at a force within 25 % of
    P_cr = 4 f_t,lat I_tr / (y_c L) (measured -14 %)."""
    c = beam["curve"]
    cen = _centroids(beam)
    length = beam["scene"].geometry.box[0]
    off = np.minimum(cen[:, 0], length - cen[:, 0]) > 0.3
    k = int(np.flatnonzero(off)[0])
    assert cen[k, 1] < beam["h"] / 4
    assert abs(cen[k, 0] - length / 2) < beam["span"] / 4
    sec = variants.beam_section(beam["scene"], beam["E_c"], beam["nu"])
    assert c[k, 3] == pytest.approx(sec.cracking_load(beam["span"], beam["f_t"]), rel=0.25)


def test_beam_flexural_cracks_grow_upwards(beam):
    """The highest point of the cracks that reach the bottom quarter (mid-span half) rises over the
    snapshots: final height above the first one, and above h/3 at the end."""
    h, lat = beam["h"], beam["lat"]
    length = beam["scene"].geometry.box[0]
    heights = []
    for s in snapshots(beam["out"]):
        cy = lat.beam_centroid[s["beams"]]
        top = 0.0
        for cid in np.unique(s["ids"]):
            m = s["ids"] == cid
            if cy[m, 1].min() < h / 4 and abs(cy[m, 0].mean() - length / 2) < length / 4:
                top = max(top, float(cy[m, 1].max()))
        heights.append(top)
    heights = np.asarray(heights)
    first = heights[heights > 0][0]
    assert heights[-1] > first
    assert heights[-1] > h / 3


def test_beam_steel_never_breaks(beam):
    steel = np.flatnonzero(beam["lat"].beam_kind == KIND_STEEL)
    assert not np.any(np.isin(beam["curve"][:, 4].astype(int), steel))
