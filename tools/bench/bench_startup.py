"""Whole-process cost of a small `tdem run` (a 2D 20 x 10 plate) with a warm Taichi offline cache,
and where it goes.

    .venv/bin/python tools/bench/bench_startup.py [--repeat 5] [--peer-repeat 7]

Runs `tdem run` on the plate (tdem.studies.variants.plate, 20 x 10 cells, 200 events at most, no VTU or
pictures) once to warm the cache, then ``--repeat`` times, and prints the wall time (min and
median) and the CPU time (user + sys of the child) of each whole process; then, in one more
fresh process, the CPU time (time.process_time, all threads) of its stages, in the order a
`tdem run` takes them: import numpy, import taichi, import scipy.sparse and scipy.spatial,
import tdem.run, init_taichi (ti.init and the BLAS limit), scene -> Predictor, the first kernel
launch (the kernels come from the offline cache), a second launch. CPU time is what a quiet machine's wall time would be; on a
shared machine the wall time is longer. Then, in one more process that has called init_taichi
(a sweep's worker, or the test suite's process), the same plate as ``--repeat`` + 1 sweep tasks
(``tdem.sweep.run_seed``, seeds 1, 2, ...; the first compiles the kernels of that process): the
wall time of each task, and its start (the task's wall time less its event loop, from its
summary.json: wall_seconds - events x seconds_per_event).

Then the default scene (`tdem`: tdem/scenes/default.toml), ``--repeat`` runs in one process with
the loop's file writes on the writer thread (tdem.writer, what `tdem run` does) and as many with
them inline, alternating: the event loop's wall time split into the Taichi kernel launches
(``tdem.kernels.launch``), CHOLMOD (the shim's back solve and rank updates) and the rest, the
Python around the solver (the predictor's own Python, the records, the snapshots' arrays and,
inline, their files). And, where tools/bench/bench_peer.py has run its case 2D-28 (out/peer/2D-28/, the
784-particle plate, with the peer's venv), the whole `tdem run` process of that case against
the whole LAMMPS worker process at the first loading rate within 2 % of tdem's peak, alternated
``--peer-repeat`` times, each process's CPU time (user + sys of that child alone, os.wait4).
Writes the "startup" section of docs/performance.md (between its markers; the text around it
is the doc's own).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ARGS = ""            # the command line's options, as the doc names them
# Every child process may read and write Python's bytecode cache, as an installed tdem does: a
# shell with PYTHONDONTWRITEBYTECODE set would have each process compile tdem's modules afresh.
CHILD_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}

STAGES = r"""
import time
c = time.process_time
t = [c()]
import numpy
t.append(c())
import os
os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
import taichi as ti
t.append(c())
import scipy.sparse, scipy.spatial
t.append(c())
import tdem.run
from tdem.prediction import Predictor
from tdem.scene import load_scene
t.append(c())
from tdem.backend import init_taichi
init_taichi("cpu")
t.append(c())
p = tdem.run.prepare(load_scene(SCENE))
pred = Predictor(p.model, p.dofmap)
t.append(c())
u = p.dofmap.scatter(pred.factor.solution())
pred.kernels.evaluate(u, pred.state.beam_state, False)
t.append(c())
pred.kernels.evaluate(u, pred.state.beam_state, False)
t.append(c())
names = ("import numpy", "import taichi", "import scipy.sparse, scipy.spatial", "import tdem.run",
         "init_taichi", "scene -> Predictor", "first launch", "second launch")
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


