"""Inputs that try to break tdem: each one exits 2 with one line naming the file or flag, the key
and the value (docs/user-guide.md, "Exit status and errors"), writes nothing, or is made to work.

Most cases call ``tdem.cli.main`` in this process; a subprocess only where the exit status of
the real executable, or a resource limit of its own, is what is tested.
"""
from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import plate, toml_text
from tdem import cli

ROOT = Path(__file__).resolve().parents[1]
_EXE = ROOT / ".venv" / "bin" / "tdem"
TDEM = [str(_EXE)] if _EXE.exists() else [sys.executable, "-m", "tdem.cli"]
CALIBRATE = ["calibrate", "--dim", "2", "--E", "30e9", "--nu", "0.2", "--ft", "3e6", "--fc", "3e7",
             "--cells", "4", "--seeds", "1"]


@pytest.fixture(autouse=True)
def _quiet_progress(monkeypatch):
    """The command line as the executable's tests run it: CI set, so no progress output."""
    monkeypatch.setenv("CI", "1")


def main(argv, capfd) -> tuple[int, str, str]:
    """cli.main in this process: (exit status, stdout, stderr)."""
    capfd.readouterr()
    try:
        rc = cli.main([str(a) for a in argv])
    except SystemExit as exc:
        rc = exc.code
    out, err = capfd.readouterr()
    return rc, out, err


def one_error(rc: int, err: str, *fragments: str) -> str:
    """Exit status 2 and exactly one ``error:`` line on stderr holding every fragment."""
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("[Taichi]")]
    assert rc == 2, f"exit status {rc}, want 2\n{err}"
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    for f in fragments:
        assert f in lines[0], f"{f!r} not in {lines[0]!r}"
    return lines[0]


def run_exe(argv, timeout=120, extra_env=None, **kwargs) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("TDEM_DEBUG", "TDEM_LOG")}
    env["CI"] = "1"
    env.update(extra_env or {})
    return subprocess.run(TDEM + [str(a) for a in argv], capture_output=True, text=True, cwd=ROOT,
                          env=env, timeout=timeout, **kwargs)


def plate_scene(folder: Path, name: str = "plate.toml", **changes) -> Path:
    data = plate(cells=(8, 4))
    data["analysis"]["max_events"] = 5
    data["output"] = {"every": 4, "vtu": False, "render": False}
    data.update(changes)
    path = folder / name
    path.write_text(toml_text(data))
    return path


# ----------------------------------------------------------------------------- calibrate -o
def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


def _device(path: Path) -> Path:
    """A character device like /dev/null (1, 3), made in the test's folder (root only)."""
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except (PermissionError, AttributeError):
        pytest.skip("making a device node needs root")
    return path


def _link(path: Path) -> Path:
    (path.parent / "target.toml").write_text("# the link's target\n")
    path.symlink_to("target.toml")
    return path


def _users_file(path: Path) -> Path:
    path.write_text('name = "my scene"\n[concrete]\nE_b = 1e9\n')
    return path


@pytest.mark.parametrize("make, flags, message", [
    (_users_file, [], "exists and is not an earlier tdem calibrate output: replace it with --overwrite"),
    (_link, [], "is a symbolic link"),
    (_link, ["--overwrite"], "is a symbolic link"),
    (_fifo, ["--overwrite"], "is not a regular file"),
    (_device, ["--overwrite"], "is not a regular file"),
], ids=["users-file", "symlink", "symlink-overwrite", "fifo", "device"])
def test_calibrate_out_refuses_what_is_not_its_own_output(tmp_path, capfd, make, flags, message):
    """-o never replaces a file it did not write (unless --overwrite), never a link, never
    anything but a regular file: one line, exit 2, before any work, everything left as it was."""
    target = make(tmp_path / "concrete.toml")
    before = {p.name: (os.lstat(p).st_mode, p.read_bytes() if p.is_file() and not p.is_symlink()
                       else None) for p in tmp_path.iterdir()}
    rc, out, err = main(CALIBRATE + ["-o", target, *flags], capfd)
    one_error(rc, err, "command line: -o: ", message, f"got '{target}'")
    assert out == ""
    after = {p.name: (os.lstat(p).st_mode, p.read_bytes() if p.is_file() and not p.is_symlink()
                      else None) for p in tmp_path.iterdir()}
    assert after == before


