"""Runs that never destroy or corrupt data, in the style of test_errors.py: a bad input
exits 2 with one bounded line naming file, key and value and writes nothing; a fault (SIGKILL,
a damaged or foreign file, a second run) leaves the same bytes as an uninterrupted run.

The numbers in the section comments are the defect classes of docs/reliability.md's table of
the cases in the suite.
"""
from __future__ import annotations

import errno
import fcntl
import json
import re
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from helpers import plate, scene, toml_text
from test_errors import (BASE, ROOT, as_3d_mesh, check_error, error_lines, scene_doc, setv,  # noqa: F401
                         tdem_main, tree_state, with_rebar, write_scene)
from tdem import cli, io, outdir
from tdem.errors import MAX_LINE_CHARS, TdemError
from tdem.run import run_scene
from tdem.scene import load_scene

KILLER = [sys.executable, str(Path(__file__).with_name("killer.py"))]


@pytest.fixture
def tdem_cli(monkeypatch, tmp_path, capfd):
    """tdem.cli.main in-process with Taichi already initialized (conftest): the whole run."""
    monkeypatch.setattr(cli, "init_taichi", lambda arch: None)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("TDEM_DEBUG", raising=False)
    monkeypatch.setenv("CI", "1")

    def run(argv):
        capfd.readouterr()
        rc = cli.main([str(a) for a in argv])
        out, err = capfd.readouterr()
        return rc, out, err
    return run


def small_plate(**output) -> dict:
    """A 16 x 8 plate that breaks through at event 22 (snapshots every 5 events)."""
    data = plate((16, 8))
    data["output"] = {"every": 5, "vtu": False, "render": False, **output}
    return data


def bounded(line: str) -> str:
    assert len(line) <= MAX_LINE_CHARS + len("error: "), len(line)
    assert "\x1b" not in line and "\x00" not in line
    return line


def files_of(folder: Path) -> dict[str, bytes]:
    """relative path -> bytes of every file (links are listed as such)."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_symlink():
            out[str(p.relative_to(folder))] = b"link -> " + os.readlink(p).encode()
        elif p.is_file():
            out[str(p.relative_to(folder))] = p.read_bytes()
    return out


def same_run(a: Path, b: Path) -> None:
    """Every file byte for byte, summary.json apart from its two timing fields."""
    fa, fb = files_of(a), files_of(b)
    assert sorted(fa) == sorted(fb)
    for name in fa:
        if name == "summary.json":
            sa, sb = json.loads(fa[name]), json.loads(fb[name])
            for key in ("wall_seconds", "seconds_per_event", "timers"):
                sa.pop(key), sb.pop(key)
            assert sa == sb
        else:
            assert fa[name] == fb[name], name


# =========================================================================== High
# ---- 1. an existing folder is never destroyed
@pytest.mark.parametrize("content", ["vtu/m.vtu", "notes.txt", "summary.json", "root"])
def test_foreign_out_is_refused(tdem_main, tmp_path, content):
    scene_path = write_scene(tmp_path, BASE)
    out = Path("/") if content == "root" else tmp_path / "out"
    if content != "root":
        (out / content).parent.mkdir(parents=True, exist_ok=True)
        (out / content).write_text("x\n")
    before = tree_state(out) if content != "root" else None
    for flags in ([], ["--overwrite"], ["--resume"]):
        rc, stdout, stderr = tdem_main(["run", scene_path, "-o", out, *flags])
        line = check_error(rc, stdout, stderr, file=out, key="-o", values=[str(out)])
        assert "not a tdem run folder" in line, line
    if before is not None:
        assert tree_state(out) == before


def test_earlier_run_needs_resume_or_overwrite(tdem_main, tmp_path):
    scene_path = write_scene(tmp_path, BASE)
    out = tmp_path / "out"
    run_scene(scene(BASE), out)
    before = tree_state(out)
    rc, stdout, stderr = tdem_main(["run", scene_path, "-o", out])
    line = check_error(rc, stdout, stderr, file=out, key="-o", values=[str(out)])
    assert "--resume" in line and "--overwrite" in line
    rc, stdout, stderr = tdem_main(["run", scene_path, "-o", out, "--resume", "--overwrite"])
    check_error(rc, stdout, stderr, key="--overwrite", dotted=False)
    assert tree_state(out) == before
    assert outdir.folder_state(out) == "finished"


def test_overwrite_removes_only_tdems_files_never_through_links(tmp_path):
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    run_scene(scene(small_plate(vtu=True)), out)
    (out / "notes.txt").write_text("mine\n")
    (out / "vtu" / "mine.vtu").write_text("mine\n")
    elsewhere.mkdir()
    (elsewhere / "snapshot_0000005.npz").write_text("not tdem's\n")
    shutil.rmtree(out / "snapshots")
    (out / "snapshots").symlink_to(elsewhere)
    other = small_plate(vtu=True)
    other["seed"] = 2
    run_scene(scene(other), out, overwrite=True)
    run_scene(scene(other), tmp_path / "fresh")
    assert (out / "notes.txt").read_text() == "mine\n"
    assert (out / "vtu" / "mine.vtu").read_text() == "mine\n"
    assert (elsewhere / "snapshot_0000005.npz").read_text() == "not tdem's\n"
    (out / "notes.txt").unlink()
    (out / "vtu" / "mine.vtu").unlink()
    same_run(out, tmp_path / "fresh")


# ---- 2 and 12. scene names are plain file names
@pytest.mark.parametrize("name", ["..", ".", ".hidden", "a\x00b", "a\\b", " padded", "x" * 101,
                                  "esc\x1b[31mred", "y" * 1_000_000],
                         ids=["dotdot", "dot", "hidden", "nul", "backslash", "padded", "101-chars",
                              "escape", "1-MB"])
def test_scene_name_must_be_a_plain_file_name(tdem_main, tmp_path, name):
    scene_path = write_scene(tmp_path, scene_doc(setv("name", name)))
    before = tree_state(tmp_path)
    rc, stdout, stderr = tdem_main(["run", scene_path])
    line = bounded(check_error(rc, stdout, stderr, file=scene_path, key="name"))
    assert "plain file name" in line
    assert tree_state(tmp_path) == before and not (tmp_path / "out").exists()


# ---- 3 and 15. a kill in any phase, then --resume: the bytes of an uninterrupted run
def test_kill_at_every_phase_then_resume_is_byte_identical(tmp_path):
    """SIGKILL during the event loop (after event 8), during a checkpoint write (half the bytes
    in the temporary file) and during the final write-out (before summary.json, after the last
    checkpoint: the stop reason must survive), each time then --resume. (A fault in the renders:
    test_fault_in_the_write_out_then_resume.)"""
    data = small_plate(vtu=True, render=True)
    path = tmp_path / "scene.toml"
    path.write_text(toml_text(data))
    run_scene(load_scene(path), tmp_path / "full")
    out = tmp_path / "killed"
    env = dict(os.environ, CI="1")
    points = ["step:8", "write:checkpoint.npz:2", "write:summary.json:1"]
    for k, point in enumerate(points):
        argv = ["run", str(path), "-o", str(out)] + (["--resume"] if k else [])
        r = subprocess.run(KILLER + [point] + argv, env=env, capture_output=True, text=True,
                           cwd=ROOT, timeout=120)
        assert r.returncode == -9, (point, r.stderr)
        if point.startswith("write:checkpoint"):
            assert list(out.glob(".checkpoint.npz.*")), "no half-written checkpoint left"
        assert outdir.folder_state(out) == "resumable"
    assert json.loads((out / outdir.MARKER).read_text())["finished"] is False
    r = subprocess.run([sys.executable, "-m", "tdem.cli", "run", str(path), "-o", str(out),
                        "--resume"], env=env, capture_output=True, text=True, cwd=ROOT,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    resumed = json.loads([ln for ln in r.stdout.splitlines() if ln.startswith("{")][0])
    assert resumed["events"] == json.loads((tmp_path / "full" / "summary.json").read_text())["events"]
    same_run(out, tmp_path / "full")
    s = json.loads((out / "summary.json").read_text())     # the earlier processes' time counts
    assert s["wall_seconds"] >= s["seconds_per_event"] * s["events"] > 0


@pytest.mark.parametrize("fault", ["disk-full", "ctrl-c"])
def test_fault_in_the_write_out_then_resume(tdem_cli, tmp_path, monkeypatch, fault):
    """ENOSPC while the final pictures are written (exit 2, one line naming the file), or a
    Ctrl-C before summary.json (exit 130): --resume then completes the write-out only, and every
    file equals the uninterrupted run's."""
    data = small_plate(render=True)
    path = tmp_path / "scene.toml"
    path.write_text(toml_text(data))
    run_scene(load_scene(path), tmp_path / "full")
    original = io.atomic_write

    def faulty(target, content):
        if fault == "disk-full" and Path(target).name == "cracks_final.png":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(target))
        if fault == "ctrl-c" and Path(target).name == "summary.json":
            raise KeyboardInterrupt
        return original(target, content)
    monkeypatch.setattr(io, "atomic_write", faulty)
    out = tmp_path / "out"
    rc, stdout, stderr = tdem_cli(["run", path, "-o", out])
    if fault == "disk-full":
        line = check_error(rc, stdout, stderr, file=out / "renders" / "cracks_final.png")
        assert "No space left on device" in line and "--resume" in line
    else:
        assert rc == 130 and error_lines(stderr) == ["error: interrupted; resume with --resume"]
    assert outdir.folder_state(out) == "resumable" and outdir.holder(out) is None
    monkeypatch.setattr(io, "atomic_write", original)
    rc, stdout, stderr = tdem_cli(["run", path, "-o", out, "--resume"])
    assert rc == 0, stderr
    same_run(out, tmp_path / "full")


