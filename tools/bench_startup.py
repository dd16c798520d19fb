"""Whole-process cost of a small `tdem run` (a 2D 20 x 10 plate) with a warm Taichi offline cache,
and where it goes.

    .venv/bin/python tools/bench_startup.py [--repeat 5]

Runs `tdem run` on the plate (tdem.studies.variants.plate, 20 x 10 cells, 200 events at most, no VTU or
pictures) once to warm the cache, then ``--repeat`` times, and prints the wall time (min and
median) and the CPU time (user + sys of the child) of each whole process; then, in one more
fresh process, the CPU time (time.process_time, all threads) of its stages: import taichi,
init_taichi (ti.init and the BLAS limit), import tdem.run, scene -> Predictor, the first kernel
launch (the kernels come from the offline cache), a second launch. CPU time is what a quiet machine's wall time would be; on a
shared machine the wall time is longer. Then, in one more process that has called init_taichi
(a sweep's worker, or the test suite's session), the same plate as ``--repeat`` + 1 sweep tasks
(``tdem.sweep.run_seed``, seeds 1, 2, ...; the first compiles the kernels of that process): the
wall time of each task, and its start (the task's wall time less its event loop, from its
summary.json: wall_seconds - events x seconds_per_event). Writes the "startup" section of
docs/performance.md (between its markers; the text around it is the doc's own).
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

STAGES = r"""
import time
c = time.process_time
t = [c()]
import taichi as ti
t.append(c())
from tdem.backend import init_taichi
init_taichi("cpu")
t.append(c())
import tdem.run
from tdem.prediction import Predictor
from tdem.scene import load_scene
t.append(c())
p = tdem.run.prepare(load_scene(SCENE))
pred = Predictor(p.model, p.dofmap)
t.append(c())
u = p.dofmap.scatter(pred.factor.solution())
pred.kernels.evaluate(u, pred.state.beam_state, False)
t.append(c())
pred.kernels.evaluate(u, pred.state.beam_state, False)
t.append(c())
names = ("import taichi", "init_taichi", "import tdem.run", "scene -> Predictor", "first launch",
         "second launch")
print("; ".join(f"{n} {b - a:.3f} s" for n, a, b in zip(names, t, t[1:])))
"""


WORKER = r"""
import json, time
from pathlib import Path
from tdem.backend import init_taichi
init_taichi("cpu")
from tdem.scene import load_scene
from tdem.sweep import run_seed
digest = load_scene(SCENE).digest
Path(OUT).mkdir(parents=True, exist_ok=True)      # (the sweep's client makes it)
for seed in range(1, REPEAT + 2):
    t = time.perf_counter()
    r = run_seed(SCENE, digest, seed, OUT)
    wall = time.perf_counter() - t
    assert "error" not in r, r
    s = json.loads((Path(OUT) / f"seed-{seed}" / "summary.json").read_text())
    start = s["wall_seconds"] - s["events"] * s["seconds_per_event"]
    print(f"task {seed} {wall:.4f} {start:.4f} {s['events']}")