LOOP_SPLIT = r"""
import functools, json, sys, tempfile, time
from pathlib import Path
from tdem.backend import init_taichi
init_taichi("cpu")
import tdem.run
from tdem import kernels, solver, writer
from tdem.scene import load_scene
R = sys.modules["tdem.run"]
T, C = time.perf_counter, time.thread_time
acc = {}
def wrap(obj, name, label):
    f = getattr(obj, name)
    @functools.wraps(f)
    def timed(*a, **k):
        t, c = T(), C()
        try:
            return f(*a, **k)
        finally:
            acc[label] = acc.get(label, 0.0) + T() - t
            acc[label + "_cpu"] = acc.get(label + "_cpu", 0.0) + C() - c
    setattr(obj, name, timed)
wrap(kernels, "launch", "taichi")
wrap(solver.Factor, "solution_into", "cholmod")
wrap(solver.Factor, "_rank_update", "cholmod")
wrap(R.FractureRun, "_snapshot", "snapshots")
wrap(R.FractureRun, "_checkpoint", "checkpoints")
wrap(R.FractureRun, "_loop", "loop")
scene = load_scene(SCENE)
with tempfile.TemporaryDirectory() as tmp:
    R.run_scene(scene, Path(tmp) / "warm")                 # compiles; not counted
    for k in range(2 * REPEAT):
        writer.THREADED = None if k % 2 == 0 else False
        acc.clear()
        R.run_scene(scene, Path(tmp) / f"run{k}")
        s = json.loads((Path(tmp) / f"run{k}" / "summary.json").read_text())
        print("split " + json.dumps({"threaded": k % 2 == 0, "events": s["events"], **acc}))
    # one more run, writer thread, with the Python pieces timed too (inclusive, loop thread CPU)
    from tdem import prediction, laws
    from tdem.laws import steel, strain
    pieces = [(prediction.Predictor, "step"), (prediction.Predictor, "_solve_once"),
              (prediction.Predictor, "residual"), (prediction.Predictor, "remove"),
              (prediction.Predictor, "beam_term"), (prediction.Predictor, "downdate_axial"),
              (prediction.Predictor, "apply_downdate"), (steel.Steel, "candidate"),
              (steel.Steel, "step"), (strain.Strain, "candidate"), (kernels.BeamKernels, "evaluate"),
              (R.FractureRun, "_record"), (R.FractureRun, "_stopped")]
    calls = {}
    for owner, name in pieces:
        if hasattr(owner, name):
            label = f"{owner.__name__}.{name}"
            f = getattr(owner, name)
            if isinstance(owner.__dict__.get(name), staticmethod):
                continue
            def make(f, label):
                @functools.wraps(f)
                def timed(*a, **k):
                    c = C()
                    try:
                        return f(*a, **k)
                    finally:
                        acc[label] = acc.get(label, 0.0) + C() - c
                        calls[label] = calls.get(label, 0) + 1
                return timed
            setattr(owner, name, make(f, label))
    writer.THREADED = None
    acc.clear()
    R.run_scene(scene, Path(tmp) / "pieces")
    print("pieces " + json.dumps({"cpu": {k: v for k, v in acc.items() if "." in k},
                                  "calls": calls, "loop_cpu": acc["loop_cpu"] -
                                  acc.get("checkpoints_cpu", 0.0)}))
"""


def loop_split(repeat: int, tree: Path | None = None) -> list[dict]:
    """The default scene's loop split, ``repeat`` runs each way (writer thread, inline); with
    ``tree``, that tree's tdem (a source tree with its built shim) in place of this one."""
    tree = ROOT if tree is None else Path(tree)
    scene = tree / "tdem" / "scenes" / "default.toml"
    code = LOOP_SPLIT.replace("SCENE", repr(str(scene))).replace("REPEAT", str(repeat))
    env = dict(CHILD_ENV, PYTHONPATH=str(tree))
    lines = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                           text=True, cwd=tree, env=env).stdout.splitlines()
    rows = [json.loads(line[6:]) for line in lines if line.startswith("split ")]
    pieces = [json.loads(line[7:]) for line in lines if line.startswith("pieces ")]
    for r in rows:                      # the loop as the run times it: without its checkpoints
        for x in ("", "_cpu"):
            r["loop" + x] -= r.get("checkpoints" + x, 0.0)
            r["python" + x] = r["loop" + x] - r["taichi" + x] - r["cholmod" + x]
    if pieces:
        rows.append({"pieces": pieces[0]})
    return rows


