"""tdem sweep: per-seed folders equal to plain runs, kill-and-rerun, statistics, bad arguments."""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from helpers import plate, toml_text
from tdem import cli, outdir, sweep
from tdem.run import run_scene
from tdem.scene import load_scene

SEEDS = [1, 2, 3]
_run_seed = sweep.run_seed


def _scene_file(folder: Path, seed: int = 1) -> Path:
    data = plate(cells=(16, 8), seed=seed)
    data["output"] = {"every": 4, "vtu": True, "render": False}
    path = folder / f"plate-{seed}.toml"
    path.write_text(toml_text(data))
    return path


@pytest.fixture(scope="module")
def cluster():
    """The address of a 2-worker LocalCluster made as `tdem sweep --workers 2` makes its own
    (sweep._client), shared by this module's in-process sweeps: each of them would otherwise
    start its workers, and Taichi in each, again. The sweeps that test a cluster of their own
    (a killed client, a killed worker) run `tdem sweep --workers 2` in a process of their own."""
    with sweep._client(2, None) as client:
        yield client.scheduler.address


@pytest.fixture(scope="module")
def swept(tmp_path_factory, cluster):
    """One sweep of 3 seeds on a 2-worker LocalCluster, and 3 plain runs of the scene files
    with ``seed = s`` written out, for reference."""
    tmp = tmp_path_factory.mktemp("sweep")
    scene = _scene_file(tmp)
    res = sweep.run_sweep(scene, SEEDS, tmp / "out", scheduler=cluster, progress=False)
    for s in SEEDS:
        run_scene(load_scene(_scene_file(tmp, s)), tmp / "plain" / f"seed-{s}")
    return scene, res, tmp


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def test_seed_folders_equal_plain_runs(swept):
    """Every file byte-identical to `tdem run` of the scene with seed = s, except the
    checkpoint and summary.json's timings."""
    scene, res, tmp = swept
    assert res.failed == {} and [r["seed"] for r in res.rows] == SEEDS
    curves = []
    for s in SEEDS:
        got, want = _files(tmp / "out" / f"seed-{s}"), _files(tmp / "plain" / f"seed-{s}")
        assert got.keys() == want.keys()
        assert any(k.startswith("vtu/") for k in got)
        for name in got.keys() - {"checkpoint.npz", "summary.json"}:
            assert got[name] == want[name], (s, name)
        sg, sw = (json.loads(d["summary.json"]) for d in (got, want))
        for k in sweep.TIMING_FIELDS:
            sg.pop(k), sw.pop(k)
        assert sg == sw
        curves.append(got["curve.csv"])
    assert len(set(curves)) == 3          # the seeds really differ


def _untimed(path: Path) -> list[dict]:
    """sweep.csv's rows without the timing columns, the only ones a rerun may change."""
    with open(path, newline="") as fh:
        return [{k: v for k, v in r.items() if k not in sweep.TIMING_FIELDS}
                for r in csv.DictReader(fh)]


