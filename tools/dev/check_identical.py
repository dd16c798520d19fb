"""Behaviour guard: run every shipped scene and compare file digests to a manifest.

Each scene of scenes/ and tdem/scenes/ runs in one process (one ti.init, CPU, float64) into a
temporary folder; fracture scenes stop after ``--max-events`` events (default 150, so the whole
check takes a few minutes on one core), renders are switched off (pictures are not compared). The
manifest holds, per scene, the sha256 of curve.csv and cracks.csv, of every array in the snapshot
and lattice .npz files (the zip containers carry timestamps), of the VTU files, and the
physical fields of summary.json (timings dropped).

The manifest holds those digests for the code as it is. A change meant to keep every output
leaves them all equal; a change meant to alter some output is checked difference by difference
(``--keep`` a tree of outputs before and after it, ``--diff`` them) and then rewrites the
manifest with ``--write``. The digests are one machine's: the manifest records its CPU (model
name, generation and widest SIMD: two "AMD EPYC" machines may be two generations) and its OpenBLAS
kernel path (``OPENBLAS_CORETYPE``), and on another the last bits differ within the bands of
docs/reliability.md, so there two code versions are compared with ``--keep`` and ``--diff``
instead.

    python tools/dev/check_identical.py --write     # make tools/dev/identical_manifest.json
    python tools/dev/check_identical.py             # compare; exit 1 and list what differs
    python tools/dev/check_identical.py --keep DIR  # also keep every scene's outputs in DIR/<stem>
    python tools/dev/check_identical.py --diff OLD NEW  # two --keep trees (two code versions): per scene,
        # same events and beams, same broken beams, largest relative difference of the load factor,
        # displacement and force (tdem.results.compare_runs); a markdown table, exit 1 if events differ
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
MANIFEST = ROOT / "tools" / "dev" / "identical_manifest.json"
TIMING_KEYS = {"wall_seconds", "seconds_per_event", "timers"}
RUN_FILES = (".tdem-run.json", ".tdem.lock")    # tdem.outdir's marker (loop time) and lock (pid)


def scene_paths() -> list[Path]:
    return sorted((ROOT / "scenes").glob("*.toml")) + sorted((ROOT / "tdem" / "scenes").glob("*.toml"))


def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def npz_digest(path: Path) -> str:
    with np.load(path) as z:
        h = hashlib.sha256()
        for name in sorted(z.files):
            a = z[name]
            if path.name == "checkpoint.npz" and name == "stats" and len(a) == 5:
                a = a[:-1]             # a fifth entry, the loop's wall time, is not compared
            h.update(name.encode() + str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
        return h.hexdigest()


def folder_digests(out: Path) -> dict:
    files = {}
    for f in sorted(out.rglob("*")):
        rel = str(f.relative_to(out))
        if not f.is_file() or rel in ("summary.json", *RUN_FILES) or f.suffix == ".png":
            continue
        files[rel] = npz_digest(f) if f.suffix == ".npz" else sha(f.read_bytes())
    summary = json.loads((out / "summary.json").read_text())
    return {"files": files, "summary": {k: v for k, v in summary.items() if k not in TIMING_KEYS}}


def run_one(path: Path, max_events: int, tmp: Path) -> dict:
    from tdem.run import run_scene
    from tdem.scene import load_scene
    scene = load_scene(path)
    scene = dataclasses.replace(scene, output=dataclasses.replace(scene.output, render=False))
    out = tmp / path.stem
    run_scene(scene, out, max_events=max_events)
    return folder_digests(out)


def compare(ref: dict, new: dict) -> list[str]:
    bad = []
    for name in sorted(set(ref) | set(new)):
        r, n = ref.get(name), new.get(name)
        if r is None or n is None:
            bad.append(f"{name}: only in {'new run' if r is None else 'manifest'}")
            continue
        for f in sorted(set(r["files"]) | set(n["files"])):
            if r["files"].get(f) != n["files"].get(f):
                bad.append(f"{name}: {f} differs")
        for k in sorted(set(r["summary"]) | set(n["summary"])):
            if r["summary"].get(k) != n["summary"].get(k):
                bad.append(f"{name}: summary {k}: {r['summary'].get(k)!r} -> {n['summary'].get(k)!r}")
    return bad


def diff_table(old: Path, new: Path) -> tuple[list[str], bool]:
    from tdem.results import compare_runs
    yes = {True: "yes", False: "**no**", None: "-"}
    lines = ["| scene | events | same events and beams | same broken beams | max rel. diff load_factor | "
             "max rel. diff displacement | max rel. diff force |", "|---|---:|---|---|---:|---:|---:|"]
    runs = {d.name: compare_runs(d, new / d.name) for d in sorted(old.iterdir()) if (d / "curve.csv").is_file()}
    for name, c in runs.items():
        cells = [name, str(c["events"]), yes[c["same_events"]], yes[c["same_broken"]]]
        lines.append("| " + " | ".join(cells + [f"{d:.1e}" for d in c["rel_diff"].values()]) + " |")
    return lines, all(c["same_events"] for c in runs.values())


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--write", action="store_true", help="write the manifest instead of comparing")
    p.add_argument("--max-events", type=int, default=150)
    p.add_argument("--only", nargs="*", help="scene stems to run (default all)")
    p.add_argument("--keep", type=Path, help="write the outputs under this folder, not a temporary one")
    p.add_argument("--diff", nargs=2, type=Path, metavar=("OLD", "NEW"), help="compare two --keep trees, run nothing")
    args = p.parse_args()
    if args.diff:
        lines, ok = diff_table(*args.diff)
        print("\n".join(lines))
        return 0 if ok else 1
    from tdem.backend import init_taichi
    from tdem.studies.report import machine
    init_taichi("cpu")
    paths = [q for q in scene_paths() if not args.only or q.stem in args.only]
    with tempfile.TemporaryDirectory() as tmp:
        new = {}
        for q in paths:
            new[q.stem] = run_one(q, args.max_events, args.keep or Path(tmp))
            print(f"ran {q.relative_to(ROOT)}", flush=True)
    info = machine()
    cpu = f"{info['model']} ({info['cpu_id']})" if info["cpu_id"] else info["model"]
    if args.write:
        MANIFEST.write_text(json.dumps({"max_events": args.max_events, "cpu": cpu,
                                        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"),
                                        "scenes": new}, indent=1) + "\n")
        print(f"wrote {MANIFEST.relative_to(ROOT)}")
        return 0
    ref = json.loads(MANIFEST.read_text())
    if ref["max_events"] != args.max_events:
        print(f"manifest made with --max-events {ref['max_events']}", file=sys.stderr)
        return 2
    bad = compare({k: v for k, v in ref["scenes"].items() if k in new}, new)
    print("\n".join(bad) if bad else f"identical: {len(new)} scenes")
    made_on = (ref.get("cpu"), ref.get("openblas_coretype"))
    if bad and made_on != (cpu, os.environ.get("OPENBLAS_CORETYPE")):
        print(f"the manifest was made on {made_on[0]} (OPENBLAS_CORETYPE={made_on[1]}), this is "
              f"{cpu} (OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE')}): another CPU or "
              "BLAS kernel path gives other last bits (docs/reliability.md); compare two code "
              "versions on this machine with --keep and --diff", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