def child_cpu(cmd: list[str], env: dict | None = None) -> tuple[float, float]:
    """(wall, CPU) of one child process: user + sys of that child alone (os.wait4)."""
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=CHILD_ENV if env is None else env)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise SystemExit(f"{' '.join(cmd)}: exit {proc.returncode}")
    return time.perf_counter() - t, usage.ru_utime + usage.ru_stime


# the floor: a process that imports what every run needs and starts Taichi, then exits
FLOOR = ("import numpy, taichi, scipy.sparse, scipy.spatial\n"
         "from tdem.backend import init_taichi\ninit_taichi('cpu')")


def peer_side_by_side(tdem: str, repeat: int, case: str = "2D-28") -> dict | None:
    """`tdem run` of the peer's case against the LAMMPS worker at the first rate within 2 %, the
    two whole processes alternated ``repeat`` times; None where bench_peer.py has not run it."""
    cache, peer = ROOT / "out/peer" / case / "results.json", ROOT / ".peer-venv/bin/python"
    if not cache.is_file() or not peer.exists():
        return None
    data = json.loads(cache.read_text())
    c = data.get("case")
    if c is None:
        return None
    ok = [r for r in c["runs"] if abs(r["error"]) <= 0.02]
    if not ok:
        return None
    folder, periods = ROOT / "out/peer" / case, ok[0]["periods"]
    env = dict(CHILD_ENV, LD_LIBRARY_PATH=str(ROOT / ".peer-venv/lib"), OMP_NUM_THREADS="1")
    lammps = [str(peer), str(ROOT / "tools/bench/bench_peer.py"), "--worker", str(folder / "peer.npz"),
              str(periods), str(folder / "startup-lammps.json")]
    with tempfile.TemporaryDirectory() as tmp:
        run = [tdem, "run", str(folder / "scene.toml"), "-o", str(Path(tmp) / "run"), "--overwrite"]
        floor = [sys.executable, "-c", FLOOR]
        child_cpu(run)
        child_cpu(lammps, env)                                 # both warm
        rounds = [(child_cpu(run), child_cpu(lammps, env), child_cpu(floor)) for _ in range(repeat)]
    t_cpu = [a[1] for a, _, _ in rounds]
    l_cpu = [b[1] for _, b, _ in rounds]
    return {"case": case, "particles": c["particles"], "periods": periods, "error": ok[0]["error"],
            "tdem_cpu": t_cpu, "lammps_cpu": l_cpu, "tdem_wall": [a[0] for a, _, _ in rounds],
            "lammps_wall": [b[0] for _, b, _ in rounds], "ratios": [a / b for a, b in zip(t_cpu, l_cpu)],
            "floor_cpu": [f[1] for _, _, f in rounds]}


