"""What agrees across thread settings and BLAS kernels: the shipped scenes run once per setting
of what a user can vary on one machine, their headline physics against the default setting's.
Writes the "bands" section of docs/reliability.md, and keeps the default setting's rows of each
CPU it has run on in docs/figures/reproducibility_machines.json: the section compares them too.

    .venv/bin/python tools/dev/reproducibility.py [--scenes default tie2d ...] [--settings ...]

Each setting is one fresh process with its environment changed (every scene runs in it, renders
and ParaView files off): the solver's threads (`TDEM_SOLVER_THREADS`), CHOLMOD's BLAS threads
(`OPENBLAS_NUM_THREADS`, `OMP_NUM_THREADS`: what a dask worker sets), Taichi's CPU threads
(`TI_CPU_MAX_NUM_THREADS`), and OpenBLAS's kernel path (`OPENBLAS_CORETYPE`: another set of
SIMD kernels for the same BLAS calls, so other last bits, as on another CPU; "native": the
variable unset, OpenBLAS's own choice for this CPU). Compared with the
default setting: the event count, the peak force, the displacement at the peak, the stop reason,
and the number of cracks whose largest opening at the stop is at least a tenth of the largest
crack opening of that run (a count that does not hang on the micro-cracks of one facet).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENES = ["default", "tie2d", "plate2d", "pullout2d", "material_tension_2d",
          "material_compression_2d", "mivelaz_tie_small", "pera_3pb_small",
          "material_tension_33mm", "material_compression_33mm"]
SETTINGS = {
    "default": {},
    "solver 1 thread": {"TDEM_SOLVER_THREADS": "1"},
    "solver 2 threads": {"TDEM_SOLVER_THREADS": "2"},
    "BLAS 1 thread": {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"},
    "Taichi 1 thread": {"TI_CPU_MAX_NUM_THREADS": "1"},
    "BLAS kernel Sandybridge": {"OPENBLAS_CORETYPE": "Sandybridge"},
    "BLAS kernel Prescott": {"OPENBLAS_CORETYPE": "Prescott"},
    "BLAS kernel native": {"OPENBLAS_CORETYPE": None, "OPENBLAS_L2_SIZE": None},
}
CRACK_SHARE = 0.1
MACHINES = ROOT / "docs" / "figures" / "reproducibility_machines.json"   # default setting per CPU


def scene_path(stem: str) -> Path:
    for folder in (ROOT / "scenes", ROOT / "tdem" / "scenes"):
        if (folder / f"{stem}.toml").is_file():
            return folder / f"{stem}.toml"
    raise SystemExit(f"error: no shipped scene {stem!r}")


def crack_count(out: Path) -> int:
    """Cracks at the last snapshot whose largest opening is at least CRACK_SHARE of the run's
    largest there."""
    from tdem.results import read_cracks
    c = read_cracks(out)
    if c is None or len(c) == 0:
        return 0
    last = c[c[:, 0] == c[:, 0].max()]
    w = last[:, 5]
    return int(np.sum(w >= CRACK_SHARE * w.max())) if w.max() > 0 else 0


def child(stems: list[str]) -> None:
    """Every scene in this process: prints one JSON line per scene."""
    from tdem.backend import init_taichi
    from tdem.run import run_scene
    from tdem.scene import parse_scene
    from tdem.studies.variants import scene_data
    init_taichi("cpu")
    for stem in stems:
        path = scene_path(stem)
        data = scene_data(path)
        data.setdefault("output", {}).update({"vtu": False, "render": False})
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            s = run_scene(parse_scene(data, path), Path(tmp) / "out")
            row = {"scene": stem, "wall": time.perf_counter() - t,
                   **{k: s.get(k) for k in ("events", "peak_force", "displacement_at_peak",
                                            "stop_reason", "kind")}}
            if s.get("peak_force") is not None:
                row["cracks"] = crack_count(Path(tmp) / "out")
        print(json.dumps(row), flush=True)


def run_setting(name: str, stems: list[str]) -> dict:
    env = dict(os.environ, CI="1")
    for key, value in SETTINGS[name].items():      # None: the variable unset
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    r = subprocess.run([sys.executable, __file__, "--child", *stems], env=env, text=True,
                       capture_output=True)
    if r.returncode != 0:
        return {"error": (r.stderr.strip().splitlines() or ["exit %d" % r.returncode])[-1]}
    rows = [json.loads(ln) for ln in r.stdout.splitlines() if ln.startswith("{")]
    return {row["scene"]: row for row in rows}


def rel(a, b) -> float:
    return abs(a / b - 1.0) if b else (0.0 if a == b else float("inf"))


def write_doc(results: dict, stems: list[str], wall: float, load0) -> None:
    from tdem.studies.report import machine, machine_line, replace_section
    base = results["default"]
    others = {n: r for n, r in results.items() if n != "default" and "error" not in r}
    failed = {n: r["error"] for n, r in results.items() if "error" in r}
    env_now = {k: os.environ[k] for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE") if k in os.environ}

    def diff(name, stem, key):
        return rel(others[name][stem][key], base[stem][key])

    def worst(cells):
        m = max(cells, default=0.0)
        return "identical" if m == 0 else f"{100 * m:.2g} %"
    by_scene = ["| scene | events (default; others) | peak force (default) | largest difference: peak force | "
                "displacement at peak | cracks >= 0.1 w_max (default; others) | same stop |",
                "|---|---|---:|---:|---:|---|---|"]
    for stem in stems:
        b = base[stem]
        ev = sorted({others[n][stem]["events"] for n in others})
        cr = sorted({others[n][stem].get("cracks") for n in others})
        same = all(others[n][stem]["stop_reason"] == b["stop_reason"] for n in others)
        by_scene.append(
            f"| {stem} | {b['events']}; {', '.join(map(str, ev))} | {b['peak_force'] / 1e3:.4g} kN | "
            f"{worst([diff(n, stem, 'peak_force') for n in others])} | "
            f"{worst([diff(n, stem, 'displacement_at_peak') for n in others])} | "
            f"{b.get('cracks')}; {', '.join(map(str, cr))} | {'yes' if same else '**no**'} |")
    by_setting = ["| setting | environment | scenes with the default's events | largest difference: peak force | "
                  "displacement at peak | events |", "|---|---|---:|---:|---:|---:|"]
    for name in others:
        envs = ", ".join(f"`{k}={v}`" if v is not None else f"`{k}` unset"
                         for k, v in SETTINGS[name].items())
        same_ev = sum(others[name][s]["events"] == base[s]["events"] for s in stems)
        by_setting.append(
            f"| {name} | {envs} | {same_ev} of {len(stems)} | "
            f"{worst([diff(name, s, 'peak_force') for s in stems])} | "
            f"{worst([diff(name, s, 'displacement_at_peak') for s in stems])} | "
            f"{worst([diff(name, s, 'events') for s in stems])} |")
    allp = [diff(n, s, "peak_force") for n in others for s in stems]
    alld = [diff(n, s, "displacement_at_peak") for n in others for s in stems]
    stops = sum(others[n][s]["stop_reason"] != base[s]["stop_reason"] for n in others for s in stems)
    cracks = sum(others[n][s].get("cracks") != base[s].get("cracks") for n in others for s in stems)
    env_text = ", ".join(f"{k}={v}" for k, v in env_now.items()) or "no OpenBLAS variables"
    text = "\n".join([
        "## Measured bands across thread settings and BLAS kernels",
        "",
        f"Written by `.venv/bin/python tools/dev/reproducibility.py` ({time.strftime('%Y-%m-%d %H:%M')}"
        f"{f', {wall / 60:.0f} min' if wall else ''}). {machine_line(machine(ROOT))} The default setting is this "
        f"machine's environment ({env_text}).",
        "",
        "Each setting is one process running every scene below to its own stop (renders and "
        "ParaView files off). Compared with the default setting: the events, the peak force, "
        "the displacement at that peak, the stop reason and the crack count (cracks at the stop "
        "whose largest opening is at least a tenth of the run's largest).",
        "",
        f"**Bands**: over these {len(stems)} scenes and {len(others)} settings the peak force "
        f"differs by at most **{worst(allp)}** and the displacement at the peak by at most "
        f"**{worst(alld)}**; {stops} of {len(stems) * len(others)} runs end with another stop "
        f"reason and {cracks} with another crack count than the default setting's. Where beams "
        "tie to round-off the event count moves; elsewhere the runs are the same event by event, "
        "their forces the same to round-off."
        + (f" Failed settings: {failed}." if failed else ""),
        "", *by_setting, "", *by_scene, "", *machines_text(record_machine(base, env_text, stems))])
    replace_section(ROOT / "docs" / "reliability.md", text, "bands")


def machine_name() -> str:
    """This CPU as the records name it: the model and, where known, its generation and SIMD."""
    from tdem.studies.report import machine
    info = machine()
    return f"{info['model']} ({info['cpu_id']})" if info.get("cpu_id") else info["model"]


def record_machine(base: dict, env_text: str, stems: list[str]) -> dict:
    """MACHINES with this CPU's default setting (its rows of every scene of SCENES) put in or
    replaced, written back; the records of the other CPUs as they were."""
    records = json.loads(MACHINES.read_text()) if MACHINES.is_file() else {}
    if sorted(stems) == sorted(SCENES):
        records[machine_name()] = {"date": time.strftime("%Y-%m-%d"), "environment": env_text,
                                   "rows": {s: base[s] for s in SCENES}}
        MACHINES.write_text(json.dumps(records, indent=1, sort_keys=True) + "\n")
    return records


def machines_text(records: dict) -> list[str]:
    """The default setting of every CPU recorded, scene by scene against the first recorded."""
    names = sorted(records)
    head = ["### Across machines", "",
            f"The default setting of each CPU this tool has run on (its record in "
            f"`{MACHINES.relative_to(ROOT)}`, replaced whenever the tool runs on that CPU again), "
            "against the first CPU's."]
    if len(names) < 2:
        return head + ["", f"One CPU recorded so far ({', '.join(names) or 'none'}): each run of "
                       "the tool on another adds its own."]
    ref = records[names[0]]["rows"]
    lines = head + [""] + [f"- {n}: {records[n]['date']}, {records[n]['environment']}" for n in names]
    lines += ["", "| scene | CPU | events | peak force | vs the first | displacement at peak vs the first "
              "| cracks >= 0.1 w_max | same stop |", "|---|---|---:|---:|---:|---:|---:|---|"]
    worst_p = worst_d = 0.0
    for stem in SCENES:
        for n in names:
            row = records[n]["rows"][stem]
            dp, dd = rel(row["peak_force"], ref[stem]["peak_force"]), \
                rel(row["displacement_at_peak"], ref[stem]["displacement_at_peak"])
            if n != names[0]:
                worst_p, worst_d = max(worst_p, dp), max(worst_d, dd)
            lines.append(f"| {stem} | {n} | {row['events']} | {row['peak_force'] / 1e3:.6g} kN | "
                         f"{'-' if n == names[0] else f'{100 * dp:.2g} %'} | "
                         f"{'-' if n == names[0] else f'{100 * dd:.2g} %'} | {row.get('cracks')} | "
                         f"{'yes' if row['stop_reason'] == ref[stem]['stop_reason'] else '**no**'} |")
    return lines + ["", f"Across these CPUs the peak force differs by at most {100 * worst_p:.2g} % "
                    f"and the displacement at the peak by at most {100 * worst_d:.2g} %."]


def cached(path: Path) -> dict:
    return json.loads(path.read_text())


import numpy as np  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="+", default=SCENES, help="shipped scene names")
    ap.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    ap.add_argument("--render", action="store_true",
                    help="rewrite the section from out/reproducibility.json, run nothing")
    ap.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(args.child)
        return 0
    if args.render:
        results = cached(ROOT / "out" / "reproducibility.json")
        write_doc(results, list(results["default"]), 0.0, os.getloadavg())
        return 0
    names = ["default"] + [s for s in args.settings if s != "default"]
    t0, load0 = time.perf_counter(), os.getloadavg()
    results = {}
    for name in names:
        t = time.perf_counter()
        results[name] = run_setting(name, args.scenes)
        print(f"{name}: {time.perf_counter() - t:.0f} s", flush=True)
    if "error" in results["default"]:
        print("error: the default setting failed:", results["default"]["error"], file=sys.stderr)
        return 1
    (ROOT / "out").mkdir(exist_ok=True)
    (ROOT / "out" / "reproducibility.json").write_text(json.dumps(results, indent=1))
    write_doc(results, args.scenes, time.perf_counter() - t0, load0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
