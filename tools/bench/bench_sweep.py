"""tdem sweep against serial runs, measured side by side in one run; writes docs/sweep-benchmark.md.

    .venv/bin/python tools/bench/bench_sweep.py [--scene scenes/plate2d.toml] [--seeds 6] [--workers 2]
                                          [--repeat 2] [-o docs/sweep-benchmark.md]

Per repeat, in this order: (1) serial: one ``tdem run`` process per seed, one after the other (a
scene file with ``seed = s`` each); (2) ``tdem sweep --workers K`` as a user runs it (cluster
start-up and sweep.png included); (3) the same sweep with each task starting a ``tdem run``
subprocess instead of running in the persistent worker (the design alternative); (4) for
reference, one Python process looping over the seeds (what the validation tools did). Then the
dask overhead alone: LocalCluster start-up and the round trip of an empty task. The load average
is recorded before and after, since the machine may be shared.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable

from tdem.studies.report import render  # noqa: E402


def seed_file(scene: Path, seed: int, folder: Path) -> Path:
    """A copy of the scene file with its top-level ``seed = ...`` line set to ``seed``."""
    text, n = re.subn(r"(?m)^seed\s*=\s*\d+\s*$", f"seed = {seed}", scene.read_text())
    if n != 1:
        raise SystemExit(f"error: {scene}: seed: expected one top-level 'seed = N' line")
    path = folder / f"{scene.stem}-seed{seed}.toml"
    path.write_text(text)
    return path


def timed(cmd: list[str], env: dict | None = None) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env=os.environ | {"CI": "1"} | (env or {}))
    return time.perf_counter() - t


def serial(scene: Path, seeds: list[int], tmp: Path) -> float:
    files = [seed_file(scene, s, tmp) for s in seeds]
    t = time.perf_counter()
    for s, f in zip(seeds, files):
        timed([PY, "-m", "tdem.cli", "run", str(f), "-o", str(tmp / "serial" / f"seed-{s}")])
    return time.perf_counter() - t


def sweep(scene: Path, seeds: list[int], workers: int, out: Path) -> float:
    return timed([PY, "-m", "tdem.cli", "sweep", str(scene), "--seeds", ",".join(map(str, seeds)),
                  "--workers", str(workers), "-o", str(out)])


SUBPROCESS_SWEEP = """
import subprocess, sys
from pathlib import Path
from bench_sweep import seed_file      # tools/bench on PYTHONPATH (sweep_subprocess)
from tdem.sweep import run_sweep

def task(scene_path, digest, seed, out, arch):
    folder = Path(out) / f"seed-{{seed}}"
    f = seed_file(Path(scene_path), seed, Path(out))
    subprocess.run([sys.executable, "-m", "tdem.cli", "run", str(f), "-o", str(folder)],
                   check=True, capture_output=True)
    return {{"seed": seed}}

if __name__ == "__main__":
    run_sweep({scene!r}, {seeds!r}, {out!r}, workers={workers}, progress=False, task=task)
"""


def sweep_subprocess(scene: Path, seeds: list[int], workers: int, out: Path, tmp: Path) -> float:
    script = tmp / "subprocess_sweep.py"
    script.write_text(SUBPROCESS_SWEEP.format(scene=str(scene), seeds=seeds, out=str(out),
                                              workers=workers))
    return timed([PY, str(script)], {"PYTHONPATH": str(Path(__file__).resolve().parent)})


def in_process(scene: Path, seeds: list[int], tmp: Path) -> float:
    code = ("import sys; from pathlib import Path; from tdem.cli import init_taichi; "
            "from tdem.scene import load_scene; from tdem.run import run_scene; "
            "from tdem.sweep import seed_scene; init_taichi('cpu'); sc = load_scene(sys.argv[1])\n"
            "for s in map(int, sys.argv[3:]): run_scene(seed_scene(sc, s), Path(sys.argv[2]) / f'seed-{s}')")
    return timed([PY, "-c", code, str(scene), str(tmp / "loop"), *map(str, seeds)])


DASK_OVERHEAD = """
import json, time
from distributed import Client, LocalCluster
if __name__ == "__main__":
    t0 = time.perf_counter()
    with LocalCluster(n_workers={workers}, threads_per_worker=1, dashboard_address=None,
                      silence_logs=40) as cluster, Client(cluster) as client:
        t1 = time.perf_counter()
        client.gather([client.submit(abs, -i, pure=False) for i in range(4)])   # warm
        t2 = time.perf_counter()
        for i in range({n}):
            client.submit(abs, -i, pure=False).result()
        t3 = time.perf_counter()
    print(json.dumps({{"startup": t1 - t0, "task": (t3 - t2) / {n}, "close": time.perf_counter() - t3}}))