def worker_tasks(scene: Path, out: Path, repeat: int) -> list[tuple[float, float, int]]:
    """(wall, start, events) of repeat + 1 sweep tasks of the scene in one initialised process."""
    code = WORKER.replace("SCENE", repr(str(scene))).replace("OUT", repr(str(out))).replace(
        "REPEAT", str(repeat))
    lines = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                           text=True, cwd=ROOT, env=CHILD_ENV).stdout.splitlines()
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
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=CHILD_ENV)
    wall = time.perf_counter() - t
    after = os.times()
    return wall, (after.children_user - before.children_user) + (after.children_system -
                                                                  before.children_system)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--peer-repeat", type=int, default=7)
    ap.add_argument("--baseline", type=Path, help="another tdem source tree (its shim built): "
                    "its default-scene loop split measured too, the processes alternating")
    ap.add_argument("--rounds", type=int, default=2, help="processes of each tree's loop split")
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
                                text=True, env=CHILD_ENV).stdout.strip().splitlines()[-1]
        print(f"stages (CPU): {stages}")
        tasks = worker_tasks(scene, Path(tmp) / "sweep", args.repeat)
        print("sweep tasks in one worker (wall, start, events): " +
              ", ".join(f"{w:.3f} s, {st:.3f} s, {e}" for w, st, e in tasks))
    split, base = [], []
    for k in range(args.rounds):          # the trees' processes alternate, each order in turn
        for tree in ((None, args.baseline) if k % 2 == 0 else (args.baseline, None)):
            if tree is None:
                split += loop_split(args.repeat)
            elif args.baseline is not None:
                base += [r for r in loop_split(args.repeat, tree) if "pieces" not in r]
    pieces = [r for r in split if "pieces" in r]
    split = [r for r in split if "pieces" not in r] + pieces[-1:]
    for r in base:
        r["baseline"] = True
    split += base
    for r in (r for r in split if "pieces" not in r):
        print(f"default scene, writer {'thread' if r['threaded'] else 'inline'}: loop {r['loop']:.3f} s, "
              f"python {r['python'] / r['loop']:.1%}; loop's thread CPU {r['loop_cpu']:.3f} s, "
              f"python {r['python_cpu'] / r['loop_cpu']:.1%}")
    bare = statistics.median(child_cpu([sys.executable, "-c", "pass"])[1] for _ in range(5))
    peer = peer_side_by_side(tdem, args.peer_repeat)
    if peer:
        peer["python_cpu"] = bare
        peer["stages"] = stages
    if peer:
        print(f"2D-28 whole process CPU: tdem {statistics.median(peer['tdem_cpu']):.3f} s, LAMMPS "
              f"{statistics.median(peer['lammps_cpu']):.3f} s")
    global ARGS
    ARGS = "".join(f" --{k.replace('_', '-')} {v if k != 'baseline' else 'DIR'}" for k, v in
                   vars(args).items() if v is not None and v != ap.get_default(k))
    write_doc(walls, cpus, stages, load, tasks, split, peer)
    return 0


