"""Bearing plates ([[plate]]): beams with both ends in the region are elastic steel, unbroken."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tdem.scene import parse_scene

from helpers import CONCRETE, assert_same_run, punch_beam, scene
from tdem.errors import TdemError
from tdem.model import build_model, plate_beams
from tdem.prediction import Predictor
from tdem.run import prepare

LOAD_BOX = [[0.27, 0.11], [0.33, 0.12]]       # the top layer over 60 mm at mid-span
PLATE_BOX = [[0.27, 0.10], [0.33, 0.12]]      # the plate: that layer and the one below


def beam2d(plate: bool) -> dict:
    """A 0.6 m x 0.12 m beam in three-point bending, one 10 mm bar 20 mm above the soffit,
    loaded on one top layer."""
    doc = {"name": "beam", "dim": 2, "seed": 3,
           "geometry": {"box": [0.6, 0.12], "thickness": 0.1},
           "lattice": {"cells": [60, 12]}, "concrete": dict(CONCRETE),
           "rebar": [{"points": [[0.0, 0.02], [0.6, 0.02]], "diameter": 0.01}],
           "support": [{"region": {"box": [[0.0, 0.0], [0.02, 0.01]]}, "fix": ["ux", "uy"]},
                       {"region": {"box": [[0.58, 0.0], [0.6, 0.01]]}, "fix": ["uy"]}],
           "load": [{"region": {"box": LOAD_BOX}, "displacement": {"uy": -1e-4}}],
           "analysis": {"max_events": 400},
           "output": {"every": 1000, "vtu": False, "render": False}}
    if plate:
        doc["plate"] = [{"region": {"box": PLATE_BOX}}]
    return doc


def test_plate_beams_are_steel_sections_that_never_break():
    p = prepare(scene(beam2d(True)))
    plain = build_model(p.lattice, p.scene.concrete, p.scene.rebars)
    inside = plate_beams(p.lattice, p.scene.plates[0])
    assert inside.sum() >= 5
    np.testing.assert_allclose(p.model.ea[inside], plain.ea[inside] * 200e9 / CONCRETE["E_b"], rtol=1e-15)
    np.testing.assert_allclose(p.model.ei[inside], plain.ei[inside] * 200e9 / CONCRETE["E_b"], rtol=1e-15)
    assert np.all(p.model.inv_eps_cr[inside] == 0) and np.all(p.model.inv_theta_cr[inside] == 0)
    assert np.array_equal(p.model.ea[~inside], plain.ea[~inside])


def _default_doc() -> dict:
    """The former default scene (tests/helpers.punch_beam): driven on one top layer."""
    return punch_beam()


def test_a_plate_on_one_layer_keeps_every_loaded_particle_attached_through_peak():
    """The punch beam (tests/helpers.punch_beam) is driven on one top layer. Without a plate a block
    holding every loaded particle is punched out (the run stops 'disconnected'); with a plate over
    that layer and the one below, every loaded particle stays in the live part through the peak and
    to the stop."""
    def run(plate):
        doc = _default_doc()
        if plate:
            doc["plate"] = [{"region": {"box": [[0.45, 0.18], [0.55, 0.2]]}}]
        p = prepare(parse_scene(doc, Path("default.toml")))
        pred = Predictor(p.model, p.dofmap)
        loaded, detached = p.dofmap.load_particles, False
        while pred.state.events < 1500:
            ev = pred.step()
            detached |= ev.disconnected or not set(pred.state.labels[loaded]) <= pred.state.live
            if ev.disconnected or ev.displacement >= 2e-3:
                break
        return detached, ev.disconnected
    assert run(False) == (True, True)
    assert run(True) == (False, False)


@pytest.mark.parametrize("plate, key", [
    ({"region": {"point": [0.3, 0.12]}}, "plate[0].region"),
    ({"region": {"box": LOAD_BOX}, "E": -1.0}, "plate[0].E"),
    ({"region": {"box": LOAD_BOX}, "thickness": 1.0}, "plate[0].thickness"),
    ({"region": {"box": [[0.3, 0.05], [0.3, 0.05]]}}, "plate[0].region"),
])
def test_bad_plates_are_refused(plate, key):
    doc = beam2d(False)
    doc["plate"] = [plate]
    with pytest.raises(TdemError, match=key.replace(".", r"\.").replace("[", r"\[").replace("]", r"\]")):
        prepare(scene(doc))


def test_the_punch_out_is_reported_as_a_local_failure_at_the_load(tmp_path):
    """The punch beam without a plate: the 50-particle block cut out under the load is a
    local failure of load[0], not a member failure; a plate broken through in tension is."""
    from helpers import plate as tension_plate
    from tdem.run import run_scene
    doc = _default_doc()
    doc["output"] = {"every": 1000, "vtu": False, "render": False}
    s = run_scene(parse_scene(doc, Path("default.toml")), tmp_path / "default")
    assert s["stop_reason"] == "local_failure"
    assert s["local_failure"]["region"] == "load[0]"
    assert 10 <= s["local_failure"]["particles"] < 0.1 * s["particles"]
    t = run_scene(scene(tension_plate((16, 8))), tmp_path / "tension")
    assert t["stop_reason"] == "disconnected" and "local_failure" not in t


def test_a_local_failure_survives_a_resume(tmp_path):
    """Stopped at event 300 and resumed: the punch beam still ends in its local failure, with
    the same region and curve as the uninterrupted run."""
    from tdem.run import run_scene
    doc = _default_doc()
    doc["output"] = {"every": 100, "vtu": False, "render": False}
    sc = parse_scene(doc, Path("default.toml"))
    full = run_scene(sc, tmp_path / "full")
    run_scene(sc, tmp_path / "part", max_events=300)
    part = run_scene(sc, tmp_path / "part", resume=True)
    assert part["local_failure"] == full["local_failure"] and part["stop_reason"] == "local_failure"
    assert (tmp_path / "part" / "curve.csv").read_bytes() == (tmp_path / "full" / "curve.csv").read_bytes()
    assert_same_run(tmp_path / "full", tmp_path / "part")
