#!/usr/bin/env python
"""Speed against error: every knob that buys speed, measured against the error it costs.

    .venv/bin/python tools/speed_vs_error.py            # the full study (11.5 min on 2 idle cores)
    .venv/bin/python tools/speed_vs_error.py --quick    # a smoke run (~1 min)
    .venv/bin/python tools/speed_vs_error.py --report-only   # rewrite the report from results.json

The full study writes docs/speed-vs-error.md and docs/figures/speed/*.png; the run folders and
every number (results.json) go to out/speed_vs_error/. --quick writes its report, figures and
runs under out/speed_vs_error_quick/ (it never overwrites the docs).

Knobs: lattice density (against a fine reference, several seeds), criterion (exact against
inverse-P), refactorization policy (residual_tol, refactor_every; against refactor_every = 1),
batched breaking (batch_tolerance). Every ratio of wall times is measured in the same process,
runs interleaved, the minimum over repeats kept (the machine is shared).

The error metrics are tdem.metrics (tests/test_knobs.py uses the same definitions); the run
folders are read with tdem.results.read_run, the per-phase timers from summary.json.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tdem.metrics import (GRID, compare, curve_envelope as envelope, drift, envelope_l2, finite_run,  # noqa: E402
                          peak_load, rel, work)
from tdem.results import read_run  # noqa: E402
from tdem.variants import bar3d, knob, parse, plate, quiet, scale_load  # noqa: E402,F401


def make(data: dict, path: str):
    """A scene from a builder's dict (digest "test", as the scenes of tests/helpers)."""
    return parse(data, Path(path), digest="test")

DELTAS = (1e-4, 1e-3, 1e-2, 5e-2)                   # 1e-4: a probe below the asked set
TOLS = (1e-6, 1e-8, 1e-10, 1e-12, 1e-13, 1e-14)     # 1e-13, 1e-14: probes below the range
EVERY = (100, 10)
# crack counting: a macro-crack counts when its area projected on the cross-section (normal x),
# area * |n_x| from cracks.csv, is at least this fraction of the cross-section
CRACK_FRACTION = {"plate2d": 0.5, "tie2d": 0.5, "tie2d-test": 0.5, "mivelaz-tie-small": 0.5,
                  "pera-3pb-small": 0.1}
TEST_CELLS = (50, 5)             # the small case of tests/test_knobs.py (tie2d at half density)


# ====================================================================== error metrics


# ====================================================================== runs


def run(scene, out: Path, fraction: float = 0.5) -> dict:
    """One run into ``out`` (cleared first); returns what the comparisons need."""
    from tdem.run import run_scene
    shutil.rmtree(out, ignore_errors=True)
    t, c = time.perf_counter(), time.process_time()
    run_scene(scene, out)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    return read_run(out, scene, fraction, wall, cpu)


def timed(variants: dict, base: Path, reps: int, fraction: float, log) -> dict:
    """Run every variant ``reps`` times, interleaved (v1, v2, ..., v2, v3, ..., v1, ...); keep the results
    of the first pass and the smallest wall time of all; check each repeat is bitwise the same."""
    runs: dict = {}
    names = list(variants)
    for r in range(reps):
        # each repeat starts one variant later: no variant always runs first (or after the same one)
        for name in names[r % len(names):] + names[: r % len(names)]:
            sc = variants[name]
            res = run(sc, base / name, fraction)
            log(f"  {base.name}/{name} rep {r + 1}: {res['summary']['events']} events, "
                f"{res['summary']['broken_beams']} beams, {res['wall']:.2f} s")
            if name not in runs:
                res["walls"], res["cpus"] = [res["wall"]], [res["cpu"]]
                runs[name] = res
            else:
                keep = runs[name]
                keep["walls"].append(res["wall"])
                keep["cpus"].append(res["cpu"])
                keep["wall"], keep["cpu"] = min(keep["walls"]), min(keep["cpus"])
                keep["deterministic"] = keep.get("deterministic", True) and \
                    np.array_equal(keep["curve"], res["curve"])
                if res["wall"] <= keep["wall"]:
                    keep["timers"] = res["timers"]
    return runs


# ====================================================================== the study
def machine() -> dict:
    model = "unknown"
    try:
        txt = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        model = next((ln.split(":", 1)[1].strip() for ln in txt.splitlines()
                      if ln.startswith("Model name")), model)
    except OSError:
        pass
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, check=False).stdout.strip()
        dirty = subprocess.run(["git", "status", "--short", "tdem"], cwd=ROOT, capture_output=True,
                               text=True, check=False).stdout.strip()
    except OSError:
        head, dirty = "?", ""
    import numpy
    import scipy
    return {"cpu": model, "cores": os.cpu_count(), "load_start": os.getloadavg()[0],
            "python": platform.python_version(), "numpy": numpy.__version__,
            "scipy": scipy.__version__, "commit": head, "tdem_dirty": dirty.replace("\n", "; "),
            "date": time.strftime("%Y-%m-%d %H:%M")}


def warm_up(base: Path, log) -> None:
    """Compile the Taichi kernels (2D and 3D) before anything is timed."""
    for name, data in (("plate", plate((8, 4), max_events=20)), ("bar3d", bar3d((6, 3, 3), max_events=20))):
        t = time.perf_counter()
        run(make(data, f"warmup-{name}.toml"), base / name)
        log(f"  warm-up {name}: {time.perf_counter() - t:.1f} s")


def density_study(base: Path, ns, ref_n: int, seeds, ref_seeds, log) -> dict:
    """Plate in tension (tests/helpers.plate, 0.2 m x 0.1 m, cells (2n, n)): E_x, nu_x by
    homogenization, peak load and work of fracture of the run to break-through."""
    from tdem.homogenize import homogenize
    from tdem.run import prepare
    rows = {}
    for n in [*ns, ref_n]:
        for seed in (ref_seeds if n == ref_n else seeds):
            data = plate((2 * n, n), seed=seed, max_events=1_000_000)
            data["output"]["every"] = 100
            sc = make(data, f"plate-n{n}-s{seed}.toml")
            t = time.perf_counter()
            p = prepare(sc)
            h = homogenize(p.model, p.solid)
            t_h = time.perf_counter() - t
            r = run(sc, base / f"n{n}_s{seed}", CRACK_FRACTION["plate2d"])
            stop = None
            rows[(n, seed)] = {"n": n, "seed": seed, "particles": p.lattice.particle_count,
                               "E": h["E_x"], "nu": h["nu_x"], "peak": peak_load(r["curve"], stop),
                               "work": work(r["curve"], stop), "work_bt": work(r["curve"], stop, None),
                               "events": r["summary"]["events"],
                               "stop_reason": r["summary"]["stop_reason"], "wall": r["wall"],
                               "hom_s": t_h, "finite": finite_run(r),
                               "max_residual": r["summary"]["max_residual"]}
            log(f"  density n={n} seed={seed}: {p.lattice.particle_count} particles, "
                f"{r['summary']['events']} events, {r['wall']:.1f} s (+{t_h:.1f} s homogenize)")
    ref = {k: float(np.mean([rows[(ref_n, s)][k] for s in ref_seeds])) for k in ("E", "nu", "peak", "work", "work_bt")}
    ref_sd = {k: float(np.std([rows[(ref_n, s)][k] for s in ref_seeds], ddof=1) / abs(ref[k]))
              if len(ref_seeds) > 1 else 0.0 for k in ref}
    per_n = []
    for n in [*ns, ref_n]:
        ss = ref_seeds if n == ref_n else seeds
        vals = {k: np.array([rows[(n, s)][k] for s in ss]) for k in ("E", "nu", "peak", "work", "work_bt")}
        row = {"n": n, "cells": [2 * n, n], "cells_per_m": n / 0.1,
               "particles": rows[(n, ss[0])]["particles"],
               "wall": float(np.mean([rows[(n, s)]["wall"] for s in ss])),
               "hom_s": float(np.mean([rows[(n, s)]["hom_s"] for s in ss])),
               "events": float(np.mean([rows[(n, s)]["events"] for s in ss]))}
        for k, v in vals.items():
            row[f"{k}_mean"] = float(v.mean())
            row[f"{k}_err"] = float((v.mean() - ref[k]) / ref[k])              # signed
            row[f"{k}_sd"] = float(v.std(ddof=1) / abs(ref[k])) if len(v) > 1 else 0.0
            # standard error of the difference of the two seed means
            row[f"{k}_se"] = 0.0 if n == ref_n else float(math.sqrt(
                row[f"{k}_sd"] ** 2 / len(v) + ref_sd[k] ** 2 / len(ref_seeds)))
        per_n.append(row)
    # how the work scales with the density: W ~ n^slope (least squares on the seed means)
    ns_all = np.array([r["n"] for r in per_n], float)
    slopes = {k: float(np.polyfit(np.log(ns_all), np.log([r[f"{k}_mean"] for r in per_n]), 1)[0])
              for k in ("work", "work_bt", "peak")}
    return {"rows": [dict(v) for v in rows.values()], "per_n": per_n, "ref": ref, "ref_sd": ref_sd,
            "slopes": slopes,
            "ref_n": ref_n, "seeds": list(seeds), "ref_seeds": list(ref_seeds),
            "finite": all(r["finite"] for r in rows.values()),
            "all_broken_through": all(r["stop_reason"] == "disconnected" for r in rows.values())}