def split_lines(split: list[dict]) -> list[str]:
    """The default scene's loop split: medians of each way, and the share of the Python (and
    of a baseline tree's, where measured)."""
    pieces = next((r["pieces"] for r in split if "pieces" in r), None)
    base = [r for r in split if r.get("baseline")]
    split = [r for r in split if "pieces" not in r and not r.get("baseline")]
    if not split:
        return []
    med = {}
    keys = ("loop", "taichi", "cholmod", "python", "snapshots")
    for tree, runs in (("", split), ("baseline", base)):
        for way in (True, False):
            rows = [r for r in runs if r["threaded"] == way]
            if not rows:
                continue
            m = med[tree, way] = {k: statistics.median(r[k] for r in rows)
                                  for k in keys + tuple(k + "_cpu" for k in keys)}
            m["share"] = [r["python"] / r["loop"] for r in rows]
            m["share_cpu"] = [r["python_cpu"] / r["loop_cpu"] for r in rows]
            m["n"], m["events"] = len(rows), rows[0]["events"]
    out = ["", f"**The default scene's event loop** (`tdem`, {med['', True]['events']} events; "
           f"{med['', True]['n']} runs each way after a first one that compiles in each process, "
           "the two ways alternating; medians, s): the loop's wall time (without its checkpoints, as "
           "the run's summary times it) split into the Taichi kernel launches "
           "(`tdem.kernels.launch`), CHOLMOD (the shim's back solve and rank updates) and the "
           "rest, *the Python around the solver* (the predictor's own Python, the records and "
           "stop rules, the snapshots' arrays and, inline, their files). *Writer thread*: the "
           "snapshot and checkpoint files written on `tdem.writer`'s thread, in order, as "
           "`tdem run` does; *inline*: written by the loop itself. Each piece in wall time and in "
           "the CPU time of the loop's own thread (`time.thread_time`: what the other jobs of a "
           "shared machine do not inflate; the writer thread's work is not in it)."
           + (" *Baseline*: the same measurement of another tdem tree (`--baseline`: the event "
              "loop as it was before the changes listed below), its processes alternating with "
              "this tree's, so the two share the machine's load." if base else ""), "",
           "| tdem | files | time | loop | Taichi kernel | CHOLMOD | snapshots in the loop | "
           "**Python around the solver** | its share of the loop (min - max) |",
           "|---|---|---|---:|---:|---:|---:|---:|---|"]
    for tree, label in (("", "this tree"), ("baseline", "baseline")):
        for way, name in ((True, "writer thread"), (False, "inline")):
            m = med.get((tree, way))
            if m is None:
                continue
            for x, what in (("", "wall"), ("_cpu", "CPU of the loop's thread")):
                share = m["share" + x]
                out.append(f"| {label} | {name} | {what} | {m['loop' + x]:.3f} | "
                           f"{m['taichi' + x]:.3f} | {m['cholmod' + x]:.3f} | "
                           f"{m['snapshots' + x]:.3f} | {m['python' + x]:.3f} | "
                           f"**{m['python' + x] / m['loop' + x]:.0%}** ({min(share):.0%} - "
                           f"{max(share):.0%}) |")
    if ("baseline", True) in med:
        a, b = med["", True], med["baseline", True]
        out += ["", f"With the writer thread, in the loop thread's CPU: the Python around the "
                f"solver {b['python_cpu']:.3f} s -> {a['python_cpu']:.3f} s "
                f"({a['python_cpu'] / b['python_cpu']:.2f}x), the loop {b['loop_cpu']:.3f} s -> "
                f"{a['loop_cpu']:.3f} s ({a['loop_cpu'] / b['loop_cpu']:.2f}x); its share "
                f"{statistics.median(b['share_cpu']):.0%} -> "
                f"**{statistics.median(a['share_cpu']):.0%}** (target: at most 15 %)."]
    else:
        a = med["", True]
        out += ["", f"With the writer thread, in the loop thread's CPU, the Python around the solver "
                f"is **{statistics.median(a['share_cpu']):.0%}** of the loop, "
                f"{a['python_cpu'] / a['events'] * 1e6:.0f} us an event (target: at most 15 %)."]
    if pieces:
        out += ["", "Where the loop thread's CPU goes, in one more run (writer thread) with these "
                "methods timed too (inclusive: a method's time holds the calls it makes, so the "
                "rows nest; the Taichi launch and the CHOLMOD calls are inside `_solve_once`, "
                "`remove` and `apply_downdate`; a timer costs about 1 us a call):", "",
                "| method | calls | CPU (s) | per call (us) | share of the loop |",
                "|---|---:|---:|---:|---:|"]
        loop = pieces["loop_cpu"]
        for name, sec in sorted(pieces["cpu"].items(), key=lambda kv: -kv[1]):
            n = pieces["calls"][name]
            out.append(f"| `{name}` | {n} | {sec:.3f} | {sec / n * 1e6:.1f} | {sec / loop:.0%} |")
    return out


def peer_lines(peer: dict | None) -> list[str]:
    if not peer:
        return ["", "The whole process against the peer: not measured (run "
                "`.venv/bin/python tools/bench/bench_peer.py --only 2D-28` first)."]
    t, l, r = (statistics.median(peer[k]) for k in ("tdem_cpu", "lammps_cpu", "ratios"))
    return ["", f"**The whole process against the peer** ({peer['case']}, {peer['particles']} "
            "particles, tools/bench/bench_peer.py's case: its scene, and the LAMMPS worker at the first "
            f"rate within 2 % of tdem's peak, P = {peer['periods']:g}, {peer['error']:+.1%}): "
            f"`tdem run` and the LAMMPS process alternated {len(peer['ratios'])} times after one "
            "warm-up each, CPU time of each process (user + sys, every thread), s:", "",
            "| process | CPU median | min - max | wall median |", "|---|---:|---|---:|",
            f"| `tdem run` | {t:.3f} | {min(peer['tdem_cpu']):.3f} - {max(peer['tdem_cpu']):.3f} | "
            f"{statistics.median(peer['tdem_wall']):.3f} |",
            f"| LAMMPS worker | {l:.3f} | {min(peer['lammps_cpu']):.3f} - "
            f"{max(peer['lammps_cpu']):.3f} | {statistics.median(peer['lammps_wall']):.3f} |", "",
            f"tdem / LAMMPS in CPU time: **{t / l:.2f}** (ratio of medians; pair by pair "
            f"{min(peer['ratios']):.2f} - {max(peer['ratios']):.2f}, median {r:.2f}; target: at "
            "most 0.8)."] + floor_lines(peer, l)


