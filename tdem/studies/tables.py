"""The paper's Tables 1 and 2 (remeshing around rebars) and the E/nu calibration over seeds
(docs/validation.md, tools/validate/validate_tables.py): the paper's figures, a cached runner of the
homogenizations (one ``tdem sweep`` per variant scene) and calibrations, and the numbers the
section quotes (means and sds over the seeds, paired changes against the reference mesh)."""
from __future__ import annotations

import datetime as dt
import json
import logging
import os
import shutil
import time
import tomllib
from pathlib import Path

import numpy as np

from ..calibrate import ALPHA_RANGE, calibrate
from ..errors import TdemError
from ..io import scene_toml
from ..sweep import run_sweep

log = logging.getLogger(__name__)

# The paper's figures (seed/000_33e4d98142ec4d96.txt, Tables 1 and 2).
PAPER = {
    2: {"title": "Table 1", "scenes": ["reference", "2h", "4h", "2v"],
        "labels": ["reference", "2 horizontal", "4 horizontal", "2 vertical"],
        "E_b": 40e9, "alpha": 0.85, "cells": 128,
        "E_x": [32.0, 32.1, 32.2, 32.1], "E_y": [31.7, 31.8, 31.9, 31.8],
        "nu_x": [.206, .205, .202, .205], "nu_y": [.206, .205, .202, .205]},
    3: {"title": "Table 2", "scenes": ["reference", "4h", "9h", "4v"],
        "labels": ["reference", "4 horizontal", "9 horizontal", "4 vertical"],
        "E_b": 48e9, "alpha": 0.77, "cells": 20,
        "E_x": [29.9, 29.8, 30.1, 29.9], "E_y": [29.8, 29.8, 30.0, 29.9],
        "E_z": [29.9, 29.9, 30.0, 30.1],
        "nu_x": [.203, .203, .201, .202], "nu_y": [.202, .203, .202, .202],
        "nu_z": [.203, .203, .202, .202]},
}
# Calibration targets: 2D E = 32 GPa (`tdem calibrate --dim 2 --E 32e9 --nu 0.206`;
# the mean of Table 1's E_x/E_y is 31.85), 3D E = 29.9 GPa (Table 2's E_x, E_z), nu from the tables.
TARGET = {2: (32e9, 0.206), 3: (29.9e9, 0.203)}


def quantities(dim: int) -> list[str]:
    """E_x, E_y[, E_z], nu_x, nu_y[, nu_z]."""
    axes = "xyz"[:dim]
    return [f"E_{a}" for a in axes] + [f"nu_{a}" for a in axes]


