"""tdem.writer: the loop's file writes on one thread, in order, failures raised in the caller."""
import threading
import time

import pytest

from tdem.writer import OrderedWriter


@pytest.mark.parametrize("threaded", [True, False])
def test_jobs_run_in_the_order_given(threaded):
    done = []
    w = OrderedWriter(limit=3, threaded=threaded)
    for k in range(50):
        w.submit(lambda k=k: (time.sleep(0.0005 * (k % 3)), done.append(k)))
    w.flush()
    assert done == list(range(50))
    w.close()


def test_jobs_run_beside_the_caller_and_close_finishes_them():
    gate, seen = threading.Event(), []
    w = OrderedWriter(threaded=True)
    w.submit(gate.wait)
    w.submit(lambda: seen.append(threading.current_thread().name))
    assert seen == []                     # the caller was not held up by the waiting job
    gate.set()
    w.close()
    assert seen == ["tdem-writer"]


def test_a_failed_job_is_raised_in_the_caller_and_nothing_after_it_runs():
    done = []
    w = OrderedWriter(threaded=True)
    w.submit(done.append, 1)
    w.submit(lambda: 1 / 0)
    w.submit(done.append, 3)
    with pytest.raises(ZeroDivisionError):
        w.flush()
    with pytest.raises(ZeroDivisionError):
        w.submit(done.append, 4)
    w.close()
    assert done == [1]


def test_submit_waits_for_room_under_the_limit():
    gate, most = threading.Event(), []
    w = OrderedWriter(limit=2, threaded=True)
    w.submit(gate.wait)
    w.submit(lambda: None)
    t = threading.Thread(target=w.submit, args=(lambda: None,))
    t.start()
    t.join(0.2)
    assert t.is_alive()                   # a third job waits while two are queued or running
    gate.set()
    t.join(5)
    assert not t.is_alive()
    w.close()


def test_a_run_writes_the_same_folder_with_its_writes_on_the_thread_or_inline(tmp_path, monkeypatch):
    from helpers import assert_same_run, plate, scene

    from tdem import writer
    from tdem.run import run_scene
    data = plate(cells=(20, 10), max_events=40)
    data["output"] = {"every": 7, "vtu": True, "render": False}
    for name, threaded in (("thread", None), ("inline", False)):
        monkeypatch.setattr(writer, "THREADED", threaded)
        run_scene(scene(data), tmp_path / name)
    assert len(list((tmp_path / "thread" / "vtu").glob("particles_*.vtu"))) >= 5
    assert_same_run(tmp_path / "thread", tmp_path / "inline")


def test_a_failed_write_in_the_loop_is_the_runs_error_and_leaves_no_later_checkpoint(tmp_path,
                                                                                      monkeypatch):
    from helpers import plate, scene

    from tdem import io
    from tdem.run import run_scene
    data = plate(cells=(20, 10), max_events=40)
    data["output"] = {"every": 7, "vtu": True, "render": False}
    real = io.write_vtu_particles

    def full_disk(path, *args, **kwargs):
        if path.name == "particles_0000014.vtu":
            raise OSError(28, "No space left on device")
        return real(path, *args, **kwargs)

    monkeypatch.setattr(io, "write_vtu_particles", full_disk)
    with pytest.raises(OSError, match="No space left"):
        run_scene(scene(data), tmp_path / "run")
    from tdem.io import read_npz
    ck = read_npz(tmp_path / "run" / "checkpoint.npz")
    assert int(ck["events"]) == 7             # the checkpoint of the snapshot before the failure
    run = tmp_path / "run"
    assert sorted(p.name for p in (run / "vtu").glob("*.vtu")) == ["cracks_0000007.vtu",
                                                                  "particles_0000007.vtu"]
    assert not (run / "snapshots" / "snapshot_0000021.npz").exists()   # nothing after the failure


def test_a_run_without_vtu_or_pictures_imports_no_plotting_or_mesh_library(tmp_path):
    import subprocess
    import sys

    from helpers import plate, write_scene
    data = plate(cells=(12, 6), max_events=10)
    data["output"] = {"every": 5, "vtu": False, "render": False}
    path = write_scene(tmp_path, data)
    code = ("import sys; from tdem.backend import init_taichi; init_taichi('cpu'); "
            "from tdem.run import run_scene; from tdem.scene import load_scene; "
            f"run_scene(load_scene({str(path)!r}), {str(tmp_path / 'run')!r}); "
            "print(sorted({m.split('.')[0] for m in sys.modules}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(eval(out.stdout.strip().splitlines()[-1]))
    assert (tmp_path / "run" / "summary.json").is_file()
    assert not loaded & {"matplotlib", "plotly", "pyvista", "meshio", "PIL"}, loaded