def floor_lines(peer: dict, lammps: float) -> list[str]:
    """What a tdem process pays before it builds anything, against the LAMMPS process."""
    if "stages" not in peer or not peer.get("floor_cpu"):
        return []
    stages = {name: float(sec) for name, sec, _ in
              (part.rsplit(" ", 2) for part in peer["stages"].split("; "))}
    floors = peer["floor_cpu"]
    floor = statistics.median(floors)
    ratios = [f / b for f, b in zip(floors, peer["lammps_cpu"])]
    return ["", f"Before tdem does anything of its own a process has paid, in CPU time: Python "
            f"itself {peer['python_cpu']:.3f} s (`python -c pass`), then numpy, Taichi, scipy's "
            f"sparse and spatial modules and init_taichi: a process doing only that, alternated "
            f"with the two above, took {floor:.3f} s (median; {min(floors):.3f} - {max(floors):.3f}), "
            f"**{floor / lammps:.2f} x the whole LAMMPS process** (round by round "
            f"{min(ratios):.2f} - {max(ratios):.2f}): the floor "
            "of any process built on these libraries. tdem's own modules (`import tdem.run`) add "
            f"{stages['import tdem.run']:.3f} s, the first launch (Taichi building the event "
            "kernel from its Python source, which it does even when its offline cache holds the "
            f"compiled code) {stages['first launch']:.3f} s. "
            + ("The 0.8 x target is below that floor: it needs a process without Taichi or "
               "without scipy's modules, not a faster tdem." if floor > 0.8 * lammps else
               "The floor leaves room under the 0.8 x target.")]


def write_doc(walls, cpus, stages: str, load: float, tasks, split=(), peer=None) -> None:
    """The "startup" section of docs/performance.md: the runs, the stage table, the tasks, the
    default scene's loop split and the whole process against the peer."""
    from tdem.studies.report import machine, machine_line, replace_section
    rows = [part.rsplit(" ", 2) for part in stages.split("; ")]
    text = "\n".join([
        f"`.venv/bin/python tools/bench/bench_startup.py{ARGS}` ({time.strftime('%Y-%m-%d %H:%M')}, load "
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
        "`init_taichi` (a sweep's worker; the test suite's process is the same), wall time of "
        "each task and its *start* (the task less its event loop: scene, lattice, factorization "
        "and outputs; the first launches fall in the loop, so the first task's compilation is in "
        "its wall time only; the target is a start under 0.3 s once warm):", "",
        "| task | wall (s) | start (s) | events |", "|---:|---:|---:|---:|",
        *[f"| {k}{' (compiles)' if k == 1 else ''} | {w:.3f} | {st:.3f} | {e} |"
          for k, (w, st, e) in enumerate(tasks, 1)],
        "", f"Warm tasks (2 to {len(tasks)}): start min {min(t[1] for t in tasks[1:]):.3f} s, "
        f"median {statistics.median(t[1] for t in tasks[1:]):.3f} s; whole task median "
        f"{statistics.median(t[0] for t in tasks[1:]):.3f} s.",
        *split_lines(list(split)), *peer_lines(peer)])
    replace_section(ROOT / "docs/performance.md", text, "startup")


if __name__ == "__main__":
    sys.exit(main())