"""


def worker_tasks(scene: Path, out: Path, repeat: int) -> list[tuple[float, float, int]]:
    """(wall, start, events) of repeat + 1 sweep tasks of the scene in one initialised process."""
    code = WORKER.replace("SCENE", repr(str(scene))).replace("OUT", repr(str(out))).replace(
        "REPEAT", str(repeat))
    lines = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                           text=True, cwd=ROOT).stdout.splitlines()
    return [(float(w), float(s), int(e)) for _, _, w, s, e in
            (line.split() for line in lines if line.startswith("task "))]


def write_scene(folder: Path) -> Path:
    from tdem.io import scene_toml
    from tdem.studies.variants import plate
    path = folder / "plate20x10.toml"
    path.write_text(scene_toml(plate(cells=(20, 10))))
    return path


def one_run(tdem: str, scene: Path, out: Path) -> tuple[float, float]:
    """(wall, cpu) seconds of one whole `tdem run` process."""
    before = os.times()
    t = time.perf_counter()
    subprocess.run([tdem, "run", str(scene), "-o", str(out), "--overwrite"], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    after = os.times()
    return wall, (after.children_user - before.children_user) + (after.children_system -
                                                                  before.children_system)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    tdem = str(Path(sys.executable).with_name("tdem"))
    with tempfile.TemporaryDirectory() as tmp:
        scene = write_scene(Path(tmp))
        one_run(tdem, scene, Path(tmp) / "out")                     # warms the offline cache
        runs = [one_run(tdem, scene, Path(tmp) / "out") for _ in range(args.repeat)]
        walls, cpus = zip(*runs)
        load = os.getloadavg()[0]
        print(f"tdem run, 2D 20 x 10, warm cache, {args.repeat} runs: wall min {min(walls):.2f} s, "
              f"median {statistics.median(walls):.2f} s; CPU (user + sys) min {min(cpus):.2f} s, "
              f"median {statistics.median(cpus):.2f} s; load average {load:.1f}")
        code = STAGES.replace("SCENE", repr(str(scene)))
        stages = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                                text=True).stdout.strip().splitlines()[-1]
        print(f"stages (CPU): {stages}")
        tasks = worker_tasks(scene, Path(tmp) / "sweep", args.repeat)
        print("sweep tasks in one worker (wall, start, events): " +
              ", ".join(f"{w:.3f} s, {st:.3f} s, {e}" for w, st, e in tasks))
    write_doc(walls, cpus, stages, load, tasks)
    return 0


def write_doc(walls, cpus, stages: str, load: float, tasks) -> None:
    """The "startup" section of docs/performance.md: the runs, the stage table, the tasks."""
    sys.path.insert(0, str(ROOT))
    from tdem.studies.report import machine, machine_line, replace_section
    rows = [part.rsplit(" ", 2) for part in stages.split("; ")]
    text = "\n".join([
        f"`.venv/bin/python tools/bench_startup.py` ({time.strftime('%Y-%m-%d %H:%M')}, load "
        f"average {load:.1f} at the end). {machine_line(machine(ROOT))}",
        "",
        f"A whole `tdem run` of the 2D 20 x 10 plate with a warm offline cache, {len(walls)} runs: "
        f"**wall min {min(walls):.2f} s, median {statistics.median(walls):.2f} s** (target: at "
        f"most 1 s); CPU of the process (user + sys, both of Taichi's threads) min "
        f"{min(cpus):.2f} s, median {statistics.median(cpus):.2f} s.",
        "", "CPU time of the stages, in one more fresh process:", "",
        "| stage | CPU (s) |", "|---|---:|",
        *[f"| {name} | {float(sec):.3f} |" for name, sec, _ in rows],
        "", f"The same plate as {len(tasks)} sweep tasks in one process that has called "
        "`init_taichi` (a sweep's worker; the test suite's session is the same), wall time of "
        "each task and its *start* (the task less its event loop: scene, lattice, factorization "
        "and outputs; the first launches fall in the loop, so the first task's compilation is in "
        "its wall time only; the target is a start under 0.3 s once warm):", "",
        "| task | wall (s) | start (s) | events |", "|---:|---:|---:|---:|",
        *[f"| {k}{' (compiles)' if k == 1 else ''} | {w:.3f} | {st:.3f} | {e} |"
          for k, (w, st, e) in enumerate(tasks, 1)],
        "", f"Warm tasks (2 to {len(tasks)}): start min {min(t[1] for t in tasks[1:]):.3f} s, "
        f"median {statistics.median(t[1] for t in tasks[1:]):.3f} s; whole task median "
        f"{statistics.median(t[0] for t in tasks[1:]):.3f} s."])
    replace_section(ROOT / "docs/performance.md", text, "startup")


if __name__ == "__main__":
    sys.exit(main())