@pytest.mark.parametrize("path, message", [
    ("missing/concrete.toml", "folder does not exist"),
    ("a_file/concrete.toml", "folder does not exist"),
])
def test_calibrate_out_in_a_missing_folder(tmp_path, capfd, monkeypatch, path, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_file").write_text("")
    rc, out, err = main(CALIBRATE + ["-o", path], capfd)
    one_error(rc, err, "command line: -o: ", message, path.split("/")[0])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_calibrate_out_replaces_its_own_output_atomically(tmp_path, capfd):
    """An earlier calibrate output is replaced without --overwrite, a user's file with it; the
    file is replaced (a hard link to the old one keeps the old bytes), no temporary file stays."""
    out = tmp_path / "concrete.toml"
    rc, _, err = main(CALIBRATE + ["-o", out], capfd)
    assert rc == 0, err
    first = out.read_text()
    assert first.startswith("# tdem calibrate --dim 2 ") and "\n[concrete]\n" in first
    os.link(out, tmp_path / "old.toml")
    rc, _, err = main(CALIBRATE[:-1] + ["2", "-o", out], capfd)          # seeds 1..2
    assert rc == 0, err
    assert (tmp_path / "old.toml").read_text() == first != out.read_text()
    _users_file(tmp_path / "mine.toml")
    rc, _, err = main(CALIBRATE + ["-o", tmp_path / "mine.toml", "--overwrite"], capfd)
    assert rc == 0, err
    assert (tmp_path / "mine.toml").read_text().startswith("# tdem calibrate ")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["concrete.toml", "mine.toml", "old.toml"]


# ----------------------------------------------------------------------------- sweep --scheduler
@pytest.fixture
def http_port():
    """A plain HTTP server on a free port of 127.0.0.1: it accepts TCP connections and waits
    for a request line that dask's handshake never sends."""
    import http.server
    import threading

    class Quiet(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args):         # stderr holds tdem's line only
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server.server_address[1]
    server.shutdown()
    server.server_close()


def _sweep_in_thread(argv, capfd, limit: float) -> tuple[int, str]:
    """cli.main in a daemon thread, so that a hang fails the test instead of stopping it."""
    import threading
    result = {}
    thread = threading.Thread(target=lambda: result.update(rc=cli.main(argv)), daemon=True)
    capfd.readouterr()
    thread.start()
    thread.join(limit)
    assert not thread.is_alive(), f"tdem {' '.join(argv)} still waits after {limit} s"
    return result["rc"], capfd.readouterr().err


def test_sweep_scheduler_that_does_not_speak_dask(tmp_path, capfd, monkeypatch, http_port):
    from tdem import sweep
    monkeypatch.setattr(sweep, "CONNECT_TIMEOUT", 1.0)
    address = f"tcp://127.0.0.1:{http_port}"
    out = tmp_path / "out"
    argv = ["sweep", str(plate_scene(tmp_path)), "--seeds", "1-2", "--scheduler", address,
            "-o", str(out)]
    rc, err = _sweep_in_thread(argv, capfd, 20.0)
    one_error(rc, err, "command line: --scheduler: no dask scheduler answers within 1 s",
              f"got '{address}'")
    assert not out.exists()


@pytest.mark.parametrize("address, message", [
    ("tls://127.0.0.1:1", "the tls scheme needs certificates"),
    ("ucx://127.0.0.1:1", "dask cannot connect"),
    ("nope://127.0.0.1:1", "unknown address scheme"),
])
def test_sweep_scheduler_scheme_dask_cannot_use(tmp_path, capfd, address, message):
    out = tmp_path / "out"
    rc, _, err = main(["sweep", plate_scene(tmp_path), "--seeds", "1-2", "--scheduler", address,
                       "-o", out], capfd)
    one_error(rc, err, "command line: --scheduler: ", message, f"got '{address}'")
    assert not out.exists()


# ----------------------------------------------------------------------------- paths
@pytest.mark.parametrize("out, message", [
    ("a_file/sub", "cannot create the output folder"),
    ("/proc/self/tdem-sweep", "cannot create the output folder"),
], ids=["under-a-file", "proc"])
def test_sweep_out_that_cannot_be_made(tmp_path, capfd, monkeypatch, out, message):
    """Refused before a cluster starts, with -o and the path."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_file").write_text("")
    rc, _, err = main(["sweep", plate_scene(tmp_path), "--seeds", "1-2", "-o", out], capfd)
    one_error(rc, err, f"{out}: -o: {message}", f"got '{out}'")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "plate.toml"]


def test_sweep_out_on_a_file_system_that_refuses_it(tmp_path, capfd):
    """/proc passes the access test for root, then refuses the folder: still exit 2."""
    if not os.access("/proc", os.W_OK):
        pytest.skip("/proc is refused by the access test already")
    rc, _, err = main(["sweep", plate_scene(tmp_path), "--seeds", "1", "--workers", "1",
                       "-o", "/proc/tdem-sweep"], capfd)
    one_error(rc, err, "/proc/tdem-sweep: -o: cannot create the sweep folder")


def test_mesh_path_in_a_loop_of_links(tmp_path, capfd):
    (tmp_path / "a.stl").symlink_to("b.stl")
    (tmp_path / "b.stl").symlink_to("a.stl")
    data = plate(cells=(4, 2))
    data.update(dim=3, geometry={"mesh": "a.stl"}, lattice={"cells": [4, 2, 2]},
                support=[{"region": "x_min", "fix": ["ux", "uy", "uz"]}])
    scene = tmp_path / "mesh.toml"
    scene.write_text(toml_text(data))
    rc, _, err = main(["run", scene, "-o", tmp_path / "out"], capfd)
    one_error(rc, err, f"{scene}: geometry.mesh: cannot resolve the path", "got 'a.stl'")
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- small lattices
@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("cells, randomness", [([2, 2], 0.0), ([2, 3], 0.0), ([2, 2], 1.0)])
def test_homogenize_two_cells_deep(tmp_path, capfd, cells, randomness):
    """Two grid layers along an axis of a regular grid: every beam between them is axial, no
    free dof is loaded (a zero right-hand side, whose solve is exact at rest). The grid's
    modulus is E_b with nu = 0; the random 2 x 2 lattice runs too."""
    import json
    data = {"name": "small", "dim": 2, "geometry": {"box": [0.1, 0.1]},
            "lattice": {"cells": cells, "randomness": randomness},
            "concrete": {"E_b": 40e9, "alpha": 0.85, "eps_cr": 1.2e-4, "theta_cr": 8e-4},
            "analysis": {"kind": "homogenize"}, "output": {"render": False}}
    scene = tmp_path / "small.toml"
    scene.write_text(toml_text(data))
    rc, _, err = main(["run", scene, "-o", tmp_path / "out"], capfd)
    assert rc == 0, err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["max_residual"] < 1e-10
    if randomness == 0.0:
        for a in "xy":
            assert summary[f"E_{a}"] == pytest.approx(40e9, rel=1e-12)
            assert summary[f"nu_{a}"] == pytest.approx(0.0, abs=1e-12)


# ----------------------------------------------------------------------------- sweep logging
def test_local_cluster_keeps_distributed_warnings_off(monkeypatch):
    """While the sweep's LocalCluster lives, up to each nanny's close (where a worker slow to
    stop is killed with a WARNING), distributed logs errors only; its level is restored after it."""
    import logging

    import distributed.nanny
    from tdem import sweep
    nanny = logging.getLogger("distributed.nanny")
    at_close = []
    close = distributed.nanny.Nanny.close

    async def recording_close(self, *args, **kwargs):
        at_close.append((nanny.isEnabledFor(logging.WARNING), nanny.isEnabledFor(logging.ERROR)))
        return await close(self, *args, **kwargs)

    monkeypatch.setattr(distributed.nanny.Nanny, "close", recording_close)
    with sweep._client(1, None) as client:
        assert client.submit(sum, [1, 2]).result() == 3
        assert not nanny.isEnabledFor(logging.WARNING) and nanny.isEnabledFor(logging.ERROR)
    assert at_close and set(at_close) == {(False, True)}
    assert nanny.isEnabledFor(logging.WARNING)                       # restored


# ----------------------------------------------------------------------------- memory
def _fake_cgroup(root: Path, monkeypatch, v2: bool, limit: str, use: int, cache: int) -> Path:
    """A cgroup mount at ``root`` with one memory limit; /proc/self/cgroup naming no group."""
    from tdem import scene
    folder = root if v2 else root / "memory"
    folder.mkdir(parents=True, exist_ok=True)
    names = ("memory.max", "memory.current", "inactive_file") if v2 else \
        ("memory.limit_in_bytes", "memory.usage_in_bytes", "total_inactive_file")
    (folder / names[0]).write_text(limit + "\n")
    (folder / names[1]).write_text(f"{use}\n")
    (folder / "memory.stat").write_text(f"anon 1\n{names[2]} {cache}\n")
    (root / "self-cgroup").write_text("0::/\n")
    monkeypatch.setattr(scene, "CGROUP_ROOT", root)
    monkeypatch.setattr(scene, "PROC_CGROUP", root / "self-cgroup")
    return folder / names[0]


def test_3d_memory_estimate_grows_as_nested_dissection_fill():
    """Beyond FILL_CELLS the 3D estimate grows at least as N^(4/3), the factor's fill under
    nested dissection, which the measured peak approaches from below (docs/performance.md,
    "Memory"): an estimate growing slower falls under the peak of large lattices, and the check
    that refuses a run too large for the memory would let through runs that do not fit."""
    from tdem import scene
    for cells in (8000, 27000, 85184, 351000, 10 ** 6):
        grow = (scene.memory_estimate(3, 8 * cells) - scene.BASE_BYTES) / \
            (scene.memory_estimate(3, cells) - scene.BASE_BYTES)
        assert grow >= 8 ** (4 / 3) * (1 - 1e-12), (cells, grow)
    assert scene.memory_estimate(3, 100) == pytest.approx(scene.BASE_BYTES + 100 * scene.BYTES_PER_CELL[3])


@pytest.mark.parametrize("v2", [True, False], ids=["v2", "v1"])
def test_run_over_the_cgroup_memory_limit(tmp_path, capfd, monkeypatch, v2):
    """The limit less the group's use (page cache apart) is the memory left: 1 GB - (0.6 - 0.1)
    GB; a 100 x 100 run needs 0.4 GB + 10,000 x 12 kB. Refused before anything is written."""
    limit = _fake_cgroup(tmp_path / "cg", monkeypatch, v2, str(10**9), 6 * 10**8, 10**8)
    scene = plate_scene(tmp_path, lattice={"cells": [100, 100], "randomness": 1.0})
    rc, _, err = main(["run", scene, "-o", tmp_path / "out"], capfd)
    one_error(rc, err, f"{scene}: lattice.cells: a run needs about 0.52 GB of memory, 0.5 GB are "
              f"available (the cgroup memory limit, {limit})", "got [100, 100]")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("v2, limit", [(True, "max"), (False, str(2**63 - 4096))], ids=["v2", "v1"])
def test_cgroup_without_a_memory_limit(tmp_path, monkeypatch, v2, limit):
    from tdem import scene
    _fake_cgroup(tmp_path / "cg", monkeypatch, v2, limit, 6 * 10**8, 0)
    assert scene._cgroup_headroom() == []
    assert scene.memory_limit()[1] == "MemAvailable"


def test_run_over_rlimit_as_is_refused_up_front(tmp_path):
    """Under `ulimit -v` (RLIMIT_AS) of 1.5 GB, Taichi's 1 GiB memory pool does not fit beside
    the process: refused before ti.init, with the address space estimate."""
    import resource
    scene = plate_scene(tmp_path)

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (1_500_000_000, resource.RLIM_INFINITY))

    p = run_exe(["run", scene, "-o", tmp_path / "out"], preexec_fn=limit)
    one_error(p.returncode, p.stderr, f"{scene}: lattice.cells: a run needs about 2.5",
              "GB of address space, 1.5 GB are allowed (RLIMIT_AS, ulimit -v)")
    assert not (tmp_path / "out").exists()


def test_mesh_too_large_for_memory_is_refused_before_its_queries(tmp_path, capfd, monkeypatch):
    """The mesh queries' memory grows with the face count (geometry.BYTES_PER_FACE): a mesh
    beyond the limit is refused once loaded, before any query, naming the face count."""
    import trimesh

    from tdem import geometry, scene
    box = trimesh.creation.box(extents=[0.2, 0.1, 0.1])
    box.apply_translation([0.1, 0.05, 0.05])
    box.export(tmp_path / "box.stl")
    data = plate(cells=(4, 2))
    data.update(dim=3, geometry={"mesh": "box.stl"}, lattice={"cells": [4, 2, 2]},
                support=[{"region": "x_min", "fix": ["ux", "uy", "uz"]}])
    path = tmp_path / "mesh.toml"
    path.write_text(toml_text(data))
    monkeypatch.setattr(scene, "memory_limit", lambda: (1e9, "MemAvailable"))
    monkeypatch.setattr(geometry, "BYTES_PER_FACE", 1e8)         # 12 faces: 0.4 + 1.2 GB
    rc, _, err = main(["run", path, "-o", tmp_path / "out"], capfd)
    one_error(rc, err, f"{path}: geometry.mesh: a mesh of 12 faces: its queries need about 1.6 GB "
              "of memory, 1 GB are available (MemAvailable); decimate it", "box.stl")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("where", ["before the first checkpoint", "in the write-out"])
def test_internal_failure_leaves_a_folder_that_can_be_retried(tmp_path, capfd, monkeypatch, where):
    """A run that fails inside (here a MemoryError) leaves no marker and no lock where it had
    nothing to resume (the same command runs again), a resumable folder otherwise."""
    from tdem import outdir
    from tdem.run import FractureRun
    scene, out = plate_scene(tmp_path), tmp_path / "out"

    def fail(*args, **kwargs):
        raise MemoryError("stand-in")

    monkeypatch.setattr(FractureRun, "run" if where.startswith("before") else "_finish", fail)
    rc, _, err = main(["run", scene, "-o", out], capfd)
    assert rc == 1 and err.startswith("error: internal failure: MemoryError: stand-in"), err
    monkeypatch.undo()
    if where.startswith("before"):
        assert not out.exists()
        rc, _, err = main(["run", scene, "-o", out], capfd)
    else:
        assert outdir.folder_state(out) == "resumable" and outdir.holder(out) is None
        rc, _, err = main(["run", scene, "-o", out, "--resume"], capfd)
    assert rc == 0, err
    assert outdir.folder_state(out) == "finished"


@pytest.mark.parametrize("argv, flag, message", [
    (["--seeds", "1000000000"], "--seeds", "must be at most 1000"),
    (["--ft", "3e6", "--fc", "3e7", "--seeds", "1000000000"], "--seeds", "must be at most 1000"),
    (["--ft", "3e6", "--fc", "3e7", "--cells", "64", "--seeds", "1000", "--dim", "3"], "--cells",
     "a prism of 2 x 64^3 cells and 1000 seeds need about"),
    (["--cells", "60", "--seeds", "1000", "--dim", "3"], "--cells",
     "60^3 cells and 1000 seeds need about"),
], ids=["seeds", "strength-seeds", "strength-memory", "memory-with-seeds"])
def test_calibrate_seed_count_and_memory(capfd, monkeypatch, argv, flag, message):
    """At most 1,000 specimens, and the memory of all of them (each seed's lattice is held
    through the fit) within the limit; refused before any lattice is built."""
    from tdem import scene
    monkeypatch.setattr(scene, "memory_limit", lambda: (64e9, "MemAvailable"))
    rc, _, err = main(["calibrate", "--dim", "2", "--E", "30e9", "--nu", "0.2", *argv], capfd)
    one_error(rc, err, f"command line: {flag}: {message}")


# ----------------------------------------------------------------------------- sweep threads
def test_sweep_seed_equals_tdem_run_with_the_workers_thread_variables(tmp_path, monkeypatch):
    """The rule of tdem.sweep: a seed's folder is what `tdem run` writes with the BLAS thread
    variables of the worker that ran it. Workers started with dask's own environment (OMP,
    MKL and OPENBLAS_NUM_THREADS = 1, as `dask worker` starts them) give what `tdem run` gives
    with those three set to 1, and the sweep leaves the caller's environment as it was (dask's
    Nanny writes the workers' variables into it). A 40 x 20 plate: large enough for its
    factor's last bits to depend on the BLAS thread count on a machine with more than one
    core."""
    import json

    import dask
    import distributed  # noqa: F401 - registers its configuration
    from tdem import sweep
    stock = dict(dask.config.get("distributed.nanny.pre-spawn-environ"))
    assert all(str(stock.get(v)) == "1" for v in sweep.THREAD_VARS)
    monkeypatch.setattr(sweep, "_spawn_environ", lambda workers=1: stock)
    data = plate(cells=(40, 20))
    data["analysis"]["max_events"] = 6
    data["output"] = {"every": 3, "vtu": False, "render": False}
    scene = tmp_path / "plate.toml"
    scene.write_text(toml_text(data))
    before = dict(os.environ)
    res = sweep.run_sweep(scene, [data["seed"]], tmp_path / "sweep", workers=1, progress=False)
    assert res.failed == {}
    assert dict(os.environ) == before           # the workers' variables stay theirs
    env = {k: v for k, v in os.environ.items() if k not in ("TDEM_DEBUG", "TDEM_LOG")}
    env.update({"CI": "1", **dict.fromkeys(sweep.THREAD_VARS, "1")})
    plain = tmp_path / "plain"
    p = subprocess.run(TDEM + ["run", str(scene), "-o", str(plain)], capture_output=True,
                       text=True, cwd=ROOT, env=env, timeout=120)
    assert p.returncode == 0, p.stderr
    seed = sweep.seed_dir(tmp_path / "sweep", data["seed"])
    for name in ("curve.csv", "cracks.csv", "lattice.npz"):
        assert (seed / name).read_bytes() == (plain / name).read_bytes(), name
    got, want = (json.loads((f / "summary.json").read_text()) for f in (seed, plain))
    for key in sweep.TIMING_FIELDS:
        got.pop(key), want.pop(key)
    assert got == want and got["events"] == 6


def test_a_name_the_terminal_cannot_encode_is_written_escaped(tmp_path):
    """A scene named "béton" under an ASCII locale: the run's lines are written with the name
    escaped and the run exits 0 (it failed as an internal error once its results were on disk)."""
    scene = plate_scene(tmp_path, "béton.toml")
    scene.write_text(scene.read_text().replace('name = "plate"', 'name = "béton"', 1))
    p = run_exe(["run", scene, "-o", tmp_path / "outé"],
                extra_env={"PYTHONIOENCODING": "ascii"})
    assert p.returncode == 0, p.stderr
    assert "b\\xe9ton: 5 events" in p.stdout
    assert "results in " in p.stdout and "Traceback" not in p.stderr
    assert (tmp_path / "outé" / "summary.json").is_file()