def scene_cases(quick: bool) -> dict:
    from tdem.scene import load_scene
    cases = {}
    names = (["plate2d", "tie2d-test"] if quick else
             ["plate2d", "tie2d", "mivelaz-tie-small", "pera-3pb-small", "tie2d-test"])
    files = {"plate2d": "plate2d.toml", "tie2d": "tie2d.toml", "tie2d-test": "tie2d.toml",
             "mivelaz-tie-small": "mivelaz_tie_small.toml", "pera-3pb-small": "pera_3pb_small.toml"}
    for name in names:
        sc = quiet(load_scene(ROOT / "scenes" / files[name]))
        if name == "tie2d-test":
            sc = replace(sc, name="tie2d-test", lattice=replace(sc.lattice, cells=TEST_CELLS))
        cases[name] = sc
    return cases


def batch_and_criterion(base: Path, cases: dict, quick: bool, log, exact_runs: dict) -> dict:
    out = {}
    for name, sc in cases.items():
        reps = 1 if quick else (2 if name == "mivelaz-tie-small" else 3)
        variants = {"exact": sc, **{f"delta={d:g}": knob(sc, batch_tolerance=d) for d in DELTAS}}
        runs = timed(variants, base / name, reps, CRACK_FRACTION[name], log)
        # inverse-P: once on the big 3D tie (its time ratio is ~1 and it is not a speed knob)
        runs.update(timed({"inverse-P": knob(sc, criterion="inverse-P")}, base / name,
                          1 if name == "mivelaz-tie-small" else reps, CRACK_FRACTION[name], log))
        ex = runs["exact"]
        exact_runs[name] = ex
        res = {"particles": ex["summary"]["particles"], "beams": ex["summary"]["beams"],
               "free_dofs": ex["summary"]["free_dofs"], "dim": ex["summary"]["dim"],
               "cells": list(sc.lattice.cells), "stop": sc.analysis.stop_displacement,
               "exact": {"events": ex["summary"]["events"], "broken_beams": ex["summary"]["broken_beams"],
                         "wall": ex["wall"], "walls": ex["walls"], "peak": peak_load(ex["curve"], ex["stop"]),
                         "work": work(ex["curve"], ex["stop"]), "cracks": ex["cracks_n"],
                         "spacing": ex["cracks_s"], "stop_reason": ex["summary"]["stop_reason"],
                         "max_residual": ex["summary"]["max_residual"], "timers": ex["timers"]},
               "variants": {}, "curves": {"exact": envelope(ex["curve"])},
               "sawtooth": ex["curve"][:, 2:4].copy()}
        for v, r in runs.items():
            if v == "exact":
                continue
            c = compare(r, ex)
            c.update({"finite": finite_run(r), "max_residual": r["summary"]["max_residual"],
                      "timers": r["timers"], "walls": r["walls"],
                      "stop_reason": r["summary"]["stop_reason"],
                      "deterministic": r.get("deterministic", True)})
            res["variants"][v] = c
            res["curves"][v] = envelope(r["curve"])
        res["finite"] = finite_run(ex) and all(c["finite"] for c in res["variants"].values())
        res["deterministic"] = ex.get("deterministic", True) and \
            all(c["deterministic"] for c in res["variants"].values())
        out[name] = res
    return out


def seed_scatter(base: Path, cases: dict, seeds, log, exact_runs: dict) -> dict:
    """Yardsticks for the batching errors: exact runs of the same scene with other seeds (another
    lattice), and with the rotation strength theta_cr x (1 + 1e-2) (a smooth 1 % perturbation of
    one material parameter, the same lattice)."""
    out = {}
    for name in ("plate2d", "tie2d", "mivelaz-tie-small", "pera-3pb-small", "tie2d-test"):
        if name not in cases:
            continue
        sc = cases[name]
        runs = {seeds[0]: exact_runs[name]}
        runs.update({s: run(replace(sc, seed=s), base / name / f"seed{s}", CRACK_FRACTION[name])
                     for s in seeds[1:]})
        log(f"  seeds {name}: " + ", ".join(f"{s}: {r['summary']['events']} ev" for s, r in runs.items()))
        peaks = np.array([peak_load(r["curve"], r["stop"]) for r in runs.values()])
        works = np.array([work(r["curve"], r["stop"]) for r in runs.values()])
        ref = runs[seeds[0]]
        l2 = [envelope_l2(r["curve"], ref["curve"], r["stop"]) for s, r in runs.items() if s != seeds[0]]
        pert = replace(sc, concrete=replace(sc.concrete, theta_cr=sc.concrete.theta_cr * 1.01))
        pr = run(pert, base / name / "theta_cr_x1.01", CRACK_FRACTION[name])
        pc = compare(pr, ref)
        pd = drift(pr, ref)
        log(f"  theta_cr x 1.01 {name}: J(stop) {pc['jaccard_stop']:.3f}, first different event "
            f"{pd['first_different_event']}")
        out[name] = {"seeds": list(seeds), "peak_cv": float(peaks.std(ddof=1) / peaks.mean()),
                     "work_cv": float(works.std(ddof=1) / works.mean()),
                     "envelope_l2_vs_first": float(np.mean(l2)),
                     "cracks": [r["cracks_n"] for r in runs.values()],
                     "perturbed": {"peak": pc["peak"], "envelope_l2": pc["envelope_l2"], "work": pc["work"],
                                   "jaccard_stop": pc["jaccard_stop"], "cracks": pc["cracks"],
                                   "cracks_ref": pc["cracks_ref"], "spacing_err": pc["spacing_err"],
                                   "first_different_event": pd["first_different_event"],
                                   "errors": pc["errors"]}}
    return out


