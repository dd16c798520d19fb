"""The speed-against-error study of tdem's knobs (docs/speed-vs-error.md,
tools/bench/speed_vs_error.py): lattice density against a fine reference, batched breaking and the
inverse-P criterion against exact runs, the refactorization policy against a fresh factorization
at every event; seed and material yardsticks; and the verdicts (the settings that keep every
error under 1 %). Every wall-time ratio is measured in one process, runs interleaved, the
smallest of the repeats kept.
"""
from __future__ import annotations

import math
import shutil
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..homogenize import homogenize
from ..metrics import compare, curve_envelope as envelope, drift, envelope_l2, finite_run, peak_load, rel, work
from ..results import read_run
from ..run import prepare, run_scene
from ..scene import SOLVER_DEFAULTS, load_scene
from .variants import bar3d, knob, parse, plate, quiet, scale_load

DELTAS = (1e-4, 1e-3, 1e-2, 5e-2)                   # 1e-4: a probe below the asked set
TOLS = (1e-6, 1e-8, 1e-10, 1e-12, 1e-13, 1e-14)     # 1e-13, 1e-14: probes below the range
EVERY = (100, 10)
DEFAULT_TOL = f"tol={SOLVER_DEFAULTS['residual_tol']:g}"   # the run at the scene default
# crack counting: a macro-crack counts when its area projected on the cross-section (normal x),
# area * |n_x| from cracks.csv, is at least this fraction of the cross-section
CRACK_FRACTION = {"plate2d": 0.5, "tie2d": 0.5, "tie2d-test": 0.5, "mivelaz-tie-small": 0.5,
                  "pera-3pb-small": 0.1}
TEST_CELLS = (50, 5)             # the small case of tests/test_knobs.py (tie2d at half density)


def make(data: dict, path: str):
    """A scene from a builder's dict (digest "test", as the scenes of tests/helpers)."""
    return parse(data, Path(path), digest="test")


def run(scene, out: Path, fraction: float = 0.5) -> dict:
    """One run into ``out`` (cleared first); returns what the comparisons need."""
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



def warm_up(base: Path, log) -> None:
    """Compile the Taichi kernels (2D and 3D) before anything is timed."""
    for name, data in (("plate", plate((8, 4), max_events=20)), ("bar3d", bar3d((6, 3, 3), max_events=20))):
        t = time.perf_counter()
        run(make(data, f"warmup-{name}.toml"), base / name)
        log(f"  warm-up {name}: {time.perf_counter() - t:.1f} s")


def density_study(base: Path, ns, ref_n: int, seeds, ref_seeds, log) -> dict:
    """Plate in tension (tests/helpers.plate, 0.2 m x 0.1 m, cells (2n, n)): E_x, nu_x by
    homogenization, peak load and work of fracture of the run to break-through."""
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


def scene_cases(quick: bool, scenes: Path) -> dict:
    """The shipped scenes of the study (from the folder ``scenes``), quiet (no VTU, no renders);
    tie2d-test is tie2d at the half density of tests/test_knobs.py."""
    cases = {}
    names = (["plate2d", "tie2d-test"] if quick else
             ["plate2d", "tie2d", "mivelaz-tie-small", "pera-3pb-small", "tie2d-test"])
    files = {"plate2d": "plate2d.toml", "tie2d": "tie2d.toml", "tie2d-test": "tie2d.toml",
             "mivelaz-tie-small": "mivelaz_tie_small.toml", "pera-3pb-small": "pera_3pb_small.toml"}
    for name in names:
        sc = quiet(load_scene(Path(scenes) / files[name]))
        if name == "tie2d-test":
            sc = replace(sc, name="tie2d-test", lattice=replace(sc.lattice, cells=TEST_CELLS))
        cases[name] = sc
    return cases


def batch_and_criterion(base: Path, cases: dict, quick: bool, log, exact_runs: dict) -> dict:
    """Every batch_tolerance of DELTAS and the inverse-P criterion against the exact run of each
    case (tdem.metrics.compare); the exact runs are kept in ``exact_runs``."""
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
    """Residual tolerances and refactor_every against refactor_every = 1 (tdem.metrics.drift)."""
    out = {}
    for name in (["tie2d-test"] if quick else ["tie2d", "tie2d-test"]):
        sc = cases[name]
        variants = {"every=1": knob(sc, refactor_every=1)}
        variants.update({f"tol={t:g}": knob(sc, residual_tol=t) for t in TOLS})
        variants.update({f"every={n}": knob(sc, refactor_every=n) for n in EVERY})
        runs = timed(variants, base / name, 2 if name == "tie2d-test" else 1, CRACK_FRACTION[name], log)
        ref = runs["every=1"]
        default = runs[DEFAULT_TOL]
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




