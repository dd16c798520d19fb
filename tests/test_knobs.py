"""Stability under the speed knobs (docs/speed-vs-error.md, section 5).

Each knob at its extreme on the report's small case ``tie2d-test`` (scenes/tie2d.toml at cells
(50, 5), 250 particles, stopped at 1 mm): batch_tolerance 5e-2, residual_tol 1e-6 and 3e-14,
refactor_every 1, criterion inverse-P. The exact run's residual never exceeds 1.7e-13 on this
case, so residual_tol 1e-6 and 1e-12 (the report's extremes) never refactorize here: the run at
1e-6 is checked to be the exact run byte for byte, and 3e-14, below the drift, stands for the
tight extreme (4 refactorizations, then a floor of 1.6e-13 is taken). Checked: no NaN anywhere in curve.csv, the summary or the
final solution; max_residual below the residual tolerance in force; the curve against the exact
run within the error the report measured on this very case, times a safety margin.

The error metrics are the report's (tdem.metrics, used by tools/bench/speed_vs_error.py): peak = envelope at the stop
displacement, envelope L2 = relative L2 of the running-max envelope on a common displacement grid,
work = external work along the saw-tooth path to the stop, Jaccard of the broken-beam sets at the
stop displacement.
"""
from __future__ import annotations

import math
import shutil
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from helpers import bar3d, scene
from tdem.metrics import compare, drift, finite_run
from tdem.results import read_run
from tdem.run import run_scene
from tdem.scene import load_scene
from tdem.studies.variants import knob, quiet

ROOT = Path(__file__).resolve().parents[1]
TEST_CELLS = (50, 5)              # tie2d at half density (docs/speed-vs-error.md: tie2d-test)

# Bounds: (measured on tie2d-test in docs/speed-vs-error.md) -> (bound asserted here).
# batch_tolerance = 5e-2: peak 1.89 %, envelope L2 2.67 %, work 0.83 %, Jaccard(stop) 0.850,
# 153 solves for 275 beams (exact: 257 for 257)      -> margin ~2x on the errors
BATCH = {"peak": 0.04, "envelope_l2": 0.055, "work": 0.02, "jaccard_stop_min": 0.75}
# batch_tolerance = 1e-3 on this case: peak 3.2e-3 %, envelope L2 0.02 %, work 2.2e-3 %,
# Jaccard 1.000, 11 crack systems as exact -> the report's "under 1 % here" claim itself (the
# report finds 1e-3 over 1 % on tie2d and the 3D tie, in the crack pattern and the 3D peak)
BATCH_OK = {"peak": 0.01, "envelope_l2": 0.01, "work": 0.01, "jaccard_stop_min": 0.99}
# criterion inverse-P: peak 44.8 %, envelope L2 47.4 %, work 41.9 % -> bound 60 % (a large but
# stated error: inverse-P is not an approximation of exact, see the report, section 2)
INVERSE_P = {"peak": 0.60, "envelope_l2": 0.60, "work": 0.60}
# refactorization (residual_tol 3e-14, refactor_every 1 against the default): the same
# beam at every event; load-factor drift 2.5e-9, u1 drift 1.5e-8, envelope 4e-10 at most
DRIFT = {"lambda": 1e-7, "u1": 1e-6, "envelope_l2": 1e-7}


def small_case(**analysis):
    sc = quiet(load_scene(ROOT / "scenes" / "tie2d.toml"))
    sc = replace(sc, name="tie2d-test", lattice=replace(sc.lattice, cells=TEST_CELLS))
    return knob(sc, **analysis) if analysis else sc


def run(sc, out: Path, fraction: float = 0.5) -> dict:
    """A fresh run into ``out``, read back for the metrics (cracks reaching ``fraction`` of the
    section count, as in the report)."""
    shutil.rmtree(out, ignore_errors=True)
    t, c = time.perf_counter(), time.process_time()
    run_scene(sc, out)
    return read_run(out, sc, fraction, time.perf_counter() - t, time.process_time() - c)