def test_a_full_disk_before_the_first_checkpoint_leaves_a_folder_to_run_again(tdem_cli, tmp_path,
                                                                            monkeypatch):
    """ENOSPC in the middle of the first snapshot's VTU file (meshio had written part of it):
    exit 2, one line naming that file and saying to run the command again (there is nothing to
    resume); the partial temporary file goes with the run's other files, so the same command
    then runs and equals a run that never failed."""
    import meshio
    data = small_plate(vtu=True)
    path = tmp_path / "scene.toml"
    path.write_text(toml_text(data))
    run_scene(load_scene(path), tmp_path / "full")
    original = meshio.Mesh.write

    def full_disk(self, target, *args, **kwargs):
        Path(target).write_bytes(b"<?xml partial")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(meshio.Mesh, "write", full_disk)
    out = tmp_path / "out"
    rc, stdout, stderr = tdem_cli(["run", path, "-o", out])
    line = check_error(rc, stdout, stderr, file=out / "vtu" / "particles_0000005.vtu")
    assert "No space left on device" in line and "run the same command again" in line, line
    assert outdir.folder_state(out) in ("missing", "empty"), sorted(p.name for p in out.rglob("*"))
    monkeypatch.setattr(meshio.Mesh, "write", original)
    rc, stdout, stderr = tdem_cli(["run", path, "-o", out])
    assert rc == 0, stderr
    same_run(out, tmp_path / "full")


def test_a_killed_vtu_write_leaves_a_temporary_file_the_next_run_removes(tmp_path):
    data = small_plate(vtu=True)
    out = tmp_path / "o"
    run_scene(scene(data), out, max_events=10)
    stale = out / "vtu" / ".cracks_0000010.vtu.k3x9q2ab"      # what a kill in meshio leaves
    stale.write_bytes(b"<?xml partial")
    run_scene(scene(data), out, overwrite=True, max_events=10)
    assert not stale.exists()


def test_a_resume_that_loses_a_race_names_the_other_run(tmp_path, monkeypatch):
    """A --resume checks the folder, then reads the checkpoint; if another run (an --overwrite)
    took the folder in between and removed it, the resume says that run is writing there, not
    that the checkpoint is damaged."""
    data = small_plate()
    out = tmp_path / "o"
    run_scene(scene(data), out, max_events=10)
    (out / outdir.CHECKPOINT).unlink()
    (out / outdir.CHECKPOINT).write_bytes(b"")          # what the other run left of it
    calls = []

    def holder(folder):
        calls.append(folder)
        return None if len(calls) == 1 else 4242         # free at the check, held at the read
    monkeypatch.setattr(outdir, "holder", holder)
    with pytest.raises(TdemError, match="another tdem run \\(pid 4242\\) is writing"):
        run_scene(scene(data), out, resume=True)


def test_resume_of_a_finished_run_changes_nothing(tmp_path):
    out = tmp_path / "o"
    first = run_scene(scene(small_plate()), out)
    before = tree_state(out)
    again = run_scene(scene(small_plate()), out, resume=True)
    assert again == first and first["events"] > 10 and first["stop_reason"] == "disconnected"
    assert tree_state(out) == before


