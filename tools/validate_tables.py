#!/usr/bin/env python
"""The paper's Tables 1 and 2 (remeshing around rebars) and the E/nu calibration, over seeds.

    nice -n 10 .venv/bin/python tools/validate_tables.py [--seeds N] [--quick]

Writes the section between ``<!-- tables:begin -->`` and ``<!-- tables:end -->`` of
docs/validation.md (only that section; the rest of the file is left as it is).

1. Tables 1 (2D, 128^2, E_b = 40 GPa, alpha = 0.85) and 2 (3D, 20^3, E_b = 48 GPa, alpha = 0.77):
   every variant scene (reference and rebar meshes, ``steel = false``: only the mesh changes) is
   homogenized for seeds 1..N; mean and sd per variant, and the change of each variant against the
   reference mesh of the same seed (paired difference, in %), beside the paper's figures.
2. ``tdem.calibrate.calibrate`` for the paper's E and nu (2D on 128^2, 3D on 15^3), then the
   reference rows recomputed with the calibrated E_b and alpha over the same seeds.

Each column is one ``tdem sweep`` (tdem.sweep.run_sweep, 2 workers) of a variant scene written to
out/validate_tables/variants/, whose folder in out/validate_tables/sweeps/ holds the per-seed runs:
an interrupted run resumes where it stopped (``--fresh`` starts over); the calibrations are
cached in out/validate_tables/results.json. ``--quick`` is a smoke test on small
lattices with 2 seeds; it writes out/validate_tables/quick.md unless ``--doc`` is given.
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
BEGIN, END = "<!-- tables:begin -->", "<!-- tables:end -->"
TOOL = "nice -n 10 .venv/bin/python tools/validate_tables.py"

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
# Calibration targets: 2D E = 32 GPa (the issue's `tdem calibrate --dim 2 --E 32e9 --nu 0.206`;
# the mean of Table 1's E_x/E_y is 31.85), 3D E = 29.9 GPa (Table 2's E_x, E_z), nu from the tables.
TARGET = {2: (32e9, 0.206), 3: (29.9e9, 0.203)}


T0 = time.perf_counter()


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')} +{(time.perf_counter() - T0) / 60:.1f} min] {msg}",
          file=sys.stderr, flush=True)


def quantities(dim: int) -> list[str]:
    axes = "xyz"[:dim]
    return [f"E_{a}" for a in axes] + [f"nu_{a}" for a in axes]


# ---------------------------------------------------------------------------------- computing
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
            log(f"  {key}: {summary_line(value)} ({value['seconds']:.1f} s)")
        else:
            log(f"  {key}: cached")
        self.used[key] = self.cache[key]
        return self.cache[key]

    def homogenize(self, scene_file: str, seeds: list[int], cells: int, e_b: float,
                   alpha: float) -> dict[int, dict]:
        """seed -> the homogenization of the scene with these cells, E_b and alpha: one
        `tdem sweep` over the seeds (tdem.sweep.run_sweep, 2 workers) of a variant scene file
        written to out/validate_tables/variants/; its sweep folder (sweeps/) is the cache, and a
        rerun skips the seeds it has."""
        from tdem.io import scene_toml
        from tdem.sweep import run_sweep
        data = tomllib.loads((ROOT / scene_file).read_text())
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
        log(f"  {name}: seeds {sorted(out)}")
        return out

    def calibrate(self, dim: int, e: float, nu: float, cells: int, seed: int) -> dict:
        key = f"calibrate|dim={dim}|E={e:.9g}|nu={nu:.9g}|cells={cells}|seed={seed}"

        def compute():
            from tdem.calibrate import ALPHA_RANGE, calibrate
            from tdem.errors import TdemError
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


# ---------------------------------------------------------------------------------- formatting
def stats(values) -> tuple[float, float]:
    a = np.asarray(values, dtype=float)
    return float(a.mean()), float(a.std(ddof=1)) if len(a) > 1 else float("nan")


def fmt_q(q: str, v: float) -> str:
    return f"{v / 1e9:.2f}" if q.startswith("E") else f"{v:.4f}"


def fmt_ms(q: str, values) -> str:
    m, s = stats(values)
    return f"{fmt_q(q, m)} ± {fmt_q(q, s)}"


def fmt_pct(values) -> str:
    m, s = stats(values)
    return f"{m:+.2f} ± {s:.2f}"


def qlabel(q: str) -> str:
    return f"{q} (GPa)" if q.startswith("E") else q


def machine() -> str:
    model = platform.processor() or "unknown CPU"
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        m = re.search(r"^Model name:\s*(.+)$", out, re.M)
        model = m.group(1).strip() if m else model
    except (OSError, subprocess.CalledProcessError):
        pass
    return f"{model}, {os.cpu_count()} cores"


def table_section(dim: int, res: dict, seeds: list[int], cells: int, extra: str) -> tuple[list[str], dict]:
    """Markdown for one table; also the numbers the interpretation quotes."""
    p = PAPER[dim]
    qs = quantities(dim)
    stem = f"table{dim - 1}"
    lines = [f"### {p['title']}: {dim}D, {cells}^{dim} cells, E_b = {p['E_b'] / 1e9:g} GPa, "
             f"alpha = {p['alpha']:g} (only the mesh changes)", "",
             f"Reproduce: `{TOOL}{extra}` (the whole section). One seed of one column: "
             f"`.venv/bin/tdem run scenes/{stem}_reference.toml -o out/{stem}_reference` (seed 1; "
             f"the other columns: `{stem}_{{{','.join(p['scenes'][1:])}}}.toml`; other seeds: the "
             f"`seed` key of the scene), then `out/{stem}_reference/summary.json`.", "",
             "| quantity | source | " + " | ".join(p["labels"]) + " |",
             "|---|---|" + "---|" * len(p["labels"])]
    errors = {s: [(seed, r["error"]) for seed, r in res[s].items() if "error" in r] for s in p["scenes"]}
    ok = [seed for seed in seeds if all("error" not in res[s][seed] for s in p["scenes"])]
    nums = {"ok_seeds": ok, "errors": errors, "ref": {}, "diff": {}, "scatter": {}}
    for q in qs:
        paper = p[q]
        ref = np.array([res["reference"][seed][q] for seed in ok])
        nums["ref"][q] = stats(ref)
        nums["scatter"][q] = 100 * stats(ref)[1] / stats(ref)[0] if len(ok) > 1 else float("nan")
        row_paper = [f"{v:.1f}" if q.startswith("E") else f"{v:.3f}" for v in paper]
        row_pchg = ["—"] + [f"{100 * (v / paper[0] - 1):+.2f}" for v in paper[1:]]
        row_ours, row_chg = [], ["—"]
        for i, s in enumerate(p["scenes"]):
            vals = np.array([res[s][seed][q] for seed in ok])
            row_ours.append(fmt_ms(q, vals))
            if i:
                d = 100 * (vals / ref - 1)
                nums["diff"][(s, q)] = stats(d)
                row_chg.append(fmt_pct(d))
        lines += [f"| {qlabel(q)} | paper | " + " | ".join(row_paper) + " |",
                  "| | tdem, mean ± sd | " + " | ".join(row_ours) + " |",
                  "| | paper, change vs reference (%) | " + " | ".join(row_pchg) + " |",
                  "| | tdem, paired change vs reference (%), mean ± sd | " + " | ".join(row_chg) + " |"]
    parts = [f"{stats([res[s][seed]['particles'] for seed in ok])[0]:.0f}" for s in p["scenes"]]
    lines += ["| particles | tdem, mean | " + " | ".join(parts) + " |", ""]
    sc = ", ".join(f"{q} {nums['scatter'][q]:.2f}%" for q in qs)
    lines += [f"Seeds {', '.join(map(str, ok))}; sd is the sample sd (n - 1) over the seeds. "
              f"Scatter between random reference meshes (sd / mean): {sc}. "
              "The paired change of a variant is 100 (X_variant / X_reference - 1) on the same seed "
              "(the rebar mesh is the reference mesh with the crossed nuclei moved onto the bars)."]
    for s, errs in errors.items():
        for seed, msg in errs:
            lines += ["", f"**{s}, seed {seed} failed**: `{msg}` (left out of the table)."]
    lines.append("")
    return lines, nums


def calibration_section(cal: dict, cal_cells: dict, cells: dict, res_cal: dict, seeds: list[int],
                        extra: str) -> tuple[list[str], dict]:
    lines = ["### Calibration to the paper's E and nu", "",
             "`tdem.calibrate.calibrate` (MODEL.md section 7: alpha from nu by a 1D root find, then "
             "E_b by scaling), on one unit-box sample (seed 1). Targets: 2D E = 32 GPa "
             "(the issue's `--E 32e9`; Table 1's reference E_x/E_y average 31.85), nu = 0.206; "
             "3D E = 29.9 GPa, nu = 0.203 (Table 2's reference row).", "",
             "| | 2D paper | 2D tdem calibrated | 3D paper | 3D tdem calibrated |",
             "|---|---|---|---|---|"]
    out = {}
    cells_row, alpha_row, eb_row, e_row, nu_row, cmd_row = [], [], [], [], [], []
    for dim in (2, 3):
        c = cal[dim]
        e, nu = TARGET[dim]
        cells_row += [f"{PAPER[dim]['cells']}^{dim}", f"{cal_cells[dim]}^{dim}"]
        cmd_row += ["", f"`.venv/bin/tdem calibrate --dim {dim} --E {e / 1e9:g}e9 --nu {nu} "
                        f"--cells {cal_cells[dim]} --seed 1`"]
        if "error" in c:
            alpha_row += [f"{PAPER[dim]['alpha']:g}", "out of reach"]
            eb_row += [f"{PAPER[dim]['E_b'] / 1e9:g}", "—"]
            e_row += [f"{e / 1e9:g}", "—"]
            nu_row += [f"{nu:g}", c["error"].split(": ", 2)[-1]]
            continue
        alpha_row += [f"{PAPER[dim]['alpha']:g}", f"{c['alpha']:.4f}"]
        eb_row += [f"{PAPER[dim]['E_b'] / 1e9:g}", f"{c['E_b'] / 1e9:.2f}"]
        e_row += [f"{e / 1e9:g}", f"{c['E'] / 1e9:.3f}"]
        nu_row += [f"{nu:g}", f"{c['nu']:.4f}"]
        out[dim] = c
    lines += ["| sample | " + " | ".join(cells_row) + " |",
              "| alpha | " + " | ".join(alpha_row) + " |",
              "| E_b (GPa) | " + " | ".join(eb_row) + " |",
              "| E on the sample, axis mean (GPa) | " + " | ".join(e_row) + " |",
              "| nu on the sample, axis mean | " + " | ".join(nu_row) + " |",
              "| command | " + " | ".join(cmd_row) + " |", ""]
    lines += ["Reference rows recomputed with the calibrated E_b and alpha (the Table 1 / Table 2 "
              "reference scenes with `[concrete] E_b, alpha` replaced), seeds "
              f"{', '.join(map(str, seeds))}. Reproduce: `{TOOL}{extra}`.", ""]
    for dim in (2, 3):
        if dim not in out:
            lines += [f"{dim}D: no calibrated parameters, nothing recomputed.", ""]
            continue
        qs = quantities(dim)
        p = PAPER[dim]
        r = res_cal[dim]
        ok = [s for s in seeds if "error" not in r[s]]
        lines += [f"| {p['title']} reference, {cells[dim]}^{dim}, E_b = {out[dim]['E_b'] / 1e9:.2f} GPa, "
                  f"alpha = {out[dim]['alpha']:.4f} | " + " | ".join(qlabel(q) for q in qs) + " |",
                  "|---|" + "---|" * len(qs),
                  "| paper | " + " | ".join(f"{p[q][0]:.1f}" if q.startswith("E") else f"{p[q][0]:.3f}"
                                           for q in qs) + " |",
                  "| tdem calibrated, mean ± sd | " + " | ".join(fmt_ms(q, [r[s][q] for s in ok]) for q in qs)
                  + " |", ""]
        out[f"ref{dim}"] = {q: stats([r[s][q] for s in ok]) for q in qs}
    return lines, out


def interpretation(n2: dict, n3: dict, cal: dict, cells: dict, cal_cells: dict) -> list[str]:
    """The interpretation paragraphs; every claim is decided by the numbers it quotes."""
    nums = {2: n2, 3: n3}

    def mean_q(dim, kind, src="ref"):
        d = nums[dim]["ref"] if src == "ref" else cal[f"ref{dim}"]
        return float(np.mean([m for q, (m, s) in d.items() if q.startswith(kind)]))

    def paper_q(dim, kind):
        """The paper's reference-mesh mean (E in GPa)."""
        return float(np.mean([v[0] for q, v in PAPER[dim].items() if q in quantities(dim) and q.startswith(kind)]))

    def worst(dim, kind):
        """(|mean paired change|, sd, variant, quantity) of the largest mean paired change."""
        vals = [(abs(m), s, k, q) for (k, q), (m, s) in nums[dim]["diff"].items() if q.startswith(kind)]
        return max(vals) if vals else (float("nan"), float("nan"), "", "")

    def scatter(dim, kind):
        v = [x for q, x in nums[dim]["scatter"].items() if q.startswith(kind)]
        return min(v), max(v)

    def paper_worst(dim, kind):
        p = PAPER[dim]
        return max(abs(100 * (v / p[q][0] - 1)) for q in quantities(dim) if q.startswith(kind) for v in p[q][1:])

    lines = ["### Interpretation", ""]
    parts = []
    for dim in (2, 3):
        e, nu = mean_q(dim, "E") / 1e9, mean_q(dim, "nu")
        pe, pnu = paper_q(dim, "E"), paper_q(dim, "nu")
        parts.append(f"{dim}D E = {e:.2f} GPa ({100 * (e / pe - 1):+.1f}% against the paper's {pe:.2f}), "
                     f"nu = {nu:.3f} ({100 * (nu / pnu - 1):+.0f}% against {pnu:.3f})")
    text = ("With the paper's E_b and alpha, the reference meshes give " + "; ".join(parts) + ". "
            "In a beam lattice nu depends on alpha alone, and E scales with E_b (MODEL.md section 7). "
            "So the paper's alpha does not stand for the same bending stiffness here. MODEL.md fixes the "
            "sections: in 2D, A = h t and I = alpha t h^3/12, so alpha is relative to the facet's own "
            "rectangle; in 3D, I = alpha A^2/(4 pi), relative to the circle of the facet's area, with "
            "J = 2 I and G = E_b/2.4. ")
    have = [d for d in (2, 3) if d in cal]
    if have:
        text += ("Matching the paper's nu takes "
                 + " and ".join(f"alpha = {cal[d]['alpha']:.3f} in {d}D (paper {PAPER[d]['alpha']:g}, "
                                f"x{cal[d]['alpha'] / PAPER[d]['alpha']:.2f})" for d in have)
                 + ", with E_b = " + " and ".join(f"{cal[d]['E_b'] / 1e9:.1f} GPa" for d in have)
                 + " (paper " + " and ".join(f"{PAPER[d]['E_b'] / 1e9:g}" for d in have) + "). ")
    text += ("The paper does not give its reference inertia I_O in 2D, its torsion stiffness, its "
             "lattice statistics (how nuclei are drawn in the cells, how boundary cells and tiny facets "
             "are handled), or the boundary conditions and strain gauge of its virtual tests. Any of "
             "these moves the (alpha, E_b) pair that gives a given (E, nu). One example: tdem measures "
             "the strain over the distance between the mean positions of the two loaded layers of nuclei, "
             "about (1 - 1/n) of the box. Measuring it over the box instead would lower E by "
             f"{100 / cells[2]:.1f}% at {cells[2]}^2 and {100 / cells[3]:.0f}% at {cells[3]}^3, "
             "without changing nu. The paper's pair therefore belongs to its own code; use the "
             "calibrated pair with tdem.")
    for d in have:
        if f"ref{d}" not in cal:
            continue
        e, nu = mean_q(d, "E", "cal") / 1e9, mean_q(d, "nu", "cal")
        pe, pnu = paper_q(d, "E"), paper_q(d, "nu")
        same = cal_cells[d] == cells[d]
        text += (f" Recomputed with the calibrated pair over the seeds, the {d}D reference row gives "
                 f"E = {e:.2f} GPa ({100 * (e / pe - 1):+.1f}%) and nu = {nu:.3f} "
                 f"({100 * (nu / pnu - 1):+.1f}%)")
        text += (" (the calibration sample is seed 1 of the same size)." if same else
                 f" (calibrated on one {cal_cells[d]}^{d} sample and applied at {cells[d]}^{d}; the "
                 "difference is the size and seed dependence of the lattice).")
    for d in (2, 3):
        if d not in cal:
            text += f" {d}D: the target nu is out of reach."
    lines += [text, ""]

    text = "Remeshing around the bars (only the mesh changes): "
    bits = []
    for d in (2, 3):
        we, wn = worst(d, "E"), worst(d, "nu")
        se, sn = scatter(d, "E"), scatter(d, "nu")
        bits.append(f"in {d}D the largest mean paired change is {we[0]:.2f}% on E ({we[3]}, {we[2]}) and "
                    f"{wn[0]:.2f}% on nu ({wn[3]}, {wn[2]}). For comparison, the scatter between random "
                    f"reference meshes is {se[0]:.2f}-{se[1]:.2f}% on E and {sn[0]:.2f}-{sn[1]:.2f}% on nu, "
                    f"and the paper's own largest changes are {paper_worst(d, 'E'):.1f}% and "
                    f"{paper_worst(d, 'nu'):.1f}%")
    text += "; ".join(bits) + ". "
    e_ok = all(worst(d, "E")[0] < 1.0 for d in (2, 3))
    nu_ok = all(worst(d, "nu")[0] < 1.0 for d in (2, 3))
    if e_ok and nu_ok:
        text += "Every change is below the paper's 1% bound, so E and nu are mesh-independent at these sizes. "
    elif e_ok:
        over = [f"{d}D {worst(d, 'nu')[0]:.2f}%" for d in (2, 3) if worst(d, "nu")[0] >= 1.0]
        text += ("E stays within the paper's 1% bound. nu exceeds it (" + ", ".join(over) + "), as the "
                 "paper's own Table 1 does (0.206 -> 0.202 with 4 horizontal bars, -1.9%). ")
    else:
        text += "The 1% bound is exceeded on E as well. "
    def systematic(d, k):
        """The largest mean paired change is larger than twice its own sd over the seeds."""
        m, sd, _, _ = worst(d, k)
        return m > 2 * sd

    ratios = [f"{d}D {k} {worst(d, k)[0] / scatter(d, k)[1]:.1f}x" for d in (2, 3) for k in ("E", "nu")]
    text += ("Measured against the scatter between random meshes (largest mean change over the largest "
             "sd / mean of the reference rows): " + ", ".join(ratios) + ". ")
    if all(worst(d, k)[0] <= 2 * scatter(d, k)[1] for d in (2, 3) for k in ("E", "nu")):
        text += "The effect of remeshing is therefore of the order of the mesh scatter, as the paper says. "
    else:
        text += "Some changes exceed twice the mesh scatter. "
    sys_ = [f"{d}D {k}" for d in (2, 3) for k in ("E", "nu") if systematic(d, k)]
    if sys_:
        text += ("It is still a systematic shift, not noise: the paired change is more than twice its "
                 "own sd over the seeds (" + ", ".join(sys_) + "). Moving the crossed nuclei onto a "
                 "line puts a row of aligned cells in the random lattice, a local change of the lattice "
                 "statistics. ")
        more = {2: ("2h", "4h"), 3: ("4h", "9h")}
        grows = all(abs(nums[d]["diff"][(more[d][1], q)][0]) > abs(nums[d]["diff"][(more[d][0], q)][0])
                    for d in (2, 3) for q in ("E_x", "nu_x"))
        if grows:
            text += ("Along the bars (E_x, nu_x) it grows with the number of horizontal bars "
                     "(2D: 2 -> 4 bars; 3D: 4 -> 9 bars), and the paper sees the same trend: its "
                     "Table 1 nu falls with the number of bars. ")
    text += ("In short, at these sizes the remeshed lattices give the same E as the random "
             "reference mesh to within "
             f"{max(worst(2, 'E')[0], worst(3, 'E')[0]):.1f}% and the same nu to within "
             f"{max(worst(2, 'nu')[0], worst(3, 'nu')[0]):.1f}%.")
    lines += [text.rstrip(), ""]
    return lines