class Runner:
    """Homogenizations and calibrations, cached by their inputs in a JSON file."""

    def __init__(self, cache: Path, fresh: bool):
        self.cache_path = cache
        self.cache = {} if fresh or not cache.is_file() else json.loads(cache.read_text())
        self.fresh = fresh
        self.used: dict[str, dict] = {}
        self.computed = 0

    def _save(self) -> None:
        self.cache_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.cache_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.cache, indent=1, sort_keys=True))
        os.replace(tmp, self.cache_path)

    def _get(self, key: str, compute) -> dict:
        if key not in self.cache:
            t0, c0 = time.perf_counter(), time.process_time()
            value = compute()
            value["seconds"] = time.perf_counter() - t0
            value["cpu_seconds"] = time.process_time() - c0
            value["loadavg"] = os.getloadavg()[0]
            value["date"] = dt.datetime.now().isoformat(timespec="seconds")
            self.cache[key] = value
            self.computed += 1
            self._save()
            log.info("  %s: %s (%.1f s)", key, summary_line(value), value["seconds"])
        else:
            log.info("  %s: cached", key)
        self.used[key] = self.cache[key]
        return self.cache[key]

    def homogenize(self, scene_file: str, seeds: list[int], cells: int, e_b: float,
                   alpha: float) -> dict[int, dict]:
        """seed -> the homogenization of the scene with these cells, E_b and alpha: one
        `tdem sweep` over the seeds (tdem.sweep.run_sweep, 2 workers) of a variant scene file
        written to out/validate_tables/variants/; its sweep folder (sweeps/) is the cache, and a
        rerun skips the seeds it has."""
        data = tomllib.loads(Path(scene_file).read_text())
        name = f"{Path(scene_file).stem}-c{cells}-Eb{e_b:.9g}-a{alpha:.9g}".replace(".", "p")
        data["name"] = name.replace("+", "")
        data["lattice"]["cells"] = [cells] * data["dim"]
        data["concrete"].update(E_b=e_b, alpha=alpha)
        path = self.cache_path.parent / "variants" / f"{data['name']}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(scene_toml(data))
        folder = self.cache_path.parent / "sweeps" / data["name"]
        if self.fresh and folder.exists():
            shutil.rmtree(folder)
        res = run_sweep(path, seeds, folder, workers=2, progress=False)
        out = {int(r["seed"]): r for r in res.rows} | {s: {"error": e} for s, e in res.failed.items()}
        for seed, r in out.items():
            self.used[f"{name}|seed={seed}"] = {"seconds": r.get("wall_seconds", 0.0)}
        log.info("  %s: seeds %s", name, sorted(out))
        return out

    def calibrate(self, dim: int, e: float, nu: float, cells: int, seed: int) -> dict:
        key = f"calibrate|dim={dim}|E={e:.9g}|nu={nu:.9g}|cells={cells}|seed={seed}"

        def compute():
            try:
                return calibrate(dim, e, nu, cells, seed)
            except TdemError as exc:
                return {"error": str(exc), "alpha_range": list(ALPHA_RANGE)}
        return self._get(key, compute)


def summary_line(v: dict) -> str:
    if "error" in v:
        return "error: " + v["error"]
    parts = []
    for k in ("E_b", "alpha", "E", "nu", "E_x", "E_y", "E_z", "nu_x", "nu_y", "nu_z"):
        if k in v:
            parts.append(f"{k}={v[k] / 1e9:.3f}G" if k.startswith("E") else f"{k}={v[k]:.4f}")
    return " ".join(parts)


def stats(values) -> tuple[float, float]:
    a = np.asarray(values, dtype=float)
    return float(a.mean()), float(a.std(ddof=1)) if len(a) > 1 else float("nan")


def _row(res: dict, scenes: list[str], ok: list[int], q: str, nums: dict) -> dict:
    """One quantity of a table: the paper's values and changes, tdem's mean ± sd per variant and
    paired changes against the reference mesh of the same seed (%, into ``nums["diff"]``)."""
    ref = np.array([res["reference"][seed][q] for seed in ok])
    row = {"ours": [], "change": []}
    for i, s in enumerate(scenes):
        vals = np.array([res[s][seed][q] for seed in ok])
        row["ours"].append(stats(vals))
        if i:
            nums["diff"][(s, q)] = stats(100 * (vals / ref - 1))
            row["change"].append(nums["diff"][(s, q)])
    return row


def table_numbers(dim: int, res: dict, seeds: list[int]) -> dict:
    """The numbers of one table: seeds where every variant ran, failures, the reference row's
    mean and sd, its scatter (sd / mean, %), the rows of every quantity, mean particles."""
    p = PAPER[dim]
    errors = {s: [(seed, r["error"]) for seed, r in res[s].items() if "error" in r] for s in p["scenes"]}
    ok = [seed for seed in seeds if all("error" not in res[s][seed] for s in p["scenes"])]
    nums = {"ok_seeds": ok, "errors": errors, "ref": {}, "diff": {}, "scatter": {}, "rows": {}}
    for q in quantities(dim):
        ref = [res["reference"][seed][q] for seed in ok]
        nums["ref"][q] = stats(ref)
        nums["scatter"][q] = 100 * stats(ref)[1] / stats(ref)[0] if len(ok) > 1 else float("nan")
        nums["rows"][q] = _row(res, p["scenes"], ok, q, nums)
        nums["rows"][q]["paper_change"] = [100 * (v / p[q][0] - 1) for v in p[q][1:]]
    nums["particles"] = [stats([res[s][seed]["particles"] for seed in ok])[0] for s in p["scenes"]]
    return nums