def refactor_study(base: Path, cases: dict, quick: bool, log) -> dict:
    out = {}
    for name in (["tie2d-test"] if quick else ["tie2d", "tie2d-test"]):
        sc = cases[name]
        variants = {"every=1": knob(sc, refactor_every=1)}
        variants.update({f"tol={t:g}": knob(sc, residual_tol=t) for t in TOLS})
        variants.update({f"every={n}": knob(sc, refactor_every=n) for n in EVERY})
        runs = timed(variants, base / name, 2 if name == "tie2d-test" else 1, CRACK_FRACTION[name], log)
        ref = runs["every=1"]
        default = runs["tol=1e-10"]
        res = {"particles": ref["summary"]["particles"], "cells": list(sc.lattice.cells),
               "ref": {"wall": ref["wall"], "events": ref["summary"]["events"],
                       "refactorizations": ref["summary"]["refactorizations"],
                       "max_residual": ref["summary"]["max_residual"],
                       "refactor_s": ref["timers"].get("refactor", 0.0)},
               "variants": {}}
        for v, r in runs.items():
            if v == "every=1":
                continue
            d = drift(r, ref)
            d["finite"] = finite_run(r)
            d["same_as_default"] = bool(np.array_equal(r["curve"], default["curve"]) and
                                        np.array_equal(r["u1"], default["u1"]))
            res["variants"][v] = d
        res["finite"] = finite_run(ref) and all(d["finite"] for d in res["variants"].values())
        same = [v for v, d in res["variants"].items() if d["same_as_default"]]
        walls = [res["variants"][v]["wall"] for v in same]
        res["noise"] = {"identical_runs": same, "wall_min": min(walls), "wall_max": max(walls)}
        out[name] = res
    return out


def inverse_p_scaling(base: Path, cases: dict, log) -> dict:
    """The inverse-P factor is not invariant under a rescaling of the unit load; exact is."""
    sc = cases["plate2d"]
    out = {}
    for crit in ("exact", "inverse-P"):
        peaks = {}
        for f in (1.0, 10.0):
            r = run(scale_load(knob(sc, criterion=crit), f), base / "scaling" / f"{crit}_x{f:g}")
            peaks[f] = peak_load(r["curve"], None)
        out[crit] = {"peak_x1": peaks[1.0], "peak_x10": peaks[10.0], "change": rel(peaks[10.0], peaks[1.0])}
        log(f"  scaling {crit}: peak {peaks[1.0]:.6g} -> {peaks[10.0]:.6g} with the unit load x10")
    return out


# ====================================================================== verdicts
def first_ok(settings: list[tuple[str, dict]], limit=0.01):
    """The settings (name, errors) whose every error is finite and below ``limit``."""
    ok = []
    for name, errs in settings:
        if all(math.isfinite(e) and e < limit for e in errs.values()):
            ok.append(name)
    return ok


def conclusions(R: dict) -> dict:
    c = {}
    # density: the coarsest whose seed-mean errors in E, nu, peak, work are all < 1 %
    den = R["density"]
    per = [r for r in den["per_n"] if r["n"] != den["ref_n"]]
    ok = [r for r in per if all(abs(r[f"{k}_err"]) < 0.01 for k in ("E", "nu", "peak", "work"))]
    ref_wall = [r for r in den["per_n"] if r["n"] == den["ref_n"]][0]["wall"]
    ok3 = [r for r in per if all(abs(r[f"{k}_err"]) < 0.01 for k in ("E", "nu", "peak"))]
    ok3r = [r["n"] for r in per if all(abs(r[f"{k}_err"]) + 2 * r[f"{k}_se"] < 0.01 for k in ("E", "nu", "peak"))]
    c["density"] = {"ok": [r["n"] for r in ok], "coarsest": min((r["n"] for r in ok), default=None),
                    "speedup": ref_wall / min(ok, key=lambda r: r["n"])["wall"] if ok else None,
                    "ok_without_work": [r["n"] for r in ok3], "ok_without_work_resolved": ok3r,
                    "coarsest_without_work": min((r["n"] for r in ok3), default=None),
                    "speedup_without_work": ref_wall / min(ok3, key=lambda r: r["n"])["wall"] if ok3 else None}
    # batching: the largest delta that keeps every error < 1 % on every scene; and per scene;
    # and the same for the errors of the curve alone (peak, envelope L2, work)
    bat = R["batch"]
    curve_keys = ("peak", "envelope L2", "work")

    def under(errs, keys=None):
        return all(math.isfinite(e) and e < 0.01 for k, e in errs.items() if keys is None or k in keys)

    def errs(s, d):
        return bat[s]["variants"][f"delta={d:g}"]["errors"]

    def speed(s, d):
        v = bat[s]["variants"][f"delta={d:g}"]
        return v["speedup_wall"], v["speedup_solves"]

    passing = [d for d in DELTAS if all(under(errs(s, d)) for s in bat)]
    passing_curve = [d for d in DELTAS if all(under(errs(s, d), curve_keys) for s in bat)]
    per_scene = {}
    for s in bat:
        ok_all = [d for d in DELTAS if under(errs(s, d))]
        ok_curve = [d for d in DELTAS if under(errs(s, d), curve_keys)]
        # the largest delta such that it and every smaller one pass (errors need not be monotone)
        best_all = next((DELTAS[i - 1] for i in range(1, len(DELTAS) + 1)
                         if i == len(DELTAS) or DELTAS[i] not in ok_all), None) if DELTAS[0] in ok_all else None
        best_curve = next((DELTAS[i - 1] for i in range(1, len(DELTAS) + 1)
                           if i == len(DELTAS) or DELTAS[i] not in ok_curve), None) if DELTAS[0] in ok_curve else None
        # against the model's own sensitivity: every error within max(1 %, the error a 1 %
        # change of theta_cr causes, yardstick (b))
        yard = R.get("seeds", {}).get(s, {}).get("perturbed", {}).get("errors")
        best_yard = None
        if yard:
            tol = {k: max(0.01, e if math.isfinite(e) else 0.0) for k, e in yard.items()}
            for d in DELTAS:
                if all(math.isfinite(e) and e <= tol[k] for k, e in errs(s, d).items()):
                    best_yard = d
                else:
                    break
        per_scene[s] = {"all": best_all, "curve": best_curve, "yardstick": best_yard,
                        "speed_yardstick": speed(s, best_yard) if best_yard else None,
                        "speed_all": speed(s, best_all) if best_all else None,
                        "speed_curve": speed(s, best_curve) if best_curve else None}
    best = max(passing) if passing else None
    best_curve = max(passing_curve) if passing_curve else None
    c["batch"] = {"passing": passing, "best": best, "passing_curve": passing_curve,
                  "best_curve": best_curve, "per_scene": per_scene,
                  "speedup": {s: speed(s, best) for s in bat} if best else None,
                  "speedup_curve": {s: speed(s, best_curve) for s in bat} if best_curve else None,
                  "binding": {f"delta={d:g}": {s: [k for k, e in errs(s, d).items()
                                                    if not (math.isfinite(e) and e < 0.01)] for s in bat}
                              for d in DELTAS}}
    # criterion
    c["criterion"] = {"inverse_p_ok": all(all(math.isfinite(e) and e < 0.01
                                               for e in bat[s]["variants"]["inverse-P"]["errors"].values())
                                           for s in bat)}
    # refactorization: the cheapest policy whose drift (lambda, u1, envelope, peak) < 1 %
    ref = R["refactor"]
    c["refactor"] = {}
    for s, res in ref.items():
        good = {v: d for v, d in res["variants"].items()
                if d["first_different_event"] == 0 and max(d["lambda_max_rel"], d["envelope_l2"],
                                                            d["peak"]) < 0.01}
        # the cheapest: fewest refactorizations (the default first among equals); wall times
        # of identical runs differ only by noise
        fastest = min(good, key=lambda v: (good[v]["refactorizations"], v != "tol=1e-10")) if good else None
        c["refactor"][s] = {"ok": sorted(good), "fastest": fastest,
                            "speedup": good[fastest]["speedup_wall"] if fastest else None}
    return c