def test_statistics_against_numpy(swept):
    """sweep.json against numpy on the rows of sweep.csv (sample sd, ddof = 1)."""
    _, _, tmp = swept
    with open(tmp / "out" / "sweep.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    stats = json.loads((tmp / "out" / "sweep.json").read_text())
    assert [int(r["seed"]) for r in rows] == SEEDS
    assert {"peak_force", "events", "cracks", "broken_beams"} <= stats.keys()
    assert "wall_seconds" in rows[0] and "scene" in rows[0]
    assert list(stats) == list(rows[0])                     # every column, in the csv's order
    summary = json.loads((tmp / "out" / f"seed-{SEEDS[0]}" / "summary.json").read_text())
    scalars = {k for k, v in summary.items() if not isinstance(v, (dict, list))}
    assert scalars <= set(rows[0])                          # null fields too: an empty cell
    assert stats["scene"] == stats["stop_reason"] == {"mean": None, "sd": None, "min": None,
                                                      "max": None, "n": 0}
    for key, st in stats.items():
        if not st["n"]:
            assert not all(r[key] and r[key][0] in "-0123456789" for r in rows), key
            continue
        v = np.array([float(r[key]) for r in rows])
        assert st["n"] == 3
        np.testing.assert_allclose([st["mean"], st["sd"], st["min"], st["max"]],
                                   [v.mean(), v.std(ddof=1), v.min(), v.max()], rtol=1e-12)
    peaks = [json.loads((tmp / "out" / f"seed-{s}" / "summary.json").read_text())["peak_force"]
             for s in SEEDS]
    assert [float(r["peak_force"]) for r in rows] == peaks
    assert (tmp / "out" / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_stats_of_one_row_and_mixed_columns():
    st = sweep.sweep_stats([{"seed": 4, "a": 2.5, "b": "x", "c": True, "d": None}])
    none = {"mean": None, "sd": None, "min": None, "max": None, "n": 0}
    assert st == {"seed": {"mean": 4.0, "sd": None, "min": 4.0, "max": 4.0, "n": 1},
                  "a": {"mean": 2.5, "sd": None, "min": 2.5, "max": 2.5, "n": 1},
                  "b": none, "c": none, "d": none}


def test_stats_count_only_the_seeds_that_have_the_field():
    """A field missing from a seed's summary (or null there) is left out of that field's
    statistics, not taken as 0: b over seeds 1 and 3 only (2 and 6: mean 4, sd sqrt(8), n 2), c over seed 2 alone."""
    rows = [{"seed": 1, "a": 1.0, "b": 2.0}, {"seed": 2, "a": 3.0, "c": 5, "b": None}, {"seed": 3, "a": 8.0, "b": 6.0}]
    st = sweep.sweep_stats(rows)
    assert st.keys() == {"seed", "a", "b", "c"}
    assert st["a"] == pytest.approx({"mean": 4.0, "sd": 13.0**0.5, "min": 1.0, "max": 8.0, "n": 3}, rel=1e-15)
    assert st["b"] == pytest.approx({"mean": 4.0, "sd": 8.0**0.5, "min": 2.0, "max": 6.0, "n": 2}, rel=1e-15)
    assert st["c"] == {"mean": 5.0, "sd": None, "min": 5.0, "max": 5.0, "n": 1}


def test_crack_count_is_the_last_recorded_point(tmp_path):
    p = tmp_path / "cracks.csv"
    p.write_text("event,crack,facets\n4,1,1\n4,3,2\n8,1,2\n8,3,2\n8,7,1\n")
    assert sweep.final_crack_count(p) == 3
    p.write_text("event,crack,facets\n")
    assert sweep.final_crack_count(p) == 0


def _children(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _start_sweep(scene: Path, out: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "tdem.cli", "sweep", str(scene), "--seeds", "1-3",
           "--workers", "2", "-o", str(out)]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env=os.environ | {"CI": "1"})


def _wait_for_checkpoint(proc: subprocess.Popen, out: Path, timeout: float = 60.0) -> None:
    t = time.monotonic()
    while not list(out.glob("seed-*/checkpoint.npz")):
        assert proc.poll() is None and time.monotonic() - t < timeout, proc.stderr.read()
        time.sleep(0.005)


def test_client_killed_then_rerun_gives_the_same_sweep(swept, cluster):
    """SIGKILL of the sweep's client mid-run: its workers go too, the rerun resumes and ends with
    the sweep.csv and curves of the uninterrupted sweep."""
    scene, _, tmp = swept
    out = tmp / "killed"
    proc = _start_sweep(scene, out)
    _wait_for_checkpoint(proc, out)
    workers = _children(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert len(list(out.glob("seed-*/summary.json"))) < 3      # it was interrupted
    psutil.wait_procs(workers, timeout=20)
    assert not [w for w in workers if w.is_running() and w.status() != psutil.STATUS_ZOMBIE]
    res = sweep.run_sweep(scene, SEEDS, out, scheduler=cluster, progress=False)
    assert res.failed == {}
    assert _untimed(out / "sweep.csv") == _untimed(tmp / "out" / "sweep.csv")
    for s in SEEDS:
        assert (out / f"seed-{s}" / "curve.csv").read_bytes() == \
            (tmp / "out" / f"seed-{s}" / "curve.csv").read_bytes()
        left = {p.name for p in (out / f"seed-{s}").rglob(".*")} - {outdir.MARKER, outdir.LOCK}
        assert not left                                             # no temporary file left


@pytest.mark.parametrize("sig, status, err_lines", [
    (signal.SIGINT, 130, ["error: interrupted; rerun the same command to resume"]),
    (signal.SIGTERM, 143, [])], ids=["ctrl-c", "sigterm"])
def test_ctrl_c_prints_one_line_and_the_rerun_resumes(swept, cluster, sig, status, err_lines):
    """A Ctrl-C (SIGINT to the whole process group, as a terminal sends it) mid-sweep: exit 130
    and one line on stderr, no worker's traceback; SIGTERM to the group: exit 143 and nothing on
    stderr (multiprocessing's tracker warned of leaked semaphores); the rerun finishes every
    seed. (A plate larger than the module's, so that the sweep is still running when the
    signal comes.)"""
    _, _, tmp = swept
    data = plate(cells=(40, 20), seed=1)
    data["output"] = {"every": 4, "vtu": False, "render": False}
    scene = tmp / "plate-long.toml"
    scene.write_text(toml_text(data))
    out = tmp / f"signal-{int(sig)}"
    cmd = [sys.executable, "-m", "tdem.cli", "sweep", str(scene), "--seeds", "1-3",
           "--workers", "2", "-o", str(out)]
    # SIGINT at its default in the child as a terminal's foreground job has it, whatever this
    # process inherited (a shell starts a background job with SIGINT ignored, and so its children)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=os.environ | {"CI": "1"}, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    _wait_for_checkpoint(proc, out)
    os.killpg(proc.pid, sig)
    _, err = proc.communicate(timeout=120)
    lines = [line for line in err.splitlines() if line.strip()]
    assert proc.returncode == status and lines == err_lines, err
    res = sweep.run_sweep(scene, SEEDS, out, scheduler=cluster, progress=False)
    assert res.failed == {} and sorted(r["seed"] for r in res.rows) == SEEDS


def test_ctrl_c_while_the_cluster_starts_is_not_lost(swept):
    """A Ctrl-C to the process group as the first worker process appears (the cluster still
    starting): held until the cluster is whole, then the sweep exits 130 with its one line, no
    worker's traceback, and no seed has started."""
    scene, _, tmp = swept
    out = tmp / "ctrl-c-at-start"
    cmd = [sys.executable, "-m", "tdem.cli", "sweep", str(scene), "--seeds", "1-3",
           "--workers", "2", "-o", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=os.environ | {"CI": "1"}, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    def spawned() -> bool:
        for child in _children(proc.pid):
            try:
                if "spawn_main" in " ".join(child.cmdline()):
                    return True
            except psutil.Error:        # gone, or not yet readable
                pass
        return False
    t = time.monotonic()
    while not spawned():
        assert proc.poll() is None and time.monotonic() - t < 60, proc.stderr.read()
        time.sleep(0.002)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    lines = [line for line in err.splitlines() if line.strip()]
    assert proc.returncode == 130 and lines == ["error: interrupted; rerun the same command to resume"], err
    assert not list(out.glob("seed-*/curve.csv"))


def test_worker_killed_the_sweep_goes_on(swept):
    """SIGKILL of a worker mid-run: dask restarts it, the seed resumes from its checkpoint, and
    the sweep ends by itself with the uninterrupted sweep's sweep.csv."""
    scene, _, tmp = swept
    out = tmp / "worker-killed"
    proc = _start_sweep(scene, out)
    _wait_for_checkpoint(proc, out)
    spawned = [p for p in _children(proc.pid) if "spawn_main" in " ".join(p.cmdline())]
    spawned[0].send_signal(signal.SIGKILL)
    assert proc.wait(timeout=120) == 0, proc.stderr.read()
    assert _untimed(out / "sweep.csv") == _untimed(tmp / "out" / "sweep.csv")


def test_rerun_of_a_finished_sweep_skips_every_seed(swept):
    scene, _, tmp = swept
    before = {s: (tmp / "out" / f"seed-{s}" / "summary.json").stat().st_mtime_ns for s in SEEDS}
    res = sweep.run_sweep(scene, SEEDS, tmp / "out", workers=1, progress=False)
    assert res.failed == {} and len(res.rows) == 3
    assert before == {s: (tmp / "out" / f"seed-{s}" / "summary.json").stat().st_mtime_ns
                      for s in SEEDS}


def _fails_for_seed_2(scene_path, digest, seed, out, arch):
    """The real task, handed a wrong scene digest for seed 2 (as if the file had changed)."""
    return _run_seed(scene_path, "0" * 64 if seed == 2 else digest, seed, out, arch)


def test_a_failing_seed_is_reported_and_the_others_go_on(swept, cluster, capsys, monkeypatch):
    monkeypatch.setenv("CI", "1")              # no progress lines
    scene, _, tmp = swept
    monkeypatch.setattr(sweep, "run_seed", _fails_for_seed_2)
    code = cli.main(["sweep", str(scene), "--seeds", "1,2", "--scheduler", cluster,
                     "-o", str(tmp / "failing")])
    err = capsys.readouterr().err.splitlines()
    assert code == 2                    # the input changed under the sweep: bad input, not a crash
    assert err == [f"error: seed 2: {scene}: the scene file changed during the sweep"]
    with open(tmp / "failing" / "sweep.csv", newline="") as fh:
        assert [r["seed"] for r in csv.DictReader(fh)] == ["1"]
    assert (tmp / "failing" / "seed-1" / "curve.csv").read_bytes() == \
        (tmp / "out" / "seed-1" / "curve.csv").read_bytes()


def _numerical_failure_for_seed_2(scene_path, digest, seed, out, arch):
    """The real task, except that seed 2 fails as a numerical failure would (not bad input)."""
    if seed == 2:
        return {"seed": seed, "error": "numerical failure: a stand-in"}
    return _run_seed(scene_path, digest, seed, out, arch)


def test_a_seed_failing_inside_tdem_exits_1(swept, cluster, capsys, monkeypatch):
    monkeypatch.setenv("CI", "1")              # no progress lines
    scene, _, tmp = swept
    monkeypatch.setattr(sweep, "run_seed", _numerical_failure_for_seed_2)
    code = cli.main(["sweep", str(scene), "--seeds", "1,2", "--scheduler", cluster,
                     "-o", str(tmp / "numerical")])
    assert code == 1
    assert capsys.readouterr().err.splitlines() == ["error: seed 2: numerical failure: a stand-in"]


@pytest.mark.parametrize("args, message", [
    (["--seeds", "5-3"], "error: command line: --seeds: empty range (A-B needs A <= B), got '5-3'"),
    (["--seeds", ""], "error: command line: --seeds: must be A-B or A,B,C with integers >= 0"),
    (["--seeds", "1,x"], "error: command line: --seeds: must be A-B or A,B,C with integers >= 0"),
    (["--seeds", "2,2"], "error: command line: --seeds: repeats a seed, got '2,2'"),
    (["--seeds", "1-2", "--workers", "0"], "error: command line: argument --workers: must be >= 1"),
    (["--seeds", "1-2", "--workers", "2", "--scheduler", "tcp://127.0.0.1:9"],
     "error: command line: argument --scheduler: not allowed with argument --workers"),
    (["--seeds", "1-2", "--scheduler", "tcp://127.0.0.1:9"],
     "error: command line: --scheduler: no dask scheduler answers"),
])
def test_bad_arguments_exit_2_one_line(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.setattr(sweep, "CONNECT_TIMEOUT", 1.0)
    scene = _scene_file(tmp_path)
    out = tmp_path / "out"
    code = _exit_code(["sweep", str(scene), *args, "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith(message) and err.count("\n") == 1, err
    assert not out.exists()


def test_foreign_or_other_scene_folder_refused(swept, tmp_path, capsys):
    scene, _, tmp = swept
    (tmp_path / "notes.txt").write_text("mine")
    assert cli.main(["sweep", str(scene), "--seeds", "1", "-o", str(tmp_path)]) == 2
    other = _scene_file(tmp_path, seed=7)             # another seed only: the same sweep
    other.write_text(other.read_text().replace("max_events = 200", "max_events = 150"))
    assert cli.main(["sweep", str(other), "--seeds", "1", "-o", str(tmp / "out")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [f"error: {tmp_path}: OUT: not empty and not a tdem sweep folder, got "
                   f"'{tmp_path}'", f"error: {tmp / 'out'}: OUT: holds a sweep of another scene "
                   f"(or the scene file or a file it reads changed), got '{other}'"]


def _exit_code(argv: list[str]) -> int:
    """cli.main's status, also for argparse's errors (which exit through SystemExit)."""
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return exc.code


def test_progress_counts_events_of_running_and_finished_seeds(tmp_path, capsys, monkeypatch):
    """The bar's event count: checkpoints of running seeds, summaries of finished ones."""
    for s, events in ((1, 10), (2, 4)):
        (tmp_path / f"seed-{s}").mkdir()
        np.savez(tmp_path / f"seed-{s}" / "checkpoint.npz", events=np.int64(events))
    with sweep._Progress(tmp_path, [1, 2], show=True) as prog:
        assert prog._events() == 14 and prog.poll_seconds == 1.0
        np.savez(tmp_path / "seed-1" / "checkpoint.npz", events=np.int64(30))
        (tmp_path / "seed-2" / "summary.json").write_text('{"events": 25}')
        prog.done(2)
        assert prog._events() == 55
    err = capsys.readouterr().err
    assert "1/2" in err and "ev/s" in err
    monkeypatch.setenv("CI", "1")
    assert sweep._want_bar(None) is False and sweep._Progress(tmp_path, [1], False).bar is None


def test_missing_scene_exit_2(tmp_path, capsys):
    missing = tmp_path / "none.toml"
    assert cli.main(["sweep", str(missing), "--seeds", "1-2", "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {missing}: cannot read scene file") and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_a_sweep_with_other_seeds_keeps_every_finished_seed(swept, cluster, tmp_path, capsys,
                                                            monkeypatch):
    """A copy of the 3-seed sweep folder swept again with --seeds 1,4: seed 1 is skipped as
    finished, seed 4 runs, and sweep.csv and sweep.json count seeds 1-4 (every finished seed
    folder of the sweep); stderr (not a terminal) says which seed it skipped and what each
    seed gave, stdout the seeds counted and the statistics in engineering units."""
    import shutil
    scene, _, tmp = swept
    out = tmp_path / "more"
    shutil.copytree(tmp / "out", out)
    monkeypatch.delenv("CI", raising=False)
    assert cli.main(["sweep", str(scene), "--seeds", "1,4", "--scheduler", cluster,
                     "-o", str(out)]) == 0
    stdout, err = capsys.readouterr()
    with open(out / "sweep.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["seed"] for r in rows] == ["1", "2", "3", "4"]
    assert json.loads((out / "sweep.json").read_text())["peak_force"]["n"] == 4
    lines = err.splitlines()
    assert lines[0] == "sweep: 2 seeds, 1 to run; finished already, skipped: 1"
    seed4 = json.loads((out / "seed-4" / "summary.json").read_text())
    assert (f"sweep: seed 4 finished: {seed4['events']} events, stop {seed4['stop_reason']}, "
            f"peak {seed4['peak_force'] / 1e3:.4g} kN") in "\n".join(lines)
    printed = stdout.splitlines()
    head = json.loads(printed[0])
    assert head["skipped"] == [1] and head["counted"] == [1, 2, 3, 4] and head["finished"] == 2
    assert printed[1] == f"statistics over the 4 finished seeds in {out}: 1-4"
    peaks = np.array([float(r["peak_force"]) for r in rows]) / 1e3
    assert printed[2] == (f"  peak_force: mean {peaks.mean():.4g} kN, sd {peaks.std(ddof=1):.4g} kN, "
                          f"{peaks.min():.4g} to {peaks.max():.4g} kN (n = 4)")


def test_seed_list_writes_ranges():
    assert sweep.seed_list([9, 1, 2, 3, 5, 6]) == "1-3, 5, 6, 9"
    assert sweep.seed_list([4]) == "4"