def calibration_numbers(cal: dict, res_cal: dict, seeds: list[int]) -> dict:
    """{dim: the calibration} where it succeeded, and ``ref<dim>``: {quantity: (mean, sd)} of the
    reference rows recomputed with the calibrated parameters."""
    out = {dim: c for dim, c in cal.items() if "error" not in c}
    for dim in [d for d in (2, 3) if d in out]:
        ok = [s for s in seeds if "error" not in res_cal[dim][s]]
        out[f"ref{dim}"] = {q: stats([res_cal[dim][s][q] for s in ok]) for q in quantities(dim)}
        out[f"ok{dim}"] = ok
    return out


def mean_of(means: dict, kind: str) -> float:
    """The mean over the axes of the quantities ``kind`` ("E" or "nu") of {q: (mean, sd)}."""
    return float(np.mean([m for q, (m, s) in means.items() if q.startswith(kind)]))


def paper_mean(dim: int, kind: str) -> float:
    """The paper's reference-mesh mean of ``kind`` (E in GPa)."""
    return float(np.mean([v[0] for q, v in PAPER[dim].items() if q in quantities(dim) and q.startswith(kind)]))


def worst_change(nums: dict, kind: str) -> tuple:
    """(|mean paired change|, sd, variant, quantity) of the largest mean paired change of ``kind``."""
    vals = [(abs(m), s, k, q) for (k, q), (m, s) in nums["diff"].items() if q.startswith(kind)]
    return max(vals) if vals else (float("nan"), float("nan"), "", "")


def paper_worst(dim: int, kind: str) -> float:
    """The paper's largest change of ``kind`` against its reference mesh, %."""
    p = PAPER[dim]
    return max(abs(100 * (v / p[q][0] - 1)) for q in quantities(dim) if q.startswith(kind) for v in p[q][1:])


def _dim_facts(nums: dict, dim: int) -> dict:
    """What the interpretation quotes of one dimension: E and nu of the reference meshes against
    the paper's, the largest paired changes, the mesh scatter, the paper's largest changes."""
    f = {"E": mean_of(nums["ref"], "E") / 1e9, "nu": mean_of(nums["ref"], "nu"),
         "pE": paper_mean(dim, "E"), "pnu": paper_mean(dim, "nu")}
    for k in ("E", "nu"):
        sc = [x for q, x in nums["scatter"].items() if q.startswith(k)]
        w = worst_change(nums, k)
        f[k + "_worst"], f[k + "_scatter"], f[k + "_paper_worst"] = w, (min(sc), max(sc)), paper_worst(dim, k)
        f[k + "_systematic"] = w[0] > 2 * w[1]
        f[k + "_ratio"] = w[0] / max(sc)
    return f


def interpretation_facts(nums: dict, cal: dict) -> dict:
    """The numbers and verdicts of the interpretation, from table_numbers of 2D and 3D (``nums``)
    and calibration_numbers (``cal``)."""
    d = {dim: _dim_facts(nums[dim], dim) for dim in (2, 3)}
    more = {2: ("2h", "4h"), 3: ("4h", "9h")}
    return {"dim": d, "have": [x for x in (2, 3) if x in cal],
            "cal": {x: {"E": mean_of(cal[f"ref{x}"], "E") / 1e9, "nu": mean_of(cal[f"ref{x}"], "nu")}
                    for x in (2, 3) if f"ref{x}" in cal},
            "e_ok": all(d[x]["E_worst"][0] < 1.0 for x in (2, 3)),
            "nu_ok": all(d[x]["nu_worst"][0] < 1.0 for x in (2, 3)),
            "within_scatter": all(d[x][k + "_worst"][0] <= 2 * d[x][k + "_scatter"][1]
                                  for x in (2, 3) for k in ("E", "nu")),
            "systematic": [f"{x}D {k}" for x in (2, 3) for k in ("E", "nu") if d[x][k + "_systematic"]],
            "grows": all(abs(nums[x]["diff"][(more[x][1], q)][0]) > abs(nums[x]["diff"][(more[x][0], q)][0])
                         for x in (2, 3) for q in ("E_x", "nu_x"))}
