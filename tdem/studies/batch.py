"""Several scenes run side by side as ``tdem run`` processes, finished runs reused: the validation
tools' runner. A run folder is reused when its checkpoint belongs to the same scene file and it
finished (or reached the cap asked); one interrupted is continued with ``--resume``."""
from __future__ import annotations

import json
import logging
import subprocess
import sys
import threading
import time
from pathlib import Path

from ..io import read_npz
from ..scene import load_scene

log = logging.getLogger(__name__)


def checkpoint_digest(out: Path) -> str | None:
    """The scene digest stored in the checkpoint of run folder ``out`` (None without one)."""
    ck = Path(out) / "checkpoint.npz"
    return str(read_npz(ck)["digest"]) if ck.is_file() else None


def progress_line(name: str, out: Path) -> str:
    """The last event of a running ``out``: "name: event K, u = .. mm, F = .. kN"."""
    try:
        last = (Path(out) / "curve.csv").read_text().strip().splitlines()[-1].split(",")
        return f"{name}: event {last[0]}, u = {float(last[2]) * 1e3:.3f} mm, F = {float(last[3]) / 1e3:.0f} kN"
    except (OSError, IndexError, ValueError):
        return f"{name}: starting"


def _progress(outs: dict, stop: threading.Event, every: float = 60.0) -> None:
    t0 = time.time()
    while not stop.wait(every):
        log.info("[%6.0f s] %s", time.time() - t0, "; ".join(progress_line(n, o) for n, o in outs.items()))


def _reusable(name: str, out: Path, cap: int | None) -> bool:
    """Whether the finished run in ``out`` can stand for a run capped at ``cap`` events."""
    s = json.loads((out / "summary.json").read_text())
    if cap is None or s["events"] == cap or s["stop_reason"] != "max_events":
        log.info("%s: reusing the finished run in %s (%d events, %s)", name, out, s["events"], s["stop_reason"])
        return True
    return False


def command(scene: Path, out: Path, cap: int | None, root: Path) -> list[str]:
    """``tdem run SCENE -o OUT [--max-events CAP]`` with paths relative to ``root``."""
    cmd = [str(Path(sys.executable).parent / "tdem"), "run", str(scene.relative_to(root)),
           "-o", str(out.relative_to(root))]
    return cmd + (["--max-events", str(cap)] if cap is not None else [])


def _start(name: str, cmd: list[str], out: Path, root: Path) -> tuple:
    out.parent.mkdir(parents=True, exist_ok=True)
    log.info("%s: %s", name, " ".join(cmd))
    logf = open(out.parent / f"{out.name}.log", "w")
    proc = subprocess.Popen(cmd, cwd=root, stdout=logf, stderr=subprocess.STDOUT)
    return proc, time.perf_counter(), cmd, logf


def _wait(procs: dict, info: dict) -> None:
    for name, (p, t0, cmd, logf) in procs.items():
        rc = p.wait()
        logf.close()
        if rc != 0:
            raise RuntimeError(f"{name}: {' '.join(cmd)} failed with status {rc} (see {logf.name})")
        info[name] = (" ".join(c for c in cmd[1:] if c != "--resume"), time.perf_counter() - t0)
        log.info("%s: finished in %.0f s", name, info[name][1])


def ensure_runs(jobs: list[tuple[str, Path, Path, int | None]], rerun: bool, root: Path) -> dict:
    """Run, in parallel, the scenes whose run folder is missing or stale.

    Parameters
    ----------
    jobs : (name, scene file, run folder, max events or None) each, paths under ``root``.
    rerun : run again even where a finished run exists.
    root : the folder the commands run in (the repository).

    Returns
    -------
    {name: (command without the program, wall seconds or None where reused)}.
    """
    procs, info = {}, {}
    for name, scene, out, cap in jobs:
        cmd = command(scene, out, cap, root)
        same = checkpoint_digest(out) == load_scene(scene).digest
        done = (out / "summary.json").is_file() and same
        if done and not rerun and _reusable(name, out, cap):
            info[name] = (" ".join(cmd[1:]), None)
            continue
        cmd.append("--resume" if same and not rerun and not done else "--overwrite")
        if cmd[-1] == "--overwrite" and not out.exists():
            cmd.pop()
        procs[name] = _start(name, cmd, out, root)
    stop = threading.Event()
    threading.Thread(target=_progress, args=({n: o for n, _, o, _ in jobs if n in procs}, stop),
                     daemon=True).start()
    try:
        _wait(procs, info)
    finally:
        stop.set()
    return info