def test_resume_with_more_events_leaves_no_stale_files(tmp_path):
    """A run stopped by --max-events, then resumed: no picture, snapshot or VTU file of the
    first write-out is left over, and every file equals the uninterrupted run's."""
    data = small_plate(vtu=True, render=True)
    run_scene(scene(data), tmp_path / "full")
    run_scene(scene(data), tmp_path / "part", max_events=12)
    assert (tmp_path / "part" / "renders" / "cracks_12.png").is_file()
    run_scene(scene(data), tmp_path / "part", resume=True)
    same_run(tmp_path / "part", tmp_path / "full")


def test_resume_writes_a_damaged_lattice_file_again(tmp_path):
    """lattice.npz damaged (or gone) in a stopped run's folder: the resume writes it again, and
    the folder equals the uninterrupted run's."""
    data = small_plate()
    run_scene(scene(data), tmp_path / "full")
    for k, damage in enumerate((lambda p: p.write_bytes(os.urandom(500)), lambda p: p.unlink())):
        part = tmp_path / f"part{k}"
        run_scene(scene(data), part, max_events=12)
        damage(part / "lattice.npz")
        run_scene(scene(data), part, resume=True)
        same_run(part, tmp_path / "full")


# =========================================================================== Medium
# ---- 4. two runs never write into one folder at once
def test_second_run_is_refused_naming_the_first(tdem_main, tmp_path):
    scene_path = write_scene(tmp_path, BASE)
    out = tmp_path / "out"
    run_scene(scene(BASE), out)
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import fcntl, os, sys, time
        fd = os.open({str(out / outdir.LOCK)!r}, os.O_RDWR)
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.pwrite(fd, f"{{os.getpid()}}\\n".encode(), 0)
        print("locked", flush=True)
        sys.stdin.read()
        """)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        before = tree_state(out)
        for flags in (["--resume"], ["--overwrite"], []):
            rc, stdout, stderr = tdem_main(["run", scene_path, "-o", out, *flags])
            line = check_error(rc, stdout, stderr, file=out, key="-o", values=[str(out)])
            assert f"pid {holder.pid}" in line, line
        assert tree_state(out) == before
        fd = os.open(out / outdir.LOCK, os.O_RDONLY)
        with pytest.raises(BlockingIOError):
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.close(fd)
    finally:
        holder.communicate("")
    assert outdir.holder(out) is None


# ---- 5. the checkpoint is bound to every input file
def test_resume_after_a_referenced_file_changed_is_refused(tdem_cli, tmp_path):
    import trimesh
    bar = tmp_path / "bar.dxf"
    bar.write_text(trimesh.load_path(np.array([[0.0, 0.05], [0.2, 0.05]])).export(file_type="dxf"))
    scene_path = write_scene(tmp_path, scene_doc(setv("rebar", [{"path": "bar.dxf",
                                                                  "diameter": 0.01}])))
    out = tmp_path / "out"
    rc, _, stderr = tdem_cli(["run", scene_path, "-o", out, "--max-events", "2"])
    assert rc == 0, stderr
    bar.write_text(trimesh.load_path(np.array([[0.0, 0.04], [0.2, 0.04]])).export(file_type="dxf"))
    before = tree_state(out)
    rc, stdout, stderr = tdem_cli(["run", scene_path, "-o", out, "--resume"])
    line = check_error(rc, stdout, stderr, key="--resume", values=[str(out)], dotted=False)
    assert "a file it reads" in line
    assert tree_state(out) == before


def test_digest_binds_the_content_not_the_layout(tmp_path):
    base = load_scene(write_scene(tmp_path, BASE, "a.toml"))
    (tmp_path / "b.toml").write_text("# a comment\n" + toml_text(BASE).replace(" = ", "   =   "))
    other_seed = load_scene(write_scene(tmp_path, scene_doc(setv("seed", 7)), "c.toml"))
    other_e = load_scene(write_scene(tmp_path, scene_doc(setv("concrete.E_b", 41e9)), "d.toml"))
    assert load_scene(tmp_path / "b.toml").digest == base.digest == other_seed.digest
    assert other_seed.seed == 7 and other_e.digest != base.digest


# ---- 6 and 11. a damaged or crafted checkpoint is refused (exit 2), nothing changes
def _broadcast(ck):
    ck["beam_state"] = np.ones(1, dtype=np.int32)        # would mark every beam broken


def _float32(ck):
    ck["rhs"] = ck["rhs"].astype(np.float32)


def _op_out_of_range(ck):
    ck["ops"] = np.array([[0, 10**6]], dtype=np.int64)


def _nan(ck):
    ck["stats"] = np.array([np.nan, 0.0, 0.0, 0.0])


def _missing(ck):
    del ck["labels"]


@pytest.mark.parametrize("mutate,key", [(_broadcast, "beam_state"), (_float32, "rhs"),
                                        (_op_out_of_range, "ops"), (_nan, "stats"),
                                        (_missing, "labels"), ("truncate", None),
                                        ("pickle", None)],
                         ids=["broadcast", "float32", "op-range", "nan", "missing", "truncated",
                              "pickle"])
def test_corrupt_checkpoint_is_refused(tdem_cli, tmp_path, mutate, key):
    scene_path = write_scene(tmp_path, scene_doc(setv("analysis.max_events", 8)))
    out = tmp_path / "out"
    rc, _, stderr = tdem_cli(["run", scene_path, "-o", out, "--max-events", "3"])
    assert rc == 0, stderr
    path = out / outdir.CHECKPOINT
    if mutate == "truncate":
        path.write_bytes(path.read_bytes()[:500])
    elif mutate == "pickle":
        np.savez(path, digest=np.array([object()], dtype=object))
    else:
        ck = io.read_npz(path)
        mutate(ck)
        io.write_npz(path, **ck)
    before = tree_state(out)
    rc, stdout, stderr = tdem_cli(["run", scene_path, "-o", out, "--resume"])
    line = bounded(check_error(rc, stdout, stderr, file=path, key=key))
    assert "corrupt checkpoint" in line or "damaged run file" in line, line
    assert tree_state(out) == before


def test_resume_refuses_a_damaged_reactions_file(tdem_cli, tmp_path):
    """reactions.csv edited into another shape in a stopped run's folder: the resume would carry
    its rows into the new file, so it stops with one line naming the file; nothing changes."""
    scene_path = write_scene(tmp_path, scene_doc(setv("analysis.max_events", 8)))
    out = tmp_path / "out"
    rc, _, stderr = tdem_cli(["run", scene_path, "-o", out, "--max-events", "3"])
    assert rc == 0, stderr
    (out / "reactions.csv").write_text("event,force\n3,1.0\n")
    before = tree_state(out)
    rc, stdout, stderr = tdem_cli(["run", scene_path, "-o", out, "--resume"])
    line = bounded(check_error(rc, stdout, stderr, file=out / "reactions.csv", key=None))
    assert "damaged run file" in line and "its header is not" in line, line
    assert tree_state(out) == before


# ---- 7. memory, calibrate cells, scene file size
def test_too_big_for_memory_is_refused_with_the_estimate(tdem_main, tmp_path):
    doc = scene_doc(setv("dim", 3), setv("geometry.box", [0.2, 0.1, 0.1]),
                    setv("lattice.cells", [400, 400, 400]), setv("support[1].region",
                                                                 {"point": [0.0, 0.0, 0.0]}))
    scene_path = write_scene(tmp_path, doc)
    rc, stdout, stderr = tdem_main(["run", scene_path, "-o", tmp_path / "out"])
    line = check_error(rc, stdout, stderr, file=scene_path, key="lattice.cells",
                       values=["[400, 400, 400]"])
    # 0.4 GB + 64e6 cells x 125 kB x (64e6 / 8000)^(1/3) (the 3D fill's growth): 1.6e5 GB
    assert "1.6e+05 GB" in line, line
    rc, stdout, stderr = tdem_main(["calibrate", "--dim", "3", "--E", "30e9", "--nu", "0.2",
                                    "--cells", "100000"])
    check_error(rc, stdout, stderr, key="--cells", values=["100000"], dotted=False)
    big = tmp_path / "big.toml"
    big.write_text(toml_text(BASE) + "#" * (9 * 2**20) + "\n")
    rc, stdout, stderr = tdem_main(["run", big, "-o", tmp_path / "out"])
    assert "larger than" in check_error(rc, stdout, stderr, file=big)
    fifo = tmp_path / "fifo.toml"                       # would block an open() for reading
    os.mkfifo(fifo)
    rc, stdout, stderr = tdem_main(["run", fifo, "-o", tmp_path / "out"])
    assert "not a regular file" in check_error(rc, stdout, stderr, file=fifo)
    assert not (tmp_path / "out").exists()


# ---- 8. a run whose results become meaningless stops and says so
def test_runaway_run_stops_with_a_clear_reason(tdem_cli, tmp_path):
    """tie2d at (50, 5) without its stop_displacement: once the concrete has cracked through, the
    next event would need millions of metres (1 over a round-off-sized strain: the exact number
    is the machine's, not the scene's). The run stops before it, the files up to it stand;
    nothing is wrong inside tdem (the bar carries the load, nothing is left to break within
    small strains), so it exits 0 with one warning line naming that displacement and the limit,
    10 % of the 1 m tie."""
    text = (ROOT / "scenes" / "tie2d.toml").read_text().replace("cells = [100, 10]",
                                                                "cells = [50, 5]")
    text = "\n".join(ln for ln in text.splitlines() if not ln.startswith("stop_displacement"))
    scene_path = tmp_path / "tie.toml"
    scene_path.write_text(text.replace("every = 50", "every = 50\nvtu = false\nrender = false"))
    out = tmp_path / "out"
    rc, stdout, stderr = tdem_cli(["run", scene_path, "-o", out])
    assert rc == 0
    lines = error_lines(stderr)
    assert len(lines) == 1 and lines[0].startswith("warning: "), stderr
    found = re.search(r"event (\d+) needs a displacement of ([0-9.e+-]+) m, .*\(limit ([0-9.e+-]+) m\)",
                      lines[0])
    assert found, lines[0]
    assert float(found.group(3)) == pytest.approx(0.1)
    assert float(found.group(2)) > 1e3 * float(found.group(3))       # far beyond: not a small step
    summary = json.loads((out / "summary.json").read_text())
    assert int(found.group(1)) == summary["events"] + 1               # the event it refused
    assert summary["stop_reason"] == "displacement_limit"
    curve = io.read_curve(out / "curve.csv")
    assert len(curve) == summary["events"] > 100 and np.all(np.isfinite(curve))
    assert curve[:, 2].max() <= 0.1 * 1.0              # 10 % of the 1 m tie
    assert outdir.folder_state(out) == "finished"


def test_ill_conditioned_run_stops_with_a_clear_reason(tdem_cli, tmp_path, monkeypatch):
    """A fault: from event 6 on, every solve (also after a fresh factorization) leaves a 3 %
    residual. The run stops after event 5 with stop_reason ill_conditioned and exit 1."""
    from tdem import prediction
    original = prediction.Predictor._solve_once

    def drifting(self):
        u, f, res = original(self)
        return u, f, (0.03 if self.state.events >= 5 else res)
    monkeypatch.setattr(prediction.Predictor, "_solve_once", drifting)
    scene_path = write_scene(tmp_path, scene_doc(setv("analysis.max_events", 20)))
    rc, stdout, stderr = tdem_cli(["run", scene_path, "-o", tmp_path / "out"])
    assert rc == 1 and len(error_lines(stderr)) == 1 and "ill_conditioned" in stderr, stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["stop_reason"] == "ill_conditioned" and summary["events"] == 5
    assert summary["max_residual"] == 0.03
    assert len(io.read_curve(tmp_path / "out" / "curve.csv")) == 5


# =========================================================================== Low
# ---- 9. supports that barely hold the specimen
def test_nearly_free_supports_are_refused(tdem_cli, tmp_path):
    """ux held only on a line of bar particles (all at y = 0.05), uy at one corner: the rotation
    about the point of the line above that corner is held by nothing but round-off."""
    doc = scene_doc(setv("lattice.cells", [16, 8]),
                    with_rebar(points=[[0.0, 0.05], [0.2, 0.05]], steel=False),
                    setv("support", [{"region": {"box": [[0.0, 0.0499], [0.2, 0.0501]]},
                                      "fix": ["ux"]},
                                     {"region": {"point": [0.0, 0.0]}, "fix": ["uy"]}]),
                    setv("load", [{"region": {"point": [0.2, 0.1]},
                                   "displacement": {"uy": 1e-5}}]))
    scene_path = write_scene(tmp_path, doc)
    rc, stdout, stderr = tdem_cli(["run", scene_path, "-o", tmp_path / "out"])
    line = check_error(rc, stdout, stderr, file=scene_path, key="support", values=["ux"])
    assert "barely hold" in line
    assert not (tmp_path / "out").exists()
    (tmp_path / "empty").mkdir()                     # a folder the user made stays, empty
    rc, stdout, stderr = tdem_cli(["run", scene_path, "-o", tmp_path / "empty"])
    check_error(rc, stdout, stderr, file=scene_path, key="support")
    assert list((tmp_path / "empty").iterdir()) == []


# ---- 10, 13, 14, 16, 17, 18, 20: bad inputs refused before anything runs
def deep(doc_text: str) -> str:
    return doc_text + "deep = " + "[" * 900 + "]" * 900 + "\n"


IN_PROCESS = [
    # 13: unbounded values and escape bytes; 14: strings as coordinates
    ("escape-key", scene_doc(setv("bad\x1bkey", 1)), None, ["1"]),
    ("huge-value", scene_doc(setv("concrete.Eb", "z" * 1_000_000)), "concrete.Eb", ["characters"]),
    ("string-coordinates", scene_doc(with_rebar(points=[["0.0", "0.05"], ["0.2", "0.05"]])),
     "rebar[0].points", ["'0.0'"]),
    # 16: a homogenization that cannot be measured
    ("homogenize-1-cell", scene_doc(setv("analysis", {"kind": "homogenize"}),
                                    setv("lattice.cells", [1, 5])), "lattice.cells", ["[1, 5]"]),
    # 17: plausible ranges
    ("E_b-1e300", scene_doc(setv("concrete.E_b", 1e300)), "concrete.E_b", ["1e+300"]),
    ("E_b-1e-300", scene_doc(setv("concrete.E_b", 1e-300)), "concrete.E_b", ["1e-300"]),
    ("eps_cr-1e-300", scene_doc(setv("concrete.eps_cr", 1e-300)), "concrete.eps_cr", ["1e-300"]),
    ("theta_cr-1e300", scene_doc(setv("concrete.theta_cr", 1e300)), "concrete.theta_cr",
     ["1e+300"]),
    ("alpha-1e300", scene_doc(setv("concrete.alpha", 1e300)), "concrete.alpha", ["1e+300"]),
    ("box-1e-300", scene_doc(setv("geometry.box", [1e-300, 0.1])), "geometry.box", ["1e-300"]),
    ("thickness-1e300", scene_doc(setv("geometry.thickness", 1e300)), "geometry.thickness",
     ["1e+300"]),
    ("diameter-1e300", scene_doc(with_rebar(diameter=1e300)), "rebar[0].diameter", ["1e+300"]),
    ("bar-E-1e-300", scene_doc(with_rebar(E=1e-300)), "rebar[0].E", ["1e-300"]),
    ("displacement-1e-300", scene_doc(setv("load[0].displacement", {"ux": 1e-300})),
     "load[0].displacement.ux", ["1e-300"]),
    ("stop_displacement-1e300", scene_doc(setv("analysis.stop_displacement", 1e300)),
     "analysis.stop_displacement", ["1e+300"]),
    ("residual_tol-0.5", scene_doc(setv("analysis.residual_tol", 0.5)), "analysis.residual_tol",
     ["0.5"]),
    # 20: referenced files stay inside the scene's folder
    ("bar-path-absolute", scene_doc(setv("rebar", [{"path": "/etc/passwd", "diameter": 0.01}])),
     "rebar[0].path", ["/etc/passwd"]),
    ("bar-path-parent", scene_doc(setv("rebar", [{"path": "../bar.dxf", "diameter": 0.01}])),
     "rebar[0].path", ["../bar.dxf"]),
    ("mesh-parent", scene_doc(as_3d_mesh("../closed.stl")), "geometry.mesh", ["../closed.stl"]),
]


@pytest.mark.parametrize("doc,key,values", [pytest.param(*c[1:], id=c[0]) for c in IN_PROCESS])
def test_bad_input_is_refused(tdem_main, tmp_path, doc, key, values):
    folder = tmp_path / "scenes"
    folder.mkdir()
    (tmp_path / "bar.dxf").write_text("0\nEOF\n")
    (tmp_path / "closed.stl").write_text("solid x\nendsolid x\n")
    scene_path = write_scene(folder, doc)
    before = tree_state(tmp_path)
    rc, stdout, stderr = tdem_main(["run", scene_path, "-o", tmp_path / "out"])
    bounded(check_error(rc, stdout, stderr, file=scene_path, key=key, values=values))
    assert tree_state(tmp_path) == before


def test_deep_nesting_is_refused(tdem_main, tmp_path):                        # 10
    scene_path = tmp_path / "deep.toml"
    scene_path.write_text(deep(toml_text(BASE)))
    rc, stdout, stderr = tdem_main(["run", scene_path, "-o", tmp_path / "out"])
    assert "nested too deeply" in check_error(rc, stdout, stderr, file=scene_path)


def test_external_files_need_the_flag(tdem_main, tmp_path):                   # 20
    folder = tmp_path / "scenes"
    folder.mkdir()
    import trimesh
    (tmp_path / "bar.dxf").write_text(
        trimesh.load_path(np.array([[0.0, 0.05], [0.2, 0.05]])).export(file_type="dxf"))
    scene_path = write_scene(folder, scene_doc(setv("rebar", [{"path": "../bar.dxf",
                                                                "diameter": 0.01}])))
    with pytest.raises(pytest.fail.Exception, match="reached ti.init"):
        tdem_main(["run", scene_path, "-o", tmp_path / "out", "--allow-external-files"])


def test_3d_dxf_path_is_not_flattened(tdem_main, tmp_path):                   # 14
    (tmp_path / "bar.dxf").write_text("0\nSECTION\n2\nENTITIES\n0\nLINE\n8\n0\n10\n0.0\n20\n0.05\n"
                                      "30\n0.0\n11\n0.2\n21\n0.05\n31\n0.03\n0\nENDSEC\n0\nEOF\n")
    scene_path = write_scene(tmp_path, scene_doc(setv("rebar", [{"path": "bar.dxf",
                                                                  "diameter": 0.01}])))
    rc, stdout, stderr = tdem_main(["run", scene_path, "-o", tmp_path / "out"])
    line = check_error(rc, stdout, stderr, file=scene_path, key="rebar[0].path",
                       values=["bar.dxf"])
    assert "non-zero z" in line


def test_homogenize_mesh_error_names_the_file(tdem_main, tmp_path):           # 13
    (tmp_path / "closed.stl").write_text("solid x\nendsolid x\n")
    doc = scene_doc(as_3d_mesh("closed.stl"), setv("analysis", {"kind": "homogenize"}))
    scene_path = write_scene(tmp_path, doc)
    rc, stdout, stderr = tdem_main(["run", scene_path, "-o", tmp_path / "out"])
    check_error(rc, stdout, stderr, file=scene_path, key="geometry.mesh", values=["closed.stl"])


def test_non_finite_results_are_never_written(tdem_main, tmp_path):           # 16
    rc, stdout, stderr = tdem_main(["calibrate", "--dim", "2", "--E", "1e308", "--nu", "0.2"])
    check_error(rc, stdout, stderr, key="--E", values=["1e+308"], dotted=False)
    rc, stdout, stderr = tdem_main(["calibrate", "--dim", "2", "--E", "3e10", "--nu", "0.2",
                                    "--cells", "1"])                  # 13: named the file "calibrate"
    check_error(rc, stdout, stderr, file="command line", key="--cells", values=["1"])
    from tdem.errors import NumericalError
    with pytest.raises(NumericalError, match="E_x"):
        io.write_json(tmp_path / "summary.json", {"E_x": float("nan"), "nu_x": 0.2})
    assert not (tmp_path / "summary.json").exists() and list(tmp_path.iterdir()) == []


def test_non_finite_homogenization_leaves_nothing(tdem_cli, tmp_path, monkeypatch):  # 16
    """A fault: the homogenization returns a NaN. Exit 1, one line, no OUT."""
    from tdem import homogenize
    monkeypatch.setattr(homogenize, "homogenize",
                        lambda model, solid, fields=None: {"E_x": float("nan"), "E_y": 1.0, "nu_x": 0.2,
                                                           "nu_y": 0.2})
    scene_path = write_scene(tmp_path, scene_doc(setv("analysis", {"kind": "homogenize"})))
    rc, stdout, stderr = tdem_cli(["run", scene_path, "-o", tmp_path / "out"])
    lines = error_lines(stderr)
    assert rc == 1 and len(lines) == 1 and "non-finite result E_x" in lines[0], stderr
    assert not (tmp_path / "out").exists()


def test_bad_log_level_is_refused(tdem_main, tmp_path, monkeypatch):          # 18
    monkeypatch.setenv("TDEM_LOG", "nonsense")
    rc, stdout, stderr = tdem_main(["run", write_scene(tmp_path, BASE), "-o", tmp_path / "out"])
    check_error(rc, stdout, stderr, file="environment", key="TDEM_LOG", values=["nonsense"])
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", ["abc", "3", "0"])
def test_bad_solver_threads_are_refused(tdem_main, tmp_path, monkeypatch, value):
    monkeypatch.setenv("TDEM_SOLVER_THREADS", value)
    rc, stdout, stderr = tdem_main(["run", write_scene(tmp_path, BASE), "-o", tmp_path / "out"])
    check_error(rc, stdout, stderr, file="environment", key="TDEM_SOLVER_THREADS", values=[value])
    assert not (tmp_path / "out").exists()


# ---- 11. unusable output paths and damaged run files
def test_unusable_out_and_damaged_run_files(tdem_main, tmp_path):
    scene_path = write_scene(tmp_path, BASE)
    (tmp_path / "afile").write_text("x\n")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    for out in (tmp_path / "afile", tmp_path / "afile" / "sub", f"{tmp_path}/nul\x00byte",
                tmp_path / ("n" * 300), tmp_path / "dangling"):
        before = tree_state(tmp_path)
        rc, stdout, stderr = tdem_main(["run", scene_path, "-o", out])
        bounded(check_error(rc, stdout, stderr, key="-o", dotted=False))
        assert tree_state(tmp_path) == before
    out = tmp_path / "run"
    run_scene(scene(small_plate()), out)
    marker = (out / outdir.MARKER).read_bytes()
    (out / outdir.MARKER).write_text("garbage\n")       # a marker tdem did not write: named so
    rc, stdout, stderr = tdem_main(["run", scene_path, "-o", out, "--resume"])
    line = check_error(rc, stdout, stderr, key="-o", dotted=False)
    assert f"its {outdir.MARKER} is not one tdem wrote" in line, line
    (out / outdir.MARKER).write_bytes(marker)
    (out / "lattice.npz").write_bytes(b"PK\x03\x04 not a zip")
    rc, stdout, stderr = tdem_main(["render", out])
    check_error(rc, stdout, stderr, file=out / "lattice.npz")


# ---- 19. a symbolic link in tdem's place is never followed
def test_resume_refuses_a_symlinked_vtu_folder(tdem_main, tmp_path):
    scene_path = write_scene(tmp_path, scene_doc(setv("output", {"vtu": True, "render": False,
                                                                 "every": 2})))
    out, theirs = tmp_path / "out", tmp_path / "theirs"
    run_scene(load_scene(scene_path), out, max_events=3)
    theirs.mkdir()
    (theirs / "particles_0000099.vtu").write_text("theirs\n")
    shutil.rmtree(out / "vtu")
    (out / "vtu").symlink_to(theirs)
    before = tree_state(tmp_path)
    rc, stdout, stderr = tdem_main(["run", scene_path, "-o", out, "--resume"])
    check_error(rc, stdout, stderr, file=out / "vtu", key="--resume", values=[str(theirs)])
    assert tree_state(tmp_path) == before
    (out / "renders").symlink_to(theirs)               # tdem render neither
    before = tree_state(tmp_path)
    rc, stdout, stderr = tdem_main(["render", out])
    check_error(rc, stdout, stderr, file=out / "renders", key="OUT", values=[str(theirs)])
    assert tree_state(tmp_path) == before
    assert (theirs / "particles_0000099.vtu").read_text() == "theirs\n"


# ---- where a run ends: the load path cut, the target displacement, a load that breaks nothing
PLATE_20 = """name = "{name}"
dim = 2
[geometry]
box = [0.2, 0.1]
thickness = 0.1
[lattice]
cells = [20, 10]
randomness = {randomness}
[concrete]
E_b = 40e9
alpha = 0.85
eps_cr = 1.2e-4
theta_cr = 8.0e-4
{rebar}
[[support]]
region = "x_min"
fix = {fix}
[[support]]
region = {second}
fix = ["uy"]
[[load]]
region = "x_max"
displacement = {{ ux = {ux} }}
[analysis]
max_events = 2000
{stop}
[output]
vtu = false
render = false
"""


def _plate_20(tmp_path, name, randomness=1.0, rebar="", fix='["ux"]', second='"x_max"', ux="1.0e-5",
              stop=""):
    path = tmp_path / f"{name}.toml"
    path.write_text(PLATE_20.format(name=name, randomness=randomness, rebar=rebar, fix=fix,
                                    second=second, ux=ux, stop=stop))
    return path


@pytest.mark.parametrize("second", ['"x_max"', '{ point = [0.2, 0.1] }'])
def test_a_piece_held_only_across_its_load_is_broken_off(tdem_cli, tmp_path, second):
    """A uy support on the loaded face (or on one loaded particle) does not hold the piece
    against the ux load: once the crack cuts it off (event 26), it moves rigidly and carries no
    force, so the run ends there as broken through (it used to go on with the piece alone as
    the load path, and stop on the 10 % displacement limit: the next event needed 1e8 m)."""
    scene = _plate_20(tmp_path, "cut", second=second)
    rc, stdout, stderr = tdem_cli(["run", scene, "-o", tmp_path / "out"])
    assert rc == 0 and error_lines(stderr) == [], stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["stop_reason"] in ("disconnected", "local_failure") and s["events"] < 60
    curve = io.read_curve(tmp_path / "out" / "curve.csv")
    assert curve[:, 2].max() < 1e-3


def test_the_target_displacement_comes_before_a_runaway_event(tdem_cli, tmp_path):
    """A bar tie whose concrete has cracked through: the next event would need 4.7e5 m, far
    past stop_displacement = 0.01 m: the run ends at its target (exit 0, "displacement")."""
    bar = "[[rebar]]\npoints = [[0.0, 0.05], [0.2, 0.05]]\ndiameter = 0.008"
    scene = _plate_20(tmp_path, "target", rebar=bar, second="{ point = [0.0, 0.0] }",
                      stop="stop_displacement = 0.01")
    rc, stdout, stderr = tdem_cli(["run", scene, "-o", tmp_path / "out"])
    assert rc == 0 and error_lines(stderr) == [], stderr
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["stop_reason"] == "displacement" and s["events"] > 100
    assert io.read_curve(tmp_path / "out" / "curve.csv")[:, 2].max() < 0.01


def test_a_load_that_breaks_no_beam_is_named(tdem_cli, tmp_path):
    """Compression of a regular grid clamped at x_min: no beam reaches its criterion (the first
    event would need 6.7e9 m), which is the load's doing, not the supports'."""
    scene = _plate_20(tmp_path, "squeeze", randomness=0.0, fix='["ux", "uy", "rz"]',
                      second='{ point = [0.0, 0.0] }', ux="-1.0e-5")
    rc, stdout, stderr = tdem_cli(["run", scene, "-o", tmp_path / "out"])
    line = check_error(rc, stdout, stderr, file=scene, key="load", values=["x_max: ux=-1e-05"])
    assert "breaks no beam" in line and not (tmp_path / "out").exists()


@pytest.mark.parametrize("flag", [[], ["--resume"], ["--overwrite"]])
def test_a_run_killed_while_writing_its_first_marker_leaves_a_usable_folder(tmp_path, tdem_cli, flag):
    """Killed between taking the folder's lock and renaming its first marker into place, a run
    leaves only the lock and the marker's temporary file: no run yet. The same command, with
    --resume or --overwrite too, starts the run there, cleans the temporary file, and gives the
    run that was never interrupted."""
    path = write_scene(tmp_path, small_plate())
    assert tdem_cli(["run", path, "-o", tmp_path / "whole"])[0] == 0
    out = tmp_path / "killed"
    out.mkdir()
    (out / outdir.LOCK).write_text("")
    (out / f".{outdir.MARKER}.k3x9_q2a").write_text('{"tdem": "run fol')
    rc, _, err = tdem_cli(["run", path, "-o", out, *flag])
    assert rc == 0, err
    assert not list(out.glob(f".{outdir.MARKER}.*"))
    assert (out / "curve.csv").read_bytes() == (tmp_path / "whole" / "curve.csv").read_bytes()


def test_a_resume_below_the_events_already_made_is_refused(tmp_path, tdem_cli):
    """A run killed past event 8 cannot be resumed to --max-events 8: its checkpoint holds
    the state of a later event and a resume never goes back. The command exits 2 naming
    --max-events and leaves the folder as it was; the plain --resume then ends as the run never
    interrupted, and a --max-events at or past the checkpoint's event continues it."""
    path = tmp_path / "scene.toml"
    path.write_text(toml_text(small_plate()))
    run_scene(load_scene(path), tmp_path / "full")
    out = tmp_path / "killed"
    r = subprocess.run(KILLER + ["step:17", "run", str(path), "-o", str(out)], env=dict(os.environ, CI="1"),
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == -9, r.stderr
    at = int(np.load(out / outdir.CHECKPOINT)["events"])
    assert 8 < at < 17
    before = tree_state(out)
    rc, _, err = tdem_cli(["run", path, "-o", out, "--resume", "--max-events", "8"])
    assert rc == 2 and err.strip() == (f"error: {out}: --max-events: the run in this folder is at event {at}, "
                                       "past the limit: a resume cannot go back (replace the run with "
                                       "--overwrite), got 8")
    assert tree_state(out) == before
    rc, _, err = tdem_cli(["run", path, "-o", out, "--resume", "--max-events", str(at)])
    assert rc == 0, err
    assert json.loads((out / "summary.json").read_text())["events"] == at
    rc, _, err = tdem_cli(["run", path, "-o", out, "--resume"])
    assert rc == 0, err
    assert (out / "curve.csv").read_bytes() == (tmp_path / "full" / "curve.csv").read_bytes()


# ---- 20. nearly regular lattices: sliver facets many decades weaker than the rest
def _near_regular(dim: int, randomness: float) -> dict:
    """A bar of concrete (E_b 40 GPa, eps_cr 1.2e-4) pulled along x: its hand peak is
    E_b eps_cr A (2D 0.2 x 0.1 x 0.1 m: 48 kN; 3D 0.1 x 0.05 x 0.05 m: 12 kN)."""
    box, cells = ([0.2, 0.1], [20, 10]) if dim == 2 else ([0.1, 0.05, 0.05], [10, 5, 5])
    supports = [{"region": "x_min", "fix": ["ux"]}]
    if dim == 2:
        supports.append({"region": {"point": [0.0, 0.0]}, "fix": ["uy"]})
    else:
        supports += [{"region": {"point": [0.0, 0.0, 0.0]}, "fix": ["uy", "uz"]},
                     {"region": {"point": [0.0, 0.05, 0.0]}, "fix": ["uz"]},
                     {"region": {"point": [0.0, 0.0, 0.05]}, "fix": ["uy"]}]
    doc = {"name": "near-regular", "dim": dim, "seed": 1,
           "geometry": {"box": box, **({"thickness": 0.1} if dim == 2 else {})},
           "lattice": {"cells": cells, "randomness": randomness},
           "concrete": {"E_b": 40e9, "alpha": 0.85, "eps_cr": 1.2e-4, "theta_cr": 8e-4},
           "support": supports, "load": [{"region": "x_max", "displacement": {"ux": 1e-5}}],
           "analysis": {"max_events": 300},
           "output": {"every": 50, "vtu": False, "render": False}}
    return doc


# where round-off takes a lattice this near singular differs from machine to machine (a downdate
# that loses definiteness, refactorized; a K not definite afresh; the last beam's break): any of
# these honest stops, each after the hand peak, never a wrong force or a NaN
NEAR_SINGULAR_STOPS = ("displacement_limit", "disconnected", "ill_conditioned")


@pytest.mark.parametrize("dim, randomness", [(2, 2e-6), (3, 1e-9)], ids=["2D", "3D"])
def test_a_nearly_regular_lattice_reaches_its_hand_peak(tmp_path, dim, randomness):
    """Randomness near 0 leaves sliver facets between diagonal neighbours, their beams many
    decades weaker than the rest: the run reaches the hand peak and stops with one of the stops
    round-off may lead to (a downdate whose pivot goes non-positive is refactorized and the run
    goes on; a K not positive definite afresh stops it as ill_conditioned), its summary and
    curve holding the same events."""
    summary = run_scene(scene(_near_regular(dim, randomness)), tmp_path / "o")
    hand = 48e3 if dim == 2 else 12e3
    assert summary["stop_reason"] in NEAR_SINGULAR_STOPS, summary["stop_reason"]
    assert summary["peak_force"] == pytest.approx(hand, rel=1e-5)
    assert summary["events"] == len(io.read_curve(tmp_path / "o" / "curve.csv")) > 5
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["events"] == summary["events"]


def test_a_matrix_not_definite_afresh_stops_the_run_with_its_events(tmp_path, monkeypatch):
    """A downdate that loses definiteness (made to, at the 6th update) and a fresh factorization
    of K after it that is not positive definite either (made to): the run stops as
    ill_conditioned without counting that event, its summary and curve holding the events
    before it, the same as the run stopped there by --max-events."""
    from tdem import solver
    original = solver.Factor.downdate
    calls = []

    def failing(self, rows, c, delta=None):
        original(self, rows, c, delta)
        calls.append(1)
        if len(calls) == 6:
            raise solver.NotPositiveDefinite("a pivot went non-positive (made to)")

    refactor, made = solver.Factor.refactor, []

    def not_definite(self, k_ff):                       # the set-up's factorization as it is
        made.append(1)
        if len(made) > 1:
            raise solver.NotPositiveDefinite("not positive definite (made to)")
        refactor(self, k_ff)
    monkeypatch.setattr(solver.Factor, "downdate", failing)
    monkeypatch.setattr(solver.Factor, "refactor", not_definite)
    data = small_plate()
    summary = run_scene(scene(data), tmp_path / "o")
    assert summary["stop_reason"] == "ill_conditioned", summary["stop_reason"]
    assert "not positive definite" in summary["stop_detail"]
    events = summary["events"]
    assert 0 < events < 22 and len(io.read_curve(tmp_path / "o" / "curve.csv")) == events
    assert len(calls) == 6 and len(made) == 2
    monkeypatch.setattr(solver.Factor, "downdate", original)
    monkeypatch.setattr(solver.Factor, "refactor", refactor)
    ref = run_scene(scene(data), tmp_path / "ref", max_events=events)
    assert ref["events"] == events
    assert (tmp_path / "o" / "curve.csv").read_bytes() == (tmp_path / "ref" / "curve.csv").read_bytes()


def test_a_refactorization_after_a_failed_downdate_resumes_bitwise(tmp_path, monkeypatch):
    """A downdate that reports its pivot non-positive (here one made to, at the 6th update)
    is followed by a fresh factorization logged after the break: a run stopped after it and
    resumed (where no downdate fails) equals the run never stopped, to the byte."""
    from tdem import solver
    original = solver.Factor.downdate
    calls = []

    def failing(self, rows, c, delta=None):
        original(self, rows, c, delta)                 # the change made, then the pivot fails
        calls.append(1)
        if len(calls) == 6:
            raise solver.NotPositiveDefinite("a pivot went non-positive (made to)")
    data = small_plate()
    monkeypatch.setattr(solver.Factor, "downdate", failing)
    full = run_scene(scene(data), tmp_path / "full")
    assert full["refactorizations"] >= 1 and len(calls) > 6
    calls.clear()
    run_scene(scene(data), tmp_path / "part", max_events=10)
    monkeypatch.setattr(solver.Factor, "downdate", original)
    run_scene(scene(data), tmp_path / "part", resume=True)
    same_run(tmp_path / "part", tmp_path / "full")


# ---- 21. the drift monitor at any size
def _tiny_plate(every: int = 0) -> dict:
    """A 0.1 mm plate of 40 x 40 cells (beams of 2.5 um) pulled along x, 60 events."""
    size = 1e-4
    return {"name": "tiny", "dim": 2, "seed": 1,
            "geometry": {"box": [size, size], "thickness": size},
            "lattice": {"cells": [40, 40], "randomness": 1.0},
            "concrete": {"E_b": 40e9, "alpha": 0.85, "eps_cr": 1.2e-4, "theta_cr": 8e-4},
            "support": [{"region": "x_min", "fix": ["ux"]},
                        {"region": {"point": [0.0, 0.0]}, "fix": ["uy"]}],
            "load": [{"region": "x_max", "displacement": {"ux": size * 1e-5}}],
            "analysis": {"max_events": 60, "refactor_every": every},
            "output": {"every": 100, "vtu": False, "render": False}}


def test_the_drift_monitor_sees_a_small_specimens_moments(tmp_path, monkeypatch):
    """The residual weighs the moments by 1 / the mean beam length: on a 0.1 mm plate the
    downdated run refactorizes where it drifts and its load factors stay within 1e-6 of a run
    refactorized at every event. With unweighted moments (the forces' units mixed with N m of
    beams 2.5 um long) the same run saw no drift and its load factors moved by 2.6 %."""
    from tdem import prediction

    def load_factors(name, **kw):
        run_scene(scene(_tiny_plate(**kw)), tmp_path / name)
        return io.read_curve(tmp_path / name / "curve.csv")
    ref = load_factors("every-event", every=1)
    got = load_factors("monitored")
    assert np.array_equal(got[:, 4], ref[:, 4])                     # the same beams, in order
    assert np.max(np.abs(got[:, 1] - ref[:, 1]) / ref[:, 1]) < 1e-6
    monkeypatch.setattr(prediction, "residual_weights",
                        lambda model, nd: np.ones(model.lattice.particle_count * nd))
    old = load_factors("unweighted")
    n = min(len(old), len(ref))
    assert np.max(np.abs(old[:n, 1] - ref[:n, 1]) / ref[:n, 1]) > 1e-3