# ---------------------------------------------------------------------------------- document
def write_section(doc: Path, body: str) -> None:
    """Replace only the text between the markers (re-read right before writing)."""
    doc.parent.mkdir(parents=True, exist_ok=True)
    text = doc.read_text() if doc.is_file() else "# Validation\n\n"
    if BEGIN in text and END in text and text.index(BEGIN) < text.index(END):
        head, rest = text.split(BEGIN, 1)
        tail = rest.split(END, 1)[1]
    else:
        head, tail = text.rstrip("\n") + "\n\n", "\n"
    new = f"{head}{BEGIN}\n{body.rstrip()}\n{END}{tail}"
    tmp = doc.with_name(doc.name + ".tables.tmp")
    tmp.write_text(new)
    os.replace(tmp, doc)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5, help="seeds 1..N (default 5, at least 2)")
    ap.add_argument("--quick", action="store_true", help="smoke test: small lattices, 2 seeds")
    ap.add_argument("--doc", type=Path, help="document to write (default docs/validation.md; "
                                             "--quick: out/validate_tables/quick.md)")
    ap.add_argument("--cal-cells-3d", type=int, default=15, help="3D calibration sample (default 15)")
    ap.add_argument("--fresh", action="store_true", help="ignore the cache of earlier runs")
    args = ap.parse_args(argv)
    if args.seeds < 2:
        ap.error("--seeds must be at least 2 (an sd is reported)")
    t_start = time.perf_counter()
    os.chdir(ROOT)

    import taichi as ti
    ti.init(arch=ti.cpu, default_fp=ti.f64, log_level=ti.ERROR)

    if args.quick:
        seeds = [1, 2] if args.seeds == 5 else list(range(1, args.seeds + 1))
        cells = {2: 32, 3: 8}
        cal_cells = {2: 32, 3: 6}
        doc = args.doc or ROOT / "out/validate_tables/quick.md"
    else:
        seeds = list(range(1, args.seeds + 1))
        cells = {2: PAPER[2]["cells"], 3: PAPER[3]["cells"]}
        cal_cells = {2: 128, 3: args.cal_cells_3d}
        doc = args.doc or ROOT / "docs/validation.md"
    extra = "".join([f" --seeds {args.seeds}" if args.seeds != 5 else "",
                     " --quick" if args.quick else "",
                     f" --cal-cells-3d {args.cal_cells_3d}" if args.cal_cells_3d != 15 else ""])
    runner = Runner(ROOT / "out/validate_tables" / ("quick.json" if args.quick else "results.json"),
                    args.fresh)

    res = {}
    for dim in (2, 3):
        p = PAPER[dim]
        res[dim] = {}
        for s in p["scenes"]:
            log(f"{p['title']}: {s}, {cells[dim]}^{dim}, seeds {seeds}")
            res[dim][s] = runner.homogenize(f"scenes/table{dim - 1}_{s}.toml", seeds, cells[dim],
                                            p["E_b"], p["alpha"])
    cal, res_cal = {}, {}
    for dim in (2, 3):
        e, nu = TARGET[dim]
        log(f"calibrate {dim}D: E = {e:.4g}, nu = {nu}, {cal_cells[dim]}^{dim}, seed 1")
        cal[dim] = runner.calibrate(dim, e, nu, cal_cells[dim], 1)
        if "error" not in cal[dim]:
            log(f"{PAPER[dim]['title']} reference with the calibrated parameters")
            res_cal[dim] = runner.homogenize(f"scenes/table{dim - 1}_reference.toml", seeds,
                                             cells[dim], cal[dim]["E_b"], cal[dim]["alpha"])

    wall = time.perf_counter() - t_start
    compute = sum(v["seconds"] for v in runner.used.values())
    cpu = [v["cpu_seconds"] for v in runner.used.values() if "cpu_seconds" in v]
    loads = [v["loadavg"] for v in runner.used.values() if "loadavg" in v]
    n_used = len(runner.used)
    timing = f"computing the {n_used} results took {compute / 60:.1f} min (sum of the per-result wall times"
    if cpu:
        timing += (f"; {sum(cpu) / 60:.1f} min of CPU over the {len(cpu)} results where recorded, "
                   f"load average {min(loads):.1f}-{max(loads):.1f} from other jobs on the shared cores")
    timing += f"); this invocation took {wall / 60:.1f} min"
    if runner.computed < n_used:
        timing += (f" and read {n_used - runner.computed} of the {n_used} results from the cache "
                   f"out/validate_tables/ (`--fresh` recomputes them)")
    l2, n2 = table_section(2, res[2], seeds, cells[2], extra)
    l3, n3 = table_section(3, res[3], seeds, cells[3], extra)
    lc, calnums = calibration_section(cal, cal_cells, cells, res_cal, seeds, extra)
    li = interpretation(n2, n3, calnums, cells, cal_cells)
    head = ["## Tables 1 and 2: remeshing around the rebars, and calibration", "",
            f"Written by `tools/validate_tables.py`. Reproduce every number of this section: `{TOOL}{extra}`"
            + (" (**quick smoke test: small lattices, not the paper's sizes**)" if args.quick else "") + ".",
            "",
            f"- Machine: {machine()} (shared with other jobs, run under `nice -n 10`); "
            f"Python {platform.python_version()}, {dt.date.today().isoformat()}.",
            f"- Wall time: {timing}.",
            f"- Seeds {seeds[0]}..{seeds[-1]}; homogenization: `kind = \"homogenize\"` "
            "(virtual uniaxial tension along each axis, INTERFACE.md), E in GPa. Each column is "
            "one `tdem sweep` of a variant scene over the seeds (2 workers; tdem.sweep.run_sweep).",
            "- Raw per-seed numbers: `out/validate_tables/sweeps/<variant>/sweep.csv`; the "
            f"calibrations: `out/validate_tables/{runner.cache_path.name}`.", ""]
    body = "\n".join(head + l2 + l3 + lc + li)
    write_section(doc, body)
    log(f"wrote {doc.relative_to(ROOT) if doc.is_relative_to(ROOT) else doc}; wall {wall / 60:.1f} min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
