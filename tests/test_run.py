"""Whole runs: outputs, determinism, checkpoints and resume (also after SIGKILL)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from helpers import assert_same_run, plate, scene, write_scene
from tdem.io import read_curve
from tdem.run import run_scene
from tdem.scene import load_scene

TDEM = [sys.executable, "-m", "tdem.cli"]


def test_outputs_and_summary(tmp_path):
    s = run_scene(scene(plate((16, 8), max_events=15)), tmp_path / "o")
    out = tmp_path / "o"
    for name in ("summary.json", "curve.csv", "cracks.csv", "checkpoint.npz", "lattice.npz"):
        assert (out / name).is_file()
    summary = json.loads((out / "summary.json").read_text())
    for key in ("scene", "dim", "particles", "beams", "dofs", "events", "stop_reason", "peak_force",
                "displacement_at_peak", "max_residual", "refactorizations", "wall_seconds",
                "seconds_per_event"):
        assert key in summary
    assert summary["events"] == 15 and summary["stop_reason"] == "max_events"
    curve = read_curve(out / "curve.csv")
    assert curve.shape == (15, 5)
    assert (out / "curve.csv").read_text().splitlines()[0] == "event,load_factor,displacement,force,beam"
    np.testing.assert_array_equal(curve[:, 0], np.arange(1, 16))
    assert summary["peak_force"] == pytest.approx(curve[:, 3].max(), rel=1e-15)
    assert np.all(np.isfinite(curve))
    assert s["dofs"] == summary["particles"] * 3


def test_same_scene_same_seed_identical(tmp_path):
    run_scene(scene(plate((16, 8), max_events=30)), tmp_path / "a")
    run_scene(scene(plate((16, 8), max_events=30)), tmp_path / "b")
    assert (tmp_path / "a/curve.csv").read_bytes() == (tmp_path / "b/curve.csv").read_bytes()
    assert (tmp_path / "a/cracks.csv").read_bytes() == (tmp_path / "b/cracks.csv").read_bytes()
    run_scene(scene(plate((16, 8), seed=2, max_events=30)), tmp_path / "c")
    assert (tmp_path / "a/curve.csv").read_bytes() != (tmp_path / "c/curve.csv").read_bytes()


@pytest.mark.parametrize("tol", [1e-10, 1e-16])
def test_resume_is_byte_identical(tmp_path, tol):
    """Interrupted (max-events) then resumed equals uninterrupted; with refactorizations too."""
    data = plate((24, 12), max_events=60, residual_tol=tol)
    data["output"]["every"] = 7
    run_scene(scene(data), tmp_path / "full")
    run_scene(scene(data), tmp_path / "part", max_events=30)
    run_scene(scene(data), tmp_path / "part", resume=True)
    full, part = (tmp_path / "full/curve.csv").read_bytes(), (tmp_path / "part/curve.csv").read_bytes()
    assert len(full.splitlines()) > 31 and full == part
    assert (tmp_path / "full/cracks.csv").read_bytes() == (tmp_path / "part/cracks.csv").read_bytes()
    assert_same_run(tmp_path / "full", tmp_path / "part")


def test_resume_after_sigkill(tmp_path, tdem_cli):
    """`tdem run` killed (SIGKILL, a real process) after its first checkpoint, then resumed
    (`tdem run --resume`, in this process): the curve of the run never stopped (also in this
    process)."""
    data = plate((64, 32), max_events=400)
    data["output"]["every"] = 5
    path = write_scene(tmp_path, data)
    env = dict(os.environ, CI="1")
    run_scene(load_scene(path), tmp_path / "full")
    proc = subprocess.Popen(TDEM + ["run", str(path), "-o", str(tmp_path / "killed")], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ck = tmp_path / "killed" / "checkpoint.npz"
    deadline = time.time() + 120
    while not ck.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert ck.exists()
    partial = read_curve(tmp_path / "killed" / "curve.csv")
    full = read_curve(tmp_path / "full" / "curve.csv")
    assert 0 < len(partial) < len(full)               # it was really interrupted
    rc, _, stderr = tdem_cli(["run", str(path), "-o", str(tmp_path / "killed"), "--resume"])
    assert rc == 0, stderr
    assert (tmp_path / "full/curve.csv").read_bytes() == (tmp_path / "killed/curve.csv").read_bytes()


def _gpu_available() -> bool:
    probe = ("import taichi as ti\n"
             "for a in (ti.cuda, ti.vulkan):\n"
             "    ti.init(arch=a, log_level=ti.ERROR)\n"
             "    if ti.lang.impl.current_cfg().arch == a: raise SystemExit(0)\n"
             "raise SystemExit(3)\n")
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


GPU = _gpu_available()


@pytest.mark.skipif(GPU, reason="a GPU is present: the error path cannot be exercised")
def test_arch_gpu_without_device_is_a_clear_error(tmp_path):
    path = write_scene(tmp_path, plate((8, 4), max_events=3))
    r = subprocess.run(TDEM + ["run", str(path), "-o", str(tmp_path / "o"), "--arch", "gpu"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "error: command line: --arch: no CUDA or Vulkan device found, got 'gpu'"]
    assert not (tmp_path / "o").exists()


@pytest.mark.skipif(not GPU, reason="no CUDA or Vulkan device on this machine")
@pytest.mark.parametrize("dim", [2, 3])
def test_gpu_curve_equals_cpu(tmp_path, dim):
    from helpers import bar3d
    data = plate((24, 12), max_events=40) if dim == 2 else bar3d((8, 3, 3), max_events=40)
    path = write_scene(tmp_path, data)
    for arch in ("cpu", "gpu"):
        subprocess.run(TDEM + ["run", str(path), "-o", str(tmp_path / arch), "--arch", arch],
                       check=True, capture_output=True)
    cpu, gpu = read_curve(tmp_path / "cpu/curve.csv"), read_curve(tmp_path / "gpu/curve.csv")
    np.testing.assert_array_equal(cpu[:, 4], gpu[:, 4])
    np.testing.assert_allclose(gpu[:, 1:4], cpu[:, 1:4], rtol=1e-12)