VARIANTS = {
    "exact": {},
    "batch-5e-2": {"batch_tolerance": 5e-2},
    "batch-1e-3": {"batch_tolerance": 1e-3},
    "tol-1e-6": {"residual_tol": 1e-6},
    "tol-3e-14": {"residual_tol": 3e-14},
    "every-1": {"refactor_every": 1},
    "inverse-P": {"criterion": "inverse-P"},
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Each variant run once, lazily."""
    base = tmp_path_factory.mktemp("knobs")
    cache = {}

    def get(name):
        if name not in cache:
            sc = small_case(**VARIANTS[name])
            cache[name] = (sc, run(sc, base / name, 0.5))
        return cache[name]
    return get


# the residuals of this case's solves, fresh or downdated, stay below this (round-off: about 1e-13)
ROUND_OFF = 1e-12


def check_stable(sc, r):
    """No NaN; the residual under the tolerance or, where the tolerance is below round-off (3e-14:
    each fresh factorization's residual becomes the floor, the latest one kept, so twice the last
    floor does not bound an earlier residual), under round-off; the run to its displacement."""
    assert finite_run(r), "NaN or inf in curve.csv, summary or u1"
    s = r["summary"]
    tol = max(sc.analysis.residual_tol, 2 * s["residual_floor"], ROUND_OFF)
    assert s["max_residual"] < tol, (s["max_residual"], tol)
    assert s["residual_floor"] < 1e-12
    assert s["broken_beams"] >= s["events"] > 0
    assert s["stop_reason"] == "displacement"
    assert np.all(r["curve"][:, 3] > 0) and np.all(r["curve"][:, 1] > 0)


@pytest.mark.parametrize("name", list(VARIANTS))
def test_knob_extreme_is_stable(runs, name):
    sc, r = runs(name)
    check_stable(sc, r)


def test_batch_extreme_within_stated_error(runs):
    _, ex = runs("exact")
    sc, r = runs("batch-5e-2")
    c = compare(r, ex)
    assert c["peak"] <= BATCH["peak"], c["peak"]
    assert c["envelope_l2"] <= BATCH["envelope_l2"], c["envelope_l2"]
    assert c["work"] <= BATCH["work"], c["work"]
    assert c["jaccard_stop"] >= BATCH["jaccard_stop_min"], c["jaccard_stop"]
    # what it buys: fewer solves than beams broken, fewer than the exact run's
    assert r["summary"]["events"] < ex["summary"]["events"]
    assert r["summary"]["broken_beams"] > r["summary"]["events"]
    # one event may break several beams, all recorded at the event's load
    be = r["broken_event"]
    counts = np.bincount(be[be > 0])
    assert counts.max() > 1


def test_batch_small_delta_under_one_percent_on_this_case(runs):
    _, ex = runs("exact")
    _, r = runs("batch-1e-3")
    c = compare(r, ex)
    for k in ("peak", "envelope_l2", "work"):
        assert c[k] < BATCH_OK[k], (k, c[k])
    assert c["jaccard_stop"] >= BATCH_OK["jaccard_stop_min"]
    assert c["cracks"] == c["cracks_ref"]


def test_inverse_p_within_stated_error(runs):
    _, ex = runs("exact")
    _, r = runs("inverse-P")
    c = compare(r, ex)
    for k, bound in INVERSE_P.items():
        assert c[k] <= bound, (k, c[k])


def test_loose_tolerance_never_refactorizes_here(runs):
    """residual_tol 1e-6 is above every residual of this case (1.7e-13): the exact run, byte
    for byte, with no refactorization."""
    _, ex = runs("exact")
    _, r = runs("tol-1e-6")
    assert r["summary"]["refactorizations"] == 0
    np.testing.assert_array_equal(r["curve"], ex["curve"])


@pytest.mark.parametrize("name", ["tol-3e-14", "every-1"])
def test_refactor_policy_does_not_drift(runs, name):
    _, ex = runs("exact")
    sc, r = runs(name)
    assert r["summary"]["refactorizations"] > 0
    assert not np.array_equal(r["curve"], ex["curve"])      # the refactorizations changed bits
    d = drift(r, ex)
    assert d["first_different_event"] == 0 and d["same_length"]
    assert d["lambda_max_rel"] <= DRIFT["lambda"], d["lambda_max_rel"]
    assert d["u1_rel"] <= DRIFT["u1"], d["u1_rel"]
    assert d["envelope_l2"] <= DRIFT["envelope_l2"], d["envelope_l2"]
    if name == "every-1":
        assert r["summary"]["refactorizations"] == r["summary"]["events"] - 1


@pytest.mark.parametrize("analysis", [{"batch_tolerance": 5e-2}, {"criterion": "inverse-P"},
                                      {"refactor_every": 1}, {"residual_tol": 1e-6}])
def test_knob_extreme_is_stable_in_3d(tmp_path, analysis):
    """A 3D bar to break-through (fragments, disconnection) at each extreme: no NaN, the
    residual under the tolerance."""
    sc = scene(bar3d((8, 3, 3), max_events=400, **analysis))
    r = run(sc, tmp_path / "out")
    assert finite_run(r)
    assert r["summary"]["max_residual"] < sc.analysis.residual_tol
    assert r["summary"]["stop_reason"] in ("disconnected", "max_events")
    assert math.isfinite(r["summary"]["peak_force"]) and r["summary"]["peak_force"] > 0