# ====================================================================== figures
def _fig(w, h):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(w, h), dpi=110)
    FigureCanvasAgg(fig)
    return fig


FLOOR = 1e-4      # errors (%) below this are drawn at it on log axes


def figures(R: dict, figdir: Path) -> dict:
    figdir.mkdir(parents=True, exist_ok=True)
    files = {}
    # --- density
    den = R["density"]
    fig = _fig(10, 7)
    labels = {"E": "E_x (homogenized)", "nu": "nu_x (homogenized)", "peak": "peak load",
              "work": "work of fracture (to 10 % of the peak)"}
    for i, k in enumerate(("E", "nu", "peak", "work")):
        ax = fig.add_subplot(2, 2, i + 1)
        per = [r for r in den["per_n"] if r["n"] != den["ref_n"]]
        w = [r["wall"] for r in per]
        e = [100 * r[f"{k}_err"] for r in per]
        sd = [100 * r[f"{k}_sd"] for r in per]
        ax.errorbar(w, e, yerr=sd, fmt="o-", capsize=3, label="seed mean (bars: seed s.d.)")
        for r, x, y in zip(per, w, e):
            ax.annotate(f"{r['n']}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
        for row in den["rows"]:
            if row["n"] != den["ref_n"]:
                ax.plot(row["wall"], 100 * (row[k] - den["ref"][k]) / den["ref"][k], ".", color="0.6", ms=3)
        ax.axhspan(-1, 1, color="g", alpha=0.08, label="+-1 %")
        band = 100 * den["ref_sd"][k]
        ax.axhspan(-band, band, color="0.5", alpha=0.15, label=f"reference seed s.d. ({band:.2g} %)")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xscale("log")
        ax.set_xlabel("wall time per run (s)")
        ax.set_ylabel("error vs reference (%)")
        ax.set_title(labels[k], fontsize=9)
        if i == 0:
            ax.legend(fontsize=6)
    fig.suptitle(f"Lattice density: plate 0.2 x 0.1 m, cells (2n, n) (labels: n), "
                 f"reference n = {den['ref_n']}", fontsize=9)
    fig.tight_layout()
    files["density"] = _save(fig, figdir / "density.png")
    # --- batching: wall time ratio against each error
    bat = R["batch"]
    metrics = ["peak", "envelope L2", "work", "1 - Jaccard", "crack count", "crack spacing"]
    fig = _fig(11, 6.5)
    for i, m in enumerate(metrics):
        ax = fig.add_subplot(2, 3, i + 1)
        for j, (s, res) in enumerate(bat.items()):
            xs, ys, ns = [], [], []
            for d in DELTAS:
                c = res["variants"][f"delta={d:g}"]
                xs.append(max(100 * c["errors"][m], FLOOR) if math.isfinite(c["errors"][m]) else np.nan)
                ys.append(1.0 / c["speedup_wall"])
                ns.append(1.0 / c["speedup_solves"])
            ax.plot(xs, ys, "o-", color=f"C{j}", label=f"{s}: wall", ms=4, lw=1)
            ax.plot(xs, ns, "o:", color=f"C{j}", mfc="none", label=f"{s}: solves", ms=4, lw=0.8)
            for x, y, d in zip(xs, ns, DELTAS):
                ax.annotate(f"{d:g}", (x, y), textcoords="offset points", xytext=(3, -8), fontsize=5)
        ax.axvline(1.0, color="r", lw=0.7, ls="--")
        ax.set_xscale("log")
        ax.set_xlabel(f"{m} (%)" if m == "1 - Jaccard" else f"{m} error (%)")
        ax.set_ylabel("cost / exact")
        if i == 0:
            ax.legend(fontsize=5, ncol=2)
    fig.suptitle("Batched breaking: cost against error; filled: wall time, hollow: solves "
                 "(labels: delta); red: 1 %; errors below "
                 f"{FLOOR:g} % drawn at it", fontsize=9)
    fig.tight_layout()
    files["batch"] = _save(fig, figdir / "batch.png")
    # --- batching and criterion: envelope curves
    fig = _fig(11, 6.5)
    for i, (s, res) in enumerate(bat.items()):
        ax = fig.add_subplot(2, 3, i + 1)
        st = np.asarray(res["sawtooth"])
        ax.plot(1e3 * np.r_[0, st[:, 0]], 1e-3 * np.r_[0, st[:, 1]], color="0.75", lw=0.5,
                label="exact, saw-tooth")
        for v, (x, y) in res["curves"].items():
            ax.plot(1e3 * np.asarray(x), 1e-3 * np.asarray(y), lw=1.6 if v == "exact" else 0.9,
                    ls="--" if v == "inverse-P" else "-", label=v)
        ax.set_title(s, fontsize=9)
        ax.set_xlabel("displacement (mm)")
        ax.set_ylabel("envelope force (kN)")
        if i == 0:
            ax.legend(fontsize=6)
    fig.suptitle("Envelope curves (running max) of the exact, batched and inverse-P runs; grey: the exact "
                 "saw-tooth", fontsize=9)
    fig.tight_layout()
    files["curves"] = _save(fig, figdir / "curves.png")
    # --- criterion
    fig = _fig(7, 4)
    ax = fig.add_subplot(1, 1, 1)
    for i, (s, res) in enumerate(bat.items()):
        c = res["variants"]["inverse-P"]
        for m, mk in (("peak", "o"), ("envelope L2", "s"), ("1 - Jaccard", "^")):
            ax.plot(max(100 * c["errors"][m], FLOOR), 1 / c["speedup_wall"], mk, color=f"C{i}",
                    label=f"{s}: {m}")
    ax.axvline(1.0, color="r", lw=0.7, ls="--")
    ax.set_xscale("log")
    ax.set_xlabel("error of inverse-P against exact (%)")
    ax.set_ylabel("wall time / exact")
    ax.legend(fontsize=5, ncol=2)
    ax.set_title("Criterion: inverse-P against exact", fontsize=9)
    fig.tight_layout()
    files["criterion"] = _save(fig, figdir / "criterion.png")
    # --- refactorization
    ref = R["refactor"]
    fig = _fig(10, 4)
    for i, (s, res) in enumerate(ref.items()):
        ax = fig.add_subplot(1, len(ref), i + 1)
        same = [v for v, d in res["variants"].items() if d["same_as_default"]]
        for v, d in res["variants"].items():
            if v in same and v != "tol=1e-10":
                continue
            label = f"{', '.join(same)} (the same run)" if v == "tol=1e-10" and len(same) > 1 else v
            err = max(d["lambda_max_rel"], d["envelope_l2"], d["u1_rel"] if math.isfinite(d["u1_rel"]) else 0)
            ax.plot(max(err, 1e-17), 1 / d["speedup_wall"], "o", ms=4)
            ax.annotate(label, (max(err, 1e-17), 1 / d["speedup_wall"]), textcoords="offset points",
                        xytext=(3, 3 if v != "tol=1e-10" else -9), fontsize=6)
        ax.axhline(1.0, color="0.5", lw=0.5)
        ax.set_xscale("log")
        ax.set_xlabel("drift error vs refactor_every = 1 (max of lambda, u1, envelope)")
        ax.set_ylabel("wall time / (refactor_every = 1)")
        ax.set_title(f"{s} ({res['particles']} particles, {res['ref']['events']} events)", fontsize=9)
    fig.suptitle("Refactorization policy", fontsize=9)
    fig.tight_layout()
    files["refactor"] = _save(fig, figdir / "refactor.png")
    return files


def _save(fig, path: Path) -> Path:
    fig.savefig(path)
    return path


# ====================================================================== report
def pct(x, digits=2):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    v = 100 * x
    if v == 0:
        return "0"
    if abs(v) < 10 ** -digits:
        return f"{v:.1e} %"
    return f"{v:.{digits}f} %"


def fmt_s(x):
    return "n/a" if x is None or not math.isfinite(x) else (f"{x:.3g}" if x < 10 else f"{x:.1f}")


def report(R: dict, files: dict, doc: Path, quick: bool) -> str:
    rel_fig = {k: os.path.relpath(v, doc.parent) for k, v in files.items()}
    m = R["machine"]
    C = R["conclusions"]
    L = []
    A = L.append
    A("# Speed against error")
    A("")
    if quick:
        A("**QUICK SMOKE RUN (`--quick`): reduced densities, seeds and scenes; not the report.**")
        A("")
    A("Every knob of tdem that buys speed, measured against the error it costs. Generated by "
      "`tools/speed_vs_error.py` (do not edit by hand; rerun it).")
    A("")
    A(f"Machine: {m['cpu']}, {m['cores']} cores shared with other jobs (load average "
      f"{m['load_start']:.2f} at the start, {m['load_end']:.2f} at the end), runs under "
      f"`nice -n 10`; Python {m['python']}, numpy {m['numpy']}, scipy {m['scipy']}; tdem at "
      f"commit {m['commit']}" + (f" with local changes in tdem/ ({m['tdem_dirty']})" if m["tdem_dirty"] else "")
      + (f" (at the end: {m['commit_end']}; modules were loaded at the start)" if m.get("commit_end") != m["commit"] else "")
      + f"; {m['date']}; the whole study took {R['total_s'] / 60:.1f} min.")
    A("")
    A("Wall times are `run_scene` wall times (lattice, factorization, event loop, outputs; "
      "no VTU, no renders). Ratios are measured in one process with the runs interleaved, "
      "the smallest of the repeats kept; every repeat was bitwise identical to the first: "
      f"**{'yes' if all(r['deterministic'] for r in R['batch'].values()) else 'NO'}**.")
    A("")
    # ---- conclusion first
    A("## Conclusion: the setting that keeps every error under 1 %")
    A("")
    cd = C["density"]
    den = R["density"]
    A("| knob | setting that keeps every error < 1 % | speed it buys there |")
    A("|---|---|---|")
    if cd["coarsest"]:
        r = [x for x in den["per_n"] if x["n"] == cd["coarsest"]][0]
        A(f"| lattice density (plate) | n = {cd['coarsest']} cells per 0.1 m "
          f"({r['particles']} particles; seed means, see the seed scatter below) | "
          f"{cd['speedup']:.1f}x against the reference n = {den['ref_n']} |")
    else:
        A(f"| lattice density (plate), all four errors | none of n = {', '.join(str(r['n']) for r in den['per_n'] if r['n'] != den['ref_n'])} "
          f"(seed means against n = {den['ref_n']}); the work of fracture is binding: it does not "
          f"converge, it scales like n^{den['slopes']['work']:.2f} | - |")
    if cd["coarsest_without_work"] and cd["coarsest_without_work"] != cd["coarsest"]:
        r = [x for x in den["per_n"] if x["n"] == cd["coarsest_without_work"]][0]
        A(f"| lattice density (plate), E, nu and peak only | n = {cd['coarsest_without_work']} cells per 0.1 m "
          f"({r['particles']} particles) | {cd['speedup_without_work']:.1f}x against the reference n = {den['ref_n']} |")
    A("| criterion | `exact` only (inverse-P: " + ("within 1 %" if C["criterion"]["inverse_p_ok"] else
      "errors of tens of %") + ") | none: inverse-P costs the same per event |")
    for s, cr in C["refactor"].items():
        if cr["fastest"]:
            A(f"| refactorization ({s}) | every policy tried ({', '.join(cr['ok'])}); cheapest: "
              f"`{cr['fastest']}` (no refactorization) | {cr['speedup']:.2f}x wall against refactor_every = 1 |")
    cb = C["batch"]
    for key, label in (("", "every error"), ("_curve", "the curve's errors (peak, envelope L2, work)")):
        b = cb["best" + key]
        if b:
            sp = ", ".join(f"{s}: {w:.2f}x wall, {n:.2f}x solves" for s, (w, n) in cb["speedup" + key].items())
            A(f"| batched breaking, {label}, every scene | batch_tolerance = {b:g} | {sp} |")
        else:
            A(f"| batched breaking, {label}, every scene | none of " + ", ".join(f"{d:g}" for d in DELTAS) +
              " | - |")
    A("")
    noise = max(r["noise"]["wall_max"] / r["noise"]["wall_min"] - 1.0 for r in R["refactor"].values())
    flat = [abs(v["speedup_wall"] - 1.0) for r in R["batch"].values()
            for k, v in r["variants"].items() if k.startswith("delta=") and abs(v["speedup_solves"] - 1) < 0.015]
    A(f"Wall-time ratios are noisy on this shared machine: single identical runs (the "
      f"refactorization tolerances that never trigger, section 3) differ by up to {100 * noise:.0f} %; "
      "the batching ratios, minima over 2-3 interleaved repeats, still stray by up to "
      f"{100 * max(flat, default=0.0):.0f} % from 1 where the solve count does not change "
      "(delta = 1e-4). The solve count is the noise-free measure of what batching buys; a "
      "wall speed-up below 1 at 1.00x solves is noise.")
    A("")
    A("Batched breaking per scene: the largest delta that, with every smaller delta tried, keeps the "
      "errors under 1 %:")
    A("")
    A("| scene | every error: delta | speed-up wall / solves | curve errors only: delta | speed-up wall / solves | every error within max(1 %, a 1 % theta_cr change): delta | speed-up wall / solves |")
    A("|---|---|---|---|---|---|---|")
    for s, v in cb["per_scene"].items():
        def cell(d, sp):
            return ("none", "-") if d is None else (f"{d:g}", f"{sp[0]:.2f}x / {sp[1]:.2f}x")
        a, b = cell(v["all"], v["speed_all"]), cell(v["curve"], v["speed_curve"])
        y = cell(v.get("yardstick"), v.get("speed_yardstick"))
        A(f"| {s} | {a[0]} | {a[1]} | {b[0]} | {b[1]} | {y[0]} | {y[1]} |")
    A("")
    A(_batch_words(R))
    A("")
    # ---- density
    A("## 1. Lattice density")
    A("")
    A(f"Plate in uniaxial tension (`tests/helpers.plate`: 0.2 m x 0.1 m x 0.1 m, cells (2n, n), "
      f"randomness 1, run to break-through), n cells per 0.1 m (10 n per metre). Seeds "
      f"{den['seeds']} per density; reference n = {den['ref_n']} with seeds {den['ref_seeds']}. "
      "E_x and nu_x from `tdem.homogenize.homogenize` (virtual tension along x); peak load = the "
      "largest force; work of fracture = the external work along the saw-tooth path (each "
      "segment on its secant: the sum of the energies released by the breaks, see `work()`) up to "
      "the first event after the peak whose force is below 10 % of the peak (the stop rule "
      "`stop_force_drop = 0.1` applied after the fact); the work to break-through is shown too. Errors: seed mean against the "
      "reference's seed mean (signed); scatter: the seed standard deviation, relative to the "
      "reference mean; ± two standard errors of the difference of the two seed means. All runs broke through (`disconnected`): "
      f"**{'yes' if den['all_broken_through'] else 'NO'}**; NaN anywhere: "
      f"**{'none' if den['finite'] else 'YES'}**.")
    A("")
    A("| n | particles | events | run (s) | homog. (s) | E err | E s.d. | nu err | nu s.d. | peak err | peak s.d. | work err | work s.d. | work to break-through: err | s.d. |")
    A("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in den["per_n"]:
        tag = " (ref)" if r["n"] == den["ref_n"] else ""
        A(f"| {r['n']}{tag} | {r['particles']} | {r['events']:.0f} | {fmt_s(r['wall'])} | {fmt_s(r['hom_s'])} | "
          + " | ".join(f"{pct(r[k + '_err'])}" + (f" ± {pct(2 * r[k + '_se'])}" if r[k + '_se'] else "")
                     + f" | {pct(r[k + '_sd'])}" for k in ("E", "nu", "peak", "work", "work_bt")) + " |")
    A("")
    A(f"Reference values (mean of {len(den['ref_seeds'])} seeds): E_x = {den['ref']['E'] / 1e9:.3f} GPa, "
      f"nu_x = {den['ref']['nu']:.4f}, peak = {den['ref']['peak'] / 1e3:.3f} kN, "
      f"work = {den['ref']['work']:.4g} J (to break-through {den['ref']['work_bt']:.4g} J). The "
      f"reference's own seed scatter (s.d./mean): E {pct(den['ref_sd']['E'])}, nu "
      f"{pct(den['ref_sd']['nu'])}, peak {pct(den['ref_sd']['peak'])}, work "
      f"{pct(den['ref_sd']['work'])} (to break-through {pct(den['ref_sd']['work_bt'])}); the "
      f"standard error of the reference mean is that divided by "
      f"sqrt({len(den['ref_seeds'])}).")
    A("")
    A(f"![density]({rel_fig['density']})")
    A("")
    A(_density_words(R))
    A("")
    # ---- criterion
    A("## 2. Criterion: exact against inverse-P")
    A("")
    A("`exact` solves P(lambda) = 1 (MODEL.md section 3); `inverse-P` takes lambda = 1/P(u1), "
      "the paper's form, exact only for a criterion of degree one. Same scenes and metrics as "
      "the batching study (section 4).")
    A("")
    A("| scene | events | wall / exact | peak err | envelope L2 | work err | Jaccard (mid) | Jaccard (stop) | cracks (exact) | spacing err |")
    A("|---|---|---|---|---|---|---|---|---|---|")
    for s, res in R["batch"].items():
        c = res["variants"]["inverse-P"]
        A(f"| {s} | {c['events']} ({res['exact']['events']}) | {1 / c['speedup_wall']:.2f} | {pct(c['peak'])} | "
          f"{pct(c['envelope_l2'])} | {pct(c['work'])} | {c['jaccard_half']:.3f} | {c['jaccard_stop']:.3f} | "
          f"{c['cracks']} ({c['cracks_ref']}) | {pct(c['spacing_err'])} |")
    A("")
    sc = R["scaling"]
    A(f"Scale dependence (plate2d, the imposed unit displacement multiplied by 10): the exact "
      f"peak changes by {pct(sc['exact']['change'], 3)} (round-off), the inverse-P peak by "
      f"{pct(sc['inverse-P']['change'])} ({sc['inverse-P']['peak_x1'] / 1e3:.3f} kN -> "
      f"{sc['inverse-P']['peak_x10'] / 1e3:.3f} kN). inverse-P is exact only when the unit load "
      "happens to be the critical one (P(u1) = 1): its answer depends on the arbitrary amplitude "
      "of the load pattern in the scene file. It is not a speed knob (one solve per event "
      "either way) and it is not an approximation that converges to anything; keep it for "
      "comparisons with the paper only.")
    A("")
    A(f"![criterion]({rel_fig['criterion']})")
    A("")
    # ---- refactorization
    A("## 3. Refactorization policy")
    A("")
    A("Reference: `refactor_every = 1` (a fresh CHOLMOD factorization of the current K at every "
      "event, no downdate drift). Drift error: the largest relative difference of the load "
      "factor over the events (same beam broken at every event: checked), the relative L2 "
      "difference of the final unit solution u1 (last snapshot), the envelope L2 and the peak. "
      "`tol=` sets `residual_tol` (refactorize when ||K u - f|| / ||f|| exceeds it; 1e-13 and "
      "1e-14 are probes below the asked range), `every=N` sets `refactor_every`.")
    A("")
    for s, res in R["refactor"].items():
        A(f"**{s}** (cells {tuple(res['cells'])}, {res['particles']} particles, {res['ref']['events']} events; "
          f"reference: {res['ref']['refactorizations']} refactorizations, {fmt_s(res['ref']['wall'])} s of "
          f"which {fmt_s(res['ref']['refactor_s'])} s refactorizing, max residual "
          f"{res['ref']['max_residual']:.2g}):")
        A("")
        A("| policy | refactorizations | max residual | wall (s) | speed-up | lambda drift | u1 drift | envelope L2 | peak err | same beams |")
        A("|---|---|---|---|---|---|---|---|---|---|")
        for v, d in res["variants"].items():
            A(f"| {v} | {d['refactorizations']} | {d['max_residual']:.2g} | {fmt_s(d['wall'])} | "
              f"{d['speedup_wall']:.2f}x | {d['lambda_max_rel']:.2g} | {d['u1_rel']:.2g} | "
              f"{d['envelope_l2']:.2g} | {d['peak']:.2g} | "
              f"{'yes' if d['first_different_event'] == 0 else 'from event ' + str(d['first_different_event'])} |")
        A("")
    A(f"![refactor]({rel_fig['refactor']})")
    A("")
    A(_refactor_words(R))
    A("")
    # ---- batching
    A("## 4. Batched breaking")
    A("")
    A("`batch_tolerance = delta`: one event (one solve) breaks every beam whose critical factor "
      "is within (1 + delta) of the minimum, all at the minimum's load. Metrics against the "
      "exact run (delta = 0) of the same scene and seed:")
    A("")
    A("- **peak**: the envelope at the stop displacement (plate: the largest force), relative;")
    A("- **envelope L2**: envelope = running max of the force against the running max of the "
      f"displacement (`tdem.plots.envelope`) from the origin, interpolated linearly on {GRID} "
      "points over [0, D] (D: the stop displacement, or the smaller reach); "
      "||e - e_exact||_2 / ||e_exact||_2;")
    A("- **work**: the external work along the saw-tooth path to the stop (cut at the stop "
      "displacement), relative;")
    A("- **Jaccard** |A n B| / |A u B| of the broken-beam sets at equal (running-max) "
      "displacement: *mid* at D/2 and *stop* at D (the stop displacement); plate: *mid* at the "
      "peak displacement (the pre-peak damage) and *stop* the final sets at break-through; "
      "**1 - Jaccard(stop)** enters the 1 % verdict;")
    A("- **cracks**: from cracks.csv at the last snapshot, the macro-cracks whose projected area "
      "(area x |n_x|) is at least 50 % of the cross-section (ties and plate: cracks that cross "
      "most of the section; the 3PB beam: 10 %, flexural cracks), their count and mean spacing "
      "(mean gap of the sorted centroids x). Caveat: a tdem macro-crack is a connected set of "
      "broken facets, and in the ties debonded interface facets along the bars join transverse "
      "cracks into crack systems, so the count is of connected crack systems.")
    A("")
    A("| scene | cells | particles | exact: events / wall (s) | stop |")
    A("|---|---|---|---|---|")
    for s, res in R["batch"].items():
        A(f"| {s} | {tuple(res['cells'])} | {res['particles']} | {res['exact']['events']} / "
          f"{fmt_s(res['exact']['wall'])} | {res['exact']['stop_reason']}"
          + (f" ({res['stop'] * 1e3:g} mm)" if res["stop"] else "") + " |")
    A("")
    A("| scene | delta | events (solves) | broken beams | events breaking 2+ beams | speed-up solves | speed-up wall (cpu) | peak err | envelope L2 | work err | Jaccard mid / stop | cracks (exact) | spacing err | all < 1 % |")
    A("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for s, res in R["batch"].items():
        A(f"| {s} | 0 | {res['exact']['events']} | {res['exact']['broken_beams']} | 0 | 1 | 1 | - | - | - | - | "
          f"{res['exact']['cracks']} | - | - |")
        for d in DELTAS:
            c = res["variants"][f"delta={d:g}"]
            ok = all(math.isfinite(e) and e < 0.01 for e in c["errors"].values())
            A(f"| {s} | {d:g} | {c['events']} | {c['broken_beams']} | {c['multi_events']} | {c['speedup_solves']:.2f}x | "
              f"{c['speedup_wall']:.2f}x ({c['speedup_cpu']:.2f}x) | {pct(c['peak'])} | {pct(c['envelope_l2'])} | {pct(c['work'])} | "
              f"{c['jaccard_half']:.3f} / {c['jaccard_stop']:.3f} | {c['cracks']} ({c['cracks_ref']}) | "
              f"{pct(c['spacing_err'])} | {'yes' if ok else 'no'} |")
    A("")
    if R.get("seeds"):
        A("Yardsticks, exact runs only: (a) the seed-to-seed scatter (same scene, seeds "
          f"{next(iter(R['seeds'].values()))['seeds']}: another lattice each); (b) the same lattice "
          "with the rotation strength theta_cr x 1.01, a smooth 1 % change of one material "
          "parameter, against the exact run:")
        A("")
        A("| scene | (a) peak s.d./mean | (a) work s.d./mean | (a) envelope L2 vs seed 1 | (a) crack counts | (b) peak err | (b) envelope L2 | (b) Jaccard stop | (b) cracks (exact) | (b) first event that differs |")
        A("|---|---|---|---|---|---|---|---|---|---|")
        for s, v in R["seeds"].items():
            p = v["perturbed"]
            A(f"| {s} | {pct(v['peak_cv'])} | {pct(v['work_cv'])} | {pct(v['envelope_l2_vs_first'])} | "
              f"{v['cracks']} | {pct(p['peak'])} | {pct(p['envelope_l2'])} | {p['jaccard_stop']:.3f} | "
              f"{p['cracks']} ({p['cracks_ref']}) | {p['first_different_event'] or 'none'} |")
        A("")
    A("Where the time goes (seconds per phase of the event loop, `Predictor.timers`; the rest of "
      "the wall time is lattice building, the first factorization and the outputs):")
    A("")
    A("| scene | setting | wall | solve | kernels | downdate | connectivity | refactor |")
    A("|---|---|---|---|---|---|---|---|")
    for s, res in R["batch"].items():
        rows = [("exact", res["exact"]["wall"], res["exact"]["timers"])]
        c = res["variants"][f"delta={DELTAS[-1]:g}"]
        rows.append((f"delta={DELTAS[-1]:g}", c["wall"], c["timers"]))
        for name, w, t in rows:
            A(f"| {s} | {name} | {fmt_s(w)} | " + " | ".join(fmt_s(t.get(k, 0.0)) for k in
                                                             ("solve", "kernels", "downdate", "connectivity", "refactor")) + " |")
    A("")
    big = max(R["batch"], key=lambda k: R["batch"][k]["variants"][f"delta={DELTAS[-1]:g}"]["speedup_solves"])
    v, e = R["batch"][big]["variants"][f"delta={DELTAS[-1]:g}"], R["batch"][big]["exact"]
    if v["timers"] and e["timers"]:
        A(f"Why the wall time gains less than the solves: a batch saves solves and kernel launches, "
          f"but every broken beam is still its own rank-{6 if R['batch'][big]['dim'] == 3 else 3} "
          f"downdate. In {big} at delta = {DELTAS[-1]:g} the solves fall {v['speedup_solves']:.2f}x, "
          f"the downdates take {fmt_s(v['timers'].get('downdate', 0))} s against "
          f"{fmt_s(e['timers'].get('downdate', 0))} s exact, "
          f"{100 * v['timers'].get('downdate', 0) / v['wall']:.0f} % of the batched run's wall time. "
          "")
        A("")
    A(f"![batch]({rel_fig['batch']})")
    A("")
    A(f"![curves]({rel_fig['curves']})")
    A("")
    # ---- stability
    A("## 5. Stability under the knobs")
    A("")
    fin = all(r["finite"] for r in R["batch"].values()) and all(r["finite"] for r in R["refactor"].values()) \
        and R["density"]["finite"]
    A(f"No NaN or inf in any curve.csv, summary or final u1 of the study: **{'yes' if fin else 'NO'}**. "
      "No run raised (a singular factor raises `NumericalError`). Largest residual of any run: "
      f"{R['max_residual_all']:.2g}.")
    A("")
    A("`tests/test_knobs.py` runs each knob at its extreme on the small case `tie2d-test` (tie2d "
      f"at cells {TEST_CELLS}): batch_tolerance {DELTAS[-1]:g}, residual_tol 1e-6 and 1e-12, "
      "refactor_every 1, inverse-P; it checks no NaN, the residual below the tolerance in force, and "
      "the curve against the exact run within the bounds measured here (tie2d-test rows above) "
      "times a safety margin, stated in the test.")
    A("")
    return "\n".join(L) + "\n"


def _density_words(R):
    den = R["density"]
    per = [r for r in den["per_n"] if r["n"] != den["ref_n"]]
    cd = R["conclusions"]["density"]
    worst_sd = max(r["peak_sd"] for r in per)
    s = []
    if cd["coarsest"]:
        s.append(f"The coarsest density whose seed means are within 1 % of the reference in E, nu, "
                 f"peak and work is n = {cd['coarsest']} ({cd['speedup']:.1f}x faster per run than "
                 f"the reference).")
    else:
        s.append("No density tried has all four seed-mean errors within 1 % of the reference.")
    bad = {k: [r["n"] for r in per if abs(r[f"{k}_err"]) >= 0.01] for k in ("E", "nu", "peak", "work")}
    if cd["coarsest_without_work"]:
        s.append(f"In E, nu and peak alone, n = {cd['ok_without_work']} are within 1 % (seed means)"
                 + (f", and n = {cd['ok_without_work_resolved']} are so even with two standard errors added."
                    if cd["ok_without_work_resolved"] else
                    "; with two standard errors added none is resolved within 1 %: the seed scatter of "
                    "the peak needs more seeds than used here."))
    s.append("Densities failing 1 % per quantity: " +
             "; ".join(f"{k}: {v if v else 'none'}" for k, v in bad.items()) + ".")
    s.append(f"The seed scatter of a single run's peak load is up to {pct(worst_sd)} (s.d.) "
             f"at these densities and {pct(den['ref_sd']['peak'])} at the reference: a single run "
             "is only as good as that scatter, whatever the density; the 1 % verdict is on seed "
             "means.")
    sl = den["slopes"]
    s.append(f"The work of fracture does not converge with the density: its seed means fall like "
             f"n^{sl['work']:.2f} (to break-through n^{sl['work_bt']:.2f}; the peak load: "
             f"n^{sl['peak']:.3f}). A perfectly brittle beam releases an energy proportional to "
             "its own volume and the crack is one cell wide, so the dissipated energy per unit "
             "crack area scales with the cell size: the lattice's fracture energy is a property "
             "of the density (to be calibrated, as the strength is), not a discretization error "
             "that a finer lattice removes. No density is within 1 % of another in work, and none "
             "can be. The work to break-through adds the last ligament: after the main crack the "
             "halves can hang on a few beams that bend rather than stretch and break only at "
             "several times the peak displacement, whose release energy (1/2 F d at a large d) "
             "then dominates the sum (s.d. of tens to thousands of per cent at some densities).")
    return " ".join(s)


def _refactor_words(R):
    s = []
    for name, res in R["refactor"].items():
        v = res["variants"]
        never = [k for k, d in v.items() if k.startswith("tol=") and d["refactorizations"] == 0]
        same = [k for k in never if v[k]["same_as_default"]]
        worst = max(max(d["lambda_max_rel"], d["u1_rel"] if math.isfinite(d["u1_rel"]) else 0.0,
                        d["envelope_l2"], d["peak"]) for d in v.values())
        s.append(f"{name}: the residual of the downdated factor stays at or below "
                 f"{max(d['max_residual'] for d in v.values()):.1g}, so {', '.join(never) or 'no tolerance'} "
                 "never refactorize" + (f" ({', '.join(same)}: bitwise the same run as the default)"
                                        if same else "") +
                 f"; the drift against a fresh factorization at every event is {worst:.1g} at most "
                 "(load factor, u1, envelope, peak), far below 1 %. "
                 f"Identical runs took {fmt_s(res['noise']['wall_min'])}-{fmt_s(res['noise']['wall_max'])} s: "
                 "that spread is the timing noise of this machine.")
    s.append("Refactorizing buys no accuracy on these scenes and only costs time: the default "
             "(residual_tol 1e-10, refactor_every 0) is the fast end, and a tolerance anywhere in "
             "1e-6..1e-12 is the same run. Drift would matter only on much longer runs; the "
             "residual check (recorded as max_residual) is what guards them.")
    return " ".join(s)


def _batch_words(R):
    cb = R["conclusions"]["batch"]
    s = []
    for d, per in cb["binding"].items():
        fails = {sc: m for sc, m in per.items() if m}
        if fails:
            s.append(f"{d} fails 1 % on " + "; ".join(f"{sc} ({', '.join(m)})" for sc, m in fails.items()) + ".")
        else:
            s.append(f"{d} keeps every error under 1 % on every scene.")
    seeds = R.get("seeds", {})
    robust = [sc for sc, v in seeds.items() if v["perturbed"]["jaccard_stop"] >= 0.99]
    fragile = [sc for sc, v in seeds.items() if v["perturbed"]["jaccard_stop"] < 0.99]
    fragile_j = ", ".join(f"{sc}: {seeds[sc]['perturbed']['jaccard_stop']:.3f}" for sc in fragile)
    out = ("Batched breaking (delta = 1e-4 is a probe below the asked set): " + " ".join(s) +
           " The crack-pattern errors (Jaccard, crack count and spacing) fail first. The exact "
           "event sequence is robust to round-off (section 3: the same beam at every event)"
           + (f"; a smooth 1 % change of theta_cr (yardstick (b), section 4) leaves the broken "
              f"set of {', '.join(robust)} within Jaccard 0.99" if robust else "")
           + (f", but not that of {', '.join(fragile)} "
              f"(Jaccard {fragile_j}): there the crack pattern moves with the material data too, "
              "and the last column of the table above compares batching with that" if fragile else "") + ".")
    bat = R["batch"]
    for sc, res in bat.items():
        v = res["variants"].get(f"delta={DELTAS[0]:g}")
        if v and v["first_batch"] and v["first_batch"]["never_in_ref"] and v["jaccard_stop"] < 0.99:
            fb = v["first_batch"]
            out += (f" In {sc} at delta = {DELTAS[0]:g} a single batch (event {fb['event']}, beams "
                    f"{fb['beams']}) broke {fb['never_in_ref']} beam(s) that the exact run never "
                    "breaks (the first break unloads them), and that one out-of-turn break "
                    f"re-routed the later cracking: Jaccard {v['jaccard_stop']:.3f}, "
                    f"{v['cracks']} crack systems against {v['cracks_ref']}, while the curve "
                    f"moved by {pct(v['envelope_l2'])} (envelope L2).")
            break
    return out


# ====================================================================== main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a smoke run: small sizes, out/ only")
    ap.add_argument("--out", type=Path, default=None, help="run folders and results.json")
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite the report and figures from the results.json of a previous run")
    args = ap.parse_args(argv)
    quick = args.quick
    base = args.out or (ROOT / "out" / ("speed_vs_error_quick" if quick else "speed_vs_error"))
    doc = base / "speed-vs-error.md" if quick else ROOT / "docs" / "speed-vs-error.md"
    figdir = base / "figures" if quick else ROOT / "docs" / "figures" / "speed"
    base.mkdir(parents=True, exist_ok=True)
    if args.report_only:
        R = json.loads((base / "results.json").read_text())
        R["conclusions"] = conclusions(R)
        files = figures(R, figdir)
        doc.write_text(report(R, files, doc, quick))
        print(f"rewrote {doc} from {base / 'results.json'}")
        return 0

    import taichi as ti
    ti.init(arch=ti.cpu, default_fp=ti.f64, log_level=ti.ERROR)
    # import every module used now: others edit tdem/ while the study runs, and a module
    # imported late could come from another version than those already loaded
    import tdem.cracks, tdem.homogenize, tdem.io, tdem.run, tdem.scene  # noqa: F401,E401
    import logging
    logging.getLogger("tdem").setLevel(logging.ERROR)
    t0 = time.perf_counter()

    def log(msg):
        print(f"[{time.perf_counter() - t0:7.1f} s] {msg}", flush=True)

    R = {"machine": machine(), "quick": quick}
    cases = scene_cases(quick)
    log("warm-up")
    warm_up(base / "warmup", log)
    log("batching and criterion")
    exact_runs: dict = {}
    R["batch"] = batch_and_criterion(base / "batch", cases, quick, log, exact_runs)
    log("seed scatter and a 1 % perturbation")
    R["seeds"] = seed_scatter(base / "seeds", cases, (1, 2, 3), log, exact_runs)
    exact_runs.clear()
    log("inverse-P scaling")
    R["scaling"] = inverse_p_scaling(base, cases, log)
    log("refactorization")
    R["refactor"] = refactor_study(base / "refactor", cases, quick, log)
    log("density")
    if quick:
        R["density"] = density_study(base / "density", (10, 20), 40, (1, 2), (1, 2), log)
    else:
        R["density"] = density_study(base / "density", (10, 15, 20, 30, 40, 60, 80, 120), 160,
                                     (1, 2, 3, 4, 5, 6), (1, 2, 3, 4), log)
    R["max_residual_all"] = max(
        [r["exact"]["max_residual"] for r in R["batch"].values()] +
        [c["max_residual"] for r in R["batch"].values() for c in r["variants"].values()] +
        [d["max_residual"] for r in R["refactor"].values() for d in r["variants"].values()] +
        [r["max_residual"] for r in R["density"]["rows"]])
    R["conclusions"] = conclusions(R)
    R["machine"]["load_end"] = os.getloadavg()[0]
    end = machine()
    R["machine"]["commit_end"], R["machine"]["tdem_dirty_end"] = end["commit"], end["tdem_dirty"]
    R["total_s"] = time.perf_counter() - t0
    files = figures(R, figdir)
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(report(R, files, doc, quick))
    with open(base / "results.json", "w") as fh:
        json.dump(R, fh, indent=1, default=_json)
    log(f"wrote {doc} and {base / 'results.json'}")
    return 0


def _json(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, tuple):
        return list(o)
    return str(o)


if __name__ == "__main__":
    sys.exit(main())