"""


def dask_overhead(workers: int, tmp: Path, n: int = 50) -> dict:
    script = tmp / "overhead.py"
    script.write_text(DASK_OVERHEAD.format(workers=workers, n=n))
    out = subprocess.run([PY, str(script)], check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def same_curves(tmp: Path, out: Path, seeds: list[int]) -> bool:
    return all((tmp / "serial" / f"seed-{s}" / "curve.csv").read_bytes() ==
               (out / f"seed-{s}" / "curve.csv").read_bytes() for s in seeds)


def measure(scene: Path, seeds: list[int], workers: int, repeat: int) -> dict:
    res = {k: [] for k in ("serial", "sweep", "sweep_subprocess", "in_process")}
    load = [os.getloadavg()]
    identical = True
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as d:
            tmp = Path(d)
            res["serial"].append(serial(scene, seeds, tmp))
            res["sweep"].append(sweep(scene, seeds, workers, tmp / "sweep"))
            res["sweep_subprocess"].append(sweep_subprocess(scene, seeds, workers, tmp / "sub", tmp))
            res["in_process"].append(in_process(scene, seeds, tmp))
            identical &= same_curves(tmp, tmp / "sweep", seeds)
            res.setdefault("overhead", []).append(dask_overhead(workers, tmp))
    load.append(os.getloadavg())
    return {"times": res, "load": load, "identical": identical}


def report(args, m: dict) -> str:
    """docs/sweep-benchmark.md from the measurements ``m``."""
    t = m["times"]
    med = {k: statistics.median(v) for k, v in t.items() if k != "overhead"}
    rows = [("serial: one `tdem run` process per seed", med["serial"]),
            (f"`tdem sweep --workers {args.workers}` (tasks in persistent workers)", med["sweep"]),
            ("the same sweep, each task a `tdem run` subprocess", med["sweep_subprocess"]),
            ("one Python process looping over the seeds (reference)", med["in_process"])]
    return render(
        ROOT / "tools/templates/sweep_benchmark.md", med=med, rows=rows, n=len(args.seed_list),
        ov={k: statistics.median(o[k] for o in t["overhead"]) for k in ("startup", "task", "close")},
        scene=args.scene, workers=args.workers, repeat=args.repeat, cores=os.cpu_count(), load=m["load"],
        identical=m["identical"], raw=json.dumps({k: [round(x, 3) for x in v] for k, v in t.items() if k != "overhead"}),
        cmd=(f".venv/bin/python tools/bench/bench_sweep.py --scene {args.scene} --seeds {args.seeds} "
             f"--workers {args.workers} --repeat {args.repeat}"))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="scenes/plate2d.toml")
    p.add_argument("--seeds", type=int, default=6)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--repeat", type=int, default=2)
    p.add_argument("-o", "--out", default=str(ROOT / "docs" / "sweep-benchmark.md"))
    args = p.parse_args()
    args.seed_list = list(range(1, args.seeds + 1))
    m = measure(Path(args.scene).resolve(), args.seed_list, args.workers, args.repeat)
    text = report(args, m)
    Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
