"""The cache of finished virtual tests (tdem.testcache): a killed `tdem calibrate` resumes and
gives the result of a run that was never interrupted; a changed environment misses the cache."""
import json

import numpy as np
import pytest

from tdem import testcache

ARGV = ["calibrate", "--dim", "2", "--E", "32e9", "--nu", "0.2", "--ft", "2.6e6", "--fc", "30e6",
        "--cells", "5", "--seeds", "1"]


class Counted:
    """tdem.material.run_strength counted, raising KeyboardInterrupt (a kill) at call ``stop``."""

    def __init__(self, stop=None):
        from tdem import material
        self.real, self.calls, self.stop = material.run_strength, 0, stop

    def __call__(self, *args, **kwargs):
        self.calls += 1
        if self.calls == self.stop:
            raise KeyboardInterrupt
        return self.real(*args, **kwargs)


def _result(out: str, cached: int | None = None) -> dict:
    """The JSON of a fit less its cost (``seconds``, ``cached_tests``: the fields that differ
    between a resumed fit and a whole one), ``cached_tests`` checked when given."""
    result = json.loads(out)
    result.pop("seconds")
    got = result.pop("cached_tests")
    assert cached is None or got == cached, (got, cached)
    return result


def test_round_trip_is_exact(tmp_path):
    """Floats (0.1, inf, numpy scalars), strings, dicts and arrays come back bit for bit."""
    rows = np.array([[0.1, 1 / 3, np.pi, -0.0, 1e-300]] * 3)
    result = {"peak": np.float64(0.1), "inf": float("inf"), "n": np.int64(7), "reason": "x",
              "timers": {"solve": 1 / 7}, "rows": rows, "index": np.arange(4, dtype=np.int32)}
    with testcache.caching(tmp_path):
        first = testcache.cached("t", {"a": 0.1}, lambda: result)
        again = testcache.cached("t", {"a": 0.1}, lambda: pytest.fail("computed again"))
    assert first is result
    assert again["peak"] == 0.1 and again["inf"] == float("inf") and again["n"] == 7
    assert again["reason"] == "x" and again["timers"] == {"solve": 1 / 7}
    assert again["rows"].dtype == rows.dtype and again["rows"].tobytes() == rows.tobytes()
    assert again["index"].dtype == np.int32 and list(again["index"]) == [0, 1, 2, 3]


def test_reads_add_what_the_tests_had_cost(tmp_path):
    with testcache.caching(tmp_path) as reads:
        testcache.cached("t", {"a": 1}, lambda: {"x": sum(range(10 ** 6))})
        assert reads.tests == 0
        again = testcache.cached("t", {"a": 1}, lambda: pytest.fail("computed again"))
    assert again == {"x": sum(range(10 ** 6))}
    assert reads.tests == 1 and 0 < reads.cpu_seconds < 10 and 0 < reads.seconds < 10


def test_the_environment_holds_the_sources_that_run_a_test_and_no_other():
    """The import closure of the lattice, the model and the test loops: the solver, the kernels,
    every law and the shim are in it; the fits and the command line, which only drive tests, not."""
    names = {str(p.relative_to(p.parents[1] if p.parent.name == "laws" else p.parent))
             for p in testcache.test_sources()}
    for inside in ("lattice.py", "model.py", "material.py", "fracture_test.py", "prediction.py",
                   "solver.py", "kernels.py", "beams.py", "platens.py", "traction.py",
                   "laws/__init__.py", "laws/strain.py", "laws/sawtooth.py", "laws/traction.py",
                   "_cholmod.c"):
        assert inside in names, inside
    for outside in ("calibrate.py", "traction_fit.py", "cli.py", "testcache.py", "run.py", "sweep.py"):
        assert outside not in names, outside


def test_key_tells_apart_floats_one_ulp_apart(tmp_path):
    a = testcache.digest("t", {"x": 0.1})
    assert a == testcache.digest("t", {"x": 0.1})
    assert a != testcache.digest("t", {"x": np.nextafter(0.1, 1.0)})
    assert a != testcache.digest("t", {"x": np.array([0.1])})
    assert testcache.digest("t", {"x": np.array([0.1])}) != testcache.digest(
        "t", {"x": np.array([0.1], dtype=np.float32)})


def test_killed_calibrate_resumes_to_the_uninterrupted_result(tdem_cli, tmp_path, monkeypatch):
    """A fit killed at its 4th strength test, rerun: the 3 finished tests are read, not run, and
    the output equals that of a fit that was never interrupted (run with --no-cache)."""
    from tdem import material
    whole = Counted()
    monkeypatch.setattr(material, "run_strength", whole)
    rc, out, err = tdem_cli(ARGV + ["--no-cache"])
    assert rc == 0, err
    expected, total = _result(out, cached=0), whole.calls
    assert total > 6                # the elastic fit, the ratio's root find, the final tests

    cache = tmp_path / "cache"
    killed = Counted(stop=4)
    monkeypatch.setattr(material, "run_strength", killed)
    rc, out, err = tdem_cli(ARGV + ["--cache", cache])
    assert rc == 130 and out == "" and "interrupted; rerun the same command to resume" in err
    assert len(list(cache.glob("strength-*.npz"))) == 3

    resumed = Counted()
    monkeypatch.setattr(material, "run_strength", resumed)
    rc, out, err = tdem_cli(ARGV + ["--cache", cache])
    assert rc == 0, err
    assert _result(out, cached=3) == expected
    assert resumed.calls == total - 3

    # a third run reads every test; a changed source (the environment's digest) reads none
    again = Counted()
    monkeypatch.setattr(material, "run_strength", again)
    assert _result(tdem_cli(ARGV + ["--cache", cache])[1], cached=total) == expected
    assert again.calls == 0
    monkeypatch.setattr(testcache, "environment", lambda: "another tdem")
    assert _result(tdem_cli(ARGV + ["--cache", cache])[1], cached=0) == expected
    assert again.calls == total


def test_cache_that_cannot_be_made_warns_and_computes(tdem_cli, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    rc, out, err = tdem_cli(ARGV + ["--cache", blocker / "cache"])
    assert rc == 0, err
    assert "warning: the virtual tests are not cached: " in err and "--cache DIR" in err
    assert _result(out)["E_b"] > 0