def conclusions(R: dict) -> dict:
    """The verdicts of the study ``R``: per knob, the settings that keep every error under 1 %
    and the speed they buy."""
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
        fastest = min(good, key=lambda v: (good[v]["refactorizations"], v != DEFAULT_TOL)) if good else None
        c["refactor"][s] = {"ok": sorted(good), "fastest": fastest,
                            "speedup": good[fastest]["speedup_wall"] if fastest else None}
    return c


def _density_facts(R: dict) -> dict:
    """What the density paragraph quotes: the worst peak scatter, the failing densities."""
    den = R["density"]
    per = [r for r in den["per_n"] if r["n"] != den["ref_n"]]
    return {"worst_sd": max(r["peak_sd"] for r in per),
            "bad": {k: [r["n"] for r in per if abs(r[f"{k}_err"]) >= 0.01] for k in ("E", "nu", "peak", "work")},
            "coarsest_row": {cd: next((x for x in den["per_n"] if x["n"] == R["conclusions"]["density"][cd]), None)
                             for cd in ("coarsest", "coarsest_without_work")}}


def _refactor_facts(R: dict) -> dict:
    """Per refactor case: the tolerances that never refactorize, those bitwise the default run,
    the largest drift."""
    out = {}
    for name, res in R["refactor"].items():
        v = res["variants"]
        never = [k for k, d in v.items() if k.startswith("tol=") and d["refactorizations"] == 0]
        worst = max(max(d["lambda_max_rel"], d["u1_rel"] if math.isfinite(d["u1_rel"]) else 0.0,
                        d["envelope_l2"], d["peak"]) for d in v.values())
        out[name] = {"never": never, "same": [k for k in never if v[k]["same_as_default"]], "worst": worst,
                     "max_residual": max(d["max_residual"] for d in v.values())}
    return out


def _first_out_of_turn(R: dict) -> tuple | None:
    """(scene, comparison) of the first scene whose smallest delta broke, in one batch, beams the
    exact run never breaks and moved the broken set (Jaccard < 0.99)."""
    for sc, res in R["batch"].items():
        v = res["variants"].get(f"delta={DELTAS[0]:g}")
        if v and v["first_batch"] and v["first_batch"]["never_in_ref"] and v["jaccard_stop"] < 0.99:
            return sc, v
    return None


def _timing_facts(R: dict) -> dict:
    """Wall-time noise: identical runs' spread, batching ratios where the solves do not change;
    the scene where batching saves the most solves."""
    bat = R["batch"]
    flat = [abs(v["speedup_wall"] - 1.0) for r in bat.values() for k, v in r["variants"].items()
            if k.startswith("delta=") and abs(v["speedup_solves"] - 1) < 0.015]
    big = max(bat, key=lambda k: bat[k]["variants"][f"delta={DELTAS[-1]:g}"]["speedup_solves"])
    return {"noise": max(r["noise"]["wall_max"] / r["noise"]["wall_min"] - 1.0 for r in R["refactor"].values()),
            "flat": max(flat, default=0.0), "big": big,
            "finite": all(r["finite"] for r in bat.values()) and all(r["finite"] for r in R["refactor"].values())
            and R["density"]["finite"], "deterministic": all(r["deterministic"] for r in bat.values())}


def report_facts(R: dict) -> dict:
    """The derived numbers and lists the report of study ``R`` quotes beside R itself."""
    seeds = R.get("seeds", {})
    return {"density": _density_facts(R), "refactor": _refactor_facts(R), "timing": _timing_facts(R),
            "out_of_turn": _first_out_of_turn(R),
            "robust": [sc for sc, v in seeds.items() if v["perturbed"]["jaccard_stop"] >= 0.99],
            "fragile": [sc for sc, v in seeds.items() if v["perturbed"]["jaccard_stop"] < 0.99]}


def within(errors: dict, limit: float = 0.01) -> bool:
    """Whether every error of ``errors`` is finite and below ``limit``."""
    return all(math.isfinite(e) and e < limit for e in errors.values())


def percent(x, digits: int = 2) -> str:
    """A fraction as a percentage with ``digits`` decimals ("n/a" for None or non-finite, "0",
    or in e-notation below 10^-digits %)."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    v = 100 * x
    if v == 0:
        return "0"
    if abs(v) < 10 ** -digits:
        return f"{v:.1e} %"
    return f"{v:.{digits}f} %"


def seconds(x) -> str:
    """Seconds with 3 significant digits below 10 s, one decimal above ("n/a" if unknown)."""
    return "n/a" if x is None or not math.isfinite(x) else (f"{x:.3g}" if x < 10 else f"{x:.1f}")
