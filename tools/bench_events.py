#!/usr/bin/env python
"""Benchmark of the event loop: per-event cost against its floor and against refactorizing.

Writes the "## Event loop" section of docs/performance.md (only that section is replaced) and
the plot docs/event_scaling.png.

    .venv/bin/python tools/bench_events.py            # full run (about 10 minutes on 2 cores)
    .venv/bin/python tools/bench_events.py --quick    # smoke run on small lattices

For each lattice, in one process, events and floor samples alternating one by one (naive
refactorizations spread among them) so that machine noise hits every quantity alike:
  * events: Predictor.step() after the first event (which compiles the Taichi kernels), split
    by Predictor.timers into kernels, downdate, solve, connectivity (and refactor, if drift
    forced one); bookkeeping = wall - those;
  * floor: on the same factor, a bare rank-3/rank-6 CHOLMOD downdate of an intact interior beam
    (C = low_rank_factor(ke), computed outside the timer) plus one solve. The beam is then
    broken for real (beam_state, ops), so the predictor stays consistent;
  * naive peer: a fresh factorization Factor(current_k_ff()) plus one solve (assembly timed
    separately). Its solution is compared with the downdated factor's, as a consistency check.
--quick writes to out/bench/ instead of docs/, so a smoke run never overwrites real results.
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

PHASES = ("kernels", "downdate", "solve", "connectivity", "refactor")
SECTIONS = ("Event loop", "Lattice", "Structural scenes")
PLACEHOLDER = {"Event loop": "(filled by tools/bench_events.py)",
               "Lattice": "(filled by tools/bench_lattice.py)",
               "Structural scenes": "(filled by tools/run_structural.py)"}
T = time.perf_counter


# --------------------------------------------------------------------------- shared helpers
def machine() -> dict:
    """What the numbers were measured on (lscpu model name and cores, memory, load, versions)."""
    info = {"model": platform.processor() or "unknown", "cpus": os.cpu_count()}
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        fields = dict(line.split(":", 1) for line in out.splitlines() if ":" in line)
        fields = {k.strip(): v.strip() for k, v in fields.items()}
        info["model"] = fields.get("Model name", info["model"])
        info["cpus"] = int(fields.get("CPU(s)", info["cpus"]))
        info["threads_per_core"] = fields.get("Thread(s) per core", "?")
    except (OSError, subprocess.CalledProcessError, ValueError):
        pass
    try:
        mem = Path("/proc/meminfo").read_text().split("\n")[0].split()[1]
        info["memory_gib"] = round(int(mem) / 2**20, 1)
    except (OSError, IndexError, ValueError):
        info["memory_gib"] = None
    info["loadavg_start"] = os.getloadavg()
    import numpy
    import scipy
    info["versions"] = {"python": platform.python_version(), "numpy": numpy.__version__,
                        "scipy": scipy.__version__}
    for mod in ("taichi", "sksparse"):
        try:
            ver = __import__(mod).__version__
            info["versions"][mod] = ".".join(map(str, ver)) if isinstance(ver, tuple) else str(ver)
        except Exception:  # noqa: BLE001 - versions are informative only
            pass
    info["threads_env"] = {k: os.environ[k] for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")
                           if k in os.environ}
    return info


def machine_line(info: dict) -> str:
    v = info["versions"]
    load = ", ".join(f"{x:.1f}" for x in info["loadavg_start"])
    env = ", ".join(f"{k}={x}" for k, x in info["threads_env"].items()) or "thread counts at defaults"
    return (f"Machine: {info['model']}, {info['cpus']} cores, {info.get('memory_gib')} GiB, shared "
            f"with other jobs (load average at start {load}); Python {v['python']}, numpy "
            f"{v['numpy']}, scipy {v['scipy']}, taichi {v.get('taichi', '?')}, scikit-sparse "
            f"{v.get('sksparse', '?')}; {env}.")


def write_section(doc: Path, title: str, body: str) -> None:
    """Replace (or add) the section "## title" of doc, keeping everything else verbatim.

    A section runs from its header to the next "## " header or "<!-- " marker line, so blocks
    that other tools keep between HTML markers (tools/run_structural.py writes its section
    between <!-- structural:begin --> and <!-- structural:end -->) are never touched. Missing
    sections of SECTIONS get their placeholder line, in order; "Structural scenes" counts as
    present when its header (any suffix) or its marker block is there.
    """
    doc = Path(doc)
    text = doc.read_text() if doc.exists() else (
        "# Performance\n\nMeasured by the tools in `tools/`; each section names the command that "
        "rewrites it.\n")
    lines = text.splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines[-1] += "\n"

    def header(name: str) -> int | None:
        for k, line in enumerate(lines):
            if line.rstrip("\n") == f"## {name}" or (
                    name == "Structural scenes" and (line.startswith("## Structural scenes")
                                                     or line.startswith("<!-- structural:begin"))):
                return k
        return None

    def block(name: str, content: str) -> list[str]:
        return [f"## {name}\n", "\n", *(content.strip() + "\n").splitlines(keepends=True), "\n"]

    for i, name in enumerate(SECTIONS):
        content = body if name == title else PLACEHOLDER[name]
        k = header(name)
        if k is None:                       # insert before the first later section present
            later = [header(n) for n in SECTIONS[i + 1:]]
            later = [x for x in later if x is not None]
            at = min(later) if later else len(lines)
            if at == len(lines) and lines and lines[-1].strip():
                lines.append("\n")
                at = len(lines)
            lines[at:at] = block(name, content)
        elif name == title:
            end = next((j for j in range(k + 1, len(lines))
                        if lines[j].startswith("## ") or lines[j].startswith("<!-- ")), len(lines))
            lines[k:end] = block(name, content)
    out = "".join(lines).rstrip("\n") + "\n"
    doc.parent.mkdir(parents=True, exist_ok=True)
    tmp = doc.with_suffix(doc.suffix + ".tmp")
    tmp.write_text(out)
    os.replace(tmp, doc)


def loglog_slope(x, y) -> tuple[float, float]:
    """Least-squares fit log y = a + b log x; returns (b, a)."""
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    b, a = np.polyfit(lx, ly, 1)
    return float(b), float(a)


# --------------------------------------------------------------------------- scenes
def plate_spec(n: int) -> dict:
    """1 m x 1 m plate, n x n cells, tension along x (tdem.variants.plate supports and load)."""
    from tdem.variants import plate
    d = plate(cells=(n, n), seed=1)
    d["geometry"]["box"] = [1.0, 1.0]
    return d


def box_spec(cells, box) -> dict:
    """3D box in tension along x: x_min ux, point (0,0,0) uy uz rx ry rz, x_max ux imposed."""
    from tdem.variants import bar3d
    d = bar3d(cells=tuple(cells))
    d["geometry"]["box"] = [float(b) for b in box]
    return d


# --------------------------------------------------------------------------- measurement
class Bench:
    def __init__(self, name: str, spec: dict):
        from tdem.variants import parse
        from tdem.prediction import Predictor
        from tdem.run import prepare
        self.name = name
        t = T()
        self.pipe = prepare(parse(spec, Path("test.toml"), digest="test"))
        self.t_build = T() - t
        t = T()
        self.pred = Predictor(self.pipe.model, self.pipe.dofmap)
        self.t_setup = T() - t
        lat = self.pipe.lattice
        self.info = {"name": name, "dim": lat.dim, "cells": list(spec["lattice"]["cells"]),
                     "box": spec["geometry"]["box"], "particles": lat.particle_count,
                     "beams": lat.beam_count, "dofs": lat.particle_count * (3 if lat.dim == 2 else 6),
                     "free_dofs": self.pred.factor.n, "t_build": self.t_build,
                     "t_setup": self.t_setup}
        before = dict(self.pred.timers)
        t = T()
        self.pred.step()
        self.info["t_first_event"] = T() - t
        self.info["first_event_phases"] = {p: self.pred.timers.get(p, 0.0) - before.get(p, 0.0)
                                           for p in PHASES}
        self.events, self.floor, self.naive = [], [], []
        self.stopped = None
        self._candidates = self._floor_candidates()

    def _floor_candidates(self) -> list[int]:
        """Intact beams with every dof free whose ends keep >= 2 d intact beams, shuffled."""
        from tdem.assembly import beam_dofs
        pred, model = self.pred, self.pipe.model
        lat = model.lattice
        dofs = beam_dofs(model, np.arange(lat.beam_count))
        free = np.all(pred.free_index[dofs] >= 0, axis=1)
        degree = np.bincount(lat.beam_nodes.ravel(), minlength=lat.particle_count)
        ok = free & (pred.beam_state == 0) & np.all(degree[lat.beam_nodes] > 2 * lat.dim, axis=1)
        cand = np.flatnonzero(ok)
        np.random.default_rng(12345).shuffle(cand)
        return cand.tolist()

    def run_events(self, count: int) -> None:
        pred = self.pred
        for _ in range(count):
            if self.stopped:
                return
            before = {p: pred.timers.get(p, 0.0) for p in PHASES}
            t = T()
            try:
                ev = pred.step()
            except StopIteration:
                self.stopped = "no breakable beam"
                return
            wall = T() - t
            row = {p: pred.timers.get(p, 0.0) - before[p] for p in PHASES}
            row["total"] = wall
            row["bookkeeping"] = wall - sum(row[p] for p in PHASES)
            self.events.append(row)
            if ev.disconnected:
                self.stopped = "disconnected"

    def run_floor(self, count: int) -> None:
        from tdem.assembly import beam_dofs
        from tdem.prediction import BROKEN, OP_BREAK
        from tdem.solver import low_rank_factor
        pred, model = self.pred, self.pipe.model
        nodes = model.lattice.beam_nodes
        done = 0
        while done < count and self._candidates:
            e = self._candidates.pop()
            if pred.beam_state[e] != 0:
                continue
            pred.beam_state[e] = BROKEN
            i, j = (int(x) for x in nodes[e])
            if pred._side(i, j) is not None:      # would split the lattice: not a floor sample
                pred.beam_state[e] = 0
                continue
            loc = pred.free_index[beam_dofs(model, np.array([e]))[0]]
            t = T()
            c = low_rank_factor(pred.ke[e])
            t_prep = T() - t
            t = T()
            pred.factor.downdate(loc, c)
            t_dd = T() - t
            t = T()
            pred.factor.solve(pred.rhs)
            t_solve = T() - t
            pred.ops.append((OP_BREAK, e))
            self.floor.append({"prep": t_prep, "downdate": t_dd, "solve": t_solve,
                               "total": t_dd + t_solve, "rank": int(c.shape[1])})
            done += 1

    def run_naive(self) -> None:
        from tdem.solver import Factor
        pred = self.pred
        t = T()
        k = pred.current_k_ff()
        t_asm = T() - t
        t = T()
        f = Factor(k)
        t_fac = T() - t
        t = T()
        x = f.solve(pred.rhs)
        t_solve = T() - t
        y = pred.factor.solve(pred.rhs)
        diff = float(np.linalg.norm(x - y) / max(np.linalg.norm(x), 1e-300))
        del f, k
        gc.collect()
        self.naive.append({"assembly": t_asm, "factor": t_fac, "solve": t_solve,
                           "total": t_fac + t_solve, "with_assembly": t_asm + t_fac + t_solve,
                           "rel_diff": diff})

    def summary(self) -> dict:
        ev = self.events
        s = dict(self.info)
        s["events"] = len(ev)
        s["stopped"] = self.stopped
        s["refactorizations"] = self.pred.refactorizations
        s["max_residual"] = self.pred.max_residual
        for key in PHASES + ("bookkeeping", "total"):
            vals = np.array([r[key] for r in ev]) if ev else np.array([np.nan])
            s[f"event_mean_{key}"] = float(vals.mean())
            s[f"event_median_{key}"] = float(np.median(vals))
            s[f"event_min_{key}"] = float(vals.min())
        if ev:
            s["event_min_total"] = float(min(r["total"] for r in ev))
            s["event_max_total"] = float(max(r["total"] for r in ev))
        s["floor_samples"] = len(self.floor)
        for key in ("prep", "downdate", "solve", "total"):
            vals = [r[key] for r in self.floor] or [np.nan]
            s[f"floor_median_{key}"] = float(np.median(vals))
            s[f"floor_mean_{key}"] = float(np.mean(vals))
        s["floor_rank"] = self.floor[0]["rank"] if self.floor else None
        s["naive_samples"] = len(self.naive)
        for key in ("assembly", "factor", "solve", "total", "with_assembly"):
            vals = [r[key] for r in self.naive] or [np.nan]
            s[f"naive_median_{key}"] = float(np.median(vals))
        s["naive_max_rel_diff"] = max((r["rel_diff"] for r in self.naive), default=None)
        # in-event floor: the event's own downdate + solve (the critical beam itself)
        s["inevent_median_dd_solve"] = float(np.median([r["downdate"] + r["solve"] for r in ev])) \
            if ev else np.nan
        s["ratio_event_own"] = float(np.median([r["total"] / (r["downdate"] + r["solve"])
                                                for r in ev])) if ev else np.nan
        s["ratio_event_floor"] = s["event_median_total"] / s["floor_median_total"]
        s["ratio_event_floor_mean"] = s["event_mean_total"] / s["floor_mean_total"]
        s["ratio_naive_event"] = s["naive_median_total"] / s["event_median_total"]
        return s


def measure(name, spec, events, naives, log) -> dict:
    """Events and floor samples alternate one by one; naive refactorizations are spread evenly."""
    t0 = T()
    b = Bench(name, spec)
    log(f"{name}: {b.info['particles']} particles, {b.info['beams']} beams, "
        f"{b.info['free_dofs']} free dofs; build {b.t_build:.2f} s, setup {b.t_setup:.2f} s, "
        f"first event {b.info['t_first_event']:.2f} s")
    naive_at = {round((i + 1) * events / (naives + 1)) - 1 for i in range(naives)}
    for k in range(events):
        b.run_events(1)
        b.run_floor(1)
        if k in naive_at:
            b.run_naive()
            log(f"  {len(b.events)} events, {len(b.floor)} floor, {len(b.naive)} naive samples "
                f"({T() - t0:.0f} s)")
    s = b.summary()
    s["wall"] = T() - t0
    log(f"  event {1e3 * s['event_median_total']:.2f} ms (median), floor "
        f"{1e3 * s['floor_median_total']:.2f} ms, naive {s['naive_median_total']:.3f} s; "
        f"event/floor {s['ratio_event_floor']:.2f}, naive/event {s['ratio_naive_event']:.1f}")
    del b
    gc.collect()
    return s


# --------------------------------------------------------------------------- report
def ms(x: float) -> str:
    if x is None or not np.isfinite(x):
        return "-"
    x *= 1e3
    return f"{x:.3g}" if x < 100 else f"{x:.0f}"


def describe(s: dict) -> str:
    c = s["cells"]
    size = " x ".join(str(x) for x in c)
    box = " x ".join(f"{x:g}" for x in s["box"])
    return f"{s['dim']}D {size} ({box} m)"


def report(main: list[dict], scaling: list[dict], fits: dict, info: dict, args, wall: float,
           plot: Path, doc: Path, date: str | None = None) -> str:
    cmd = ".venv/bin/python tools/bench_events.py" + (" --quick" if args.quick else "")
    lines = [
        f"Written by `{cmd}` ({date or time.strftime('%Y-%m-%d %H:%M')}, {wall / 60:.1f} min).",
        "",
        machine_line(info),
        "",
        "Protocol: one process; per lattice, the first event (Taichi compilation) is timed apart "
        "and excluded; then events (`Predictor.step`) and floor samples alternate one by one, "
        "and naive refactorizations are spread evenly among them, so that the shared machine's "
        "noise hits them alike. Times are medians unless marked mean. *Floor*: a bare rank-3 (2D) / rank-6 (3D) "
        "CHOLMOD downdate `factor.downdate(rows, C)` of an intact interior beam (C from "
        "`low_rank_factor(pred.ke[e])`, computed outside the timer) plus one "
        "`factor.solve(pred.rhs)`, on the predictor's own factor; the beam is then marked broken "
        "so the state stays consistent. *Naive peer*: `Factor(pred.current_k_ff())` (symbolic "
        "analysis + supernodal numeric factorization) plus one solve; the assembly of "
        "`current_k_ff()` is listed apart and not counted in the ratio. The naive solution "
        "matches the downdated factor's to the relative difference shown (a consistency check "
        "of the downdates). Targets (issue 3, item 8): event <= 1.25 x floor; refactor >= 40 x "
        "event at about 45,000 dofs.",
        "",
        "### Lattices",
        "",
        "| lattice | particles | beams | free dofs | build: lattice + model (s) | Predictor set-up: "
        "assembly + first factorization (s) | first event, incl. Taichi compilation (s) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for s in main:
        lines.append(f"| {describe(s)} | {s['particles']} | {s['beams']} | {s['free_dofs']} | "
                     f"{s['t_build']:.2f} | {s['t_setup']:.2f} | {s['t_first_event']:.2f} |")
    lines += [
        "",
        "### Per event (ms; mean over the events; bookkeeping = wall - the timed phases)",
        "",
        "| lattice | events | kernels | downdate | solve | connectivity | refactor | bookkeeping "
        "| **mean** | **median** | min - max |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for s in main:
        g = lambda k: ms(s[f"event_mean_{k}"])  # noqa: E731
        lines.append(f"| {describe(s)} | {s['events']} | {g('kernels')} | {g('downdate')} | "
                     f"{g('solve')} | {g('connectivity')} | {g('refactor')} | {g('bookkeeping')} | "
                     f"**{g('total')}** | **{ms(s['event_median_total'])}** | "
                     f"{ms(s.get('event_min_total'))} - {ms(s.get('event_max_total'))} |")
    lines += [
        "",
        "### Floor, naive peer, ratios",
        "",
        "| lattice | floor: downdate + solve (ms) | floor samples | event's own downdate + solve "
        "(ms) | C prep (ms) | naive: assembly (s) | naive: factor + solve (s) | naive rel. diff "
        "| event / floor (target <= 1.25) | event / its own downdate + solve | refactor / event "
        "(target >= 40) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for s in main:
        ok1 = "yes" if s["ratio_event_floor"] <= 1.25 else "**no**"
        ok2 = "yes" if s["ratio_naive_event"] >= 40 else "**no**"
        diff = s["naive_max_rel_diff"]
        lines.append(
            f"| {describe(s)} | {ms(s['floor_median_downdate'])} + {ms(s['floor_median_solve'])} "
            f"= **{ms(s['floor_median_total'])}** | {s['floor_samples']} | "
            f"{ms(s['inevent_median_dd_solve'])} | {ms(s['floor_median_prep'])} | "
            f"{s['naive_median_assembly']:.2f} | **{s['naive_median_total']:.2f}** "
            f"({s['naive_samples']}x) | {diff:.1e} | **{s['ratio_event_floor']:.2f}** "
            f"(means {s['ratio_event_floor_mean']:.2f}) {ok1} | {s['ratio_event_own']:.2f} | "
            f"**{s['ratio_naive_event']:.0f}** {ok2} |")
    lines += ["", "Reading:"]
    for s in main:
        lines.append(
            f"- {describe(s)}, {s['free_dofs']} free dofs: event / floor "
            f"{s['ratio_event_floor']:.2f} (target <= 1.25: "
            f"{'met' if s['ratio_event_floor'] <= 1.25 else 'missed'}), refactor / event "
            f"{s['ratio_naive_event']:.0f} (target >= 40: "
            f"{'met' if s['ratio_naive_event'] >= 40 else 'missed'}). Overhead above the "
            f"downdate + solve: kernels {ms(s['event_mean_kernels'])} ms mean, "
            f"{ms(s['event_min_kernels'])} ms in the fastest event; bookkeeping "
            f"{ms(s['event_mean_bookkeeping'])} ms; connectivity {ms(s['event_mean_connectivity'])} ms.")
    lines += [
        "- The Taichi kernels run on 2 threads; on this shared machine their time varies by "
        "several times from event to event (a parallel loop waits for its slowest thread), so "
        "their mean is well above their fastest event.",
        "- The floor's beams are random interior beams, the events' beams are the critical ones; "
        "the downdate cost depends on where the beam's dofs sit in the elimination tree, which is "
        "why the event's own downdate + solve is also listed (event / its own downdate + solve "
        "is the overhead ratio free of that choice).",
        "- First event: " + "; ".join(
            f"{describe(s)} {s['t_first_event']:.2f} s, of which downdate "
            f"{s['first_event_phases']['downdate']:.2f} s and kernels "
            f"{s['first_event_phases']['kernels']:.2f} s" for s in main) +
        ". The kernels compile on the first lattice of each dimension only; the first downdate "
        "of every factor is slower because CHOLMOD's update/downdate works on a simplicial LDL' "
        "factor and converts the supernodal factor first.",
    ]
    refs = [s for s in main if s["refactorizations"]]
    if refs:
        lines += ["", "Drift refactorizations during the timed events: " + ", ".join(
            f"{describe(s)}: {s['refactorizations']}" for s in refs) + "."]
    lines += [
        "",
        "### Growth with the number of dofs",
        "",
        "Same protocol (2 naive samples each); the 2D and cube lattices above are "
        "included. Exponent b of a least-squares fit t = a n^b on log-log axes (n = free dofs).",
        "",
        "| lattice | free dofs | event median (ms) | floor (ms) | event / floor | naive factor + "
        "solve (s) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for s in sorted(scaling, key=lambda s: (s["dim"], s["free_dofs"])):
        nv = f"{s['naive_median_total']:.3f}" if s["naive_samples"] else "-"
        lines.append(f"| {describe(s)} | {s['free_dofs']} | {ms(s['event_median_total'])} | "
                     f"{ms(s['floor_median_total'])} | {s['ratio_event_floor']:.2f} | {nv} |")
    lines += ["", "| fit | event exponent | floor exponent | naive exponent | range (free dofs) |",
              "|---|---:|---:|---:|---:|"]
    for key, f in fits.items():
        rng = f"{f['n_min']} - {f['n_max']}"
        nv = f"{f['naive']:.2f}" if f.get("naive") is not None else "-"
        lines.append(f"| {key} | **{f['event']:.2f}** | {f['floor']:.2f} | {nv} | {rng} |")
    rel = os.path.relpath(plot, doc.parent)
    lines += ["", f"![per-event cost against dofs]({rel})", ""]
    return "\n".join(lines)


def plot_scaling(scaling: list[dict], extra: list[dict], fits: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 5))
    colors = {2: "tab:blue", 3: "tab:orange"}
    for dim in (2, 3):
        rows = sorted((s for s in scaling if s["dim"] == dim), key=lambda s: s["free_dofs"])
        if not rows:
            continue
        n = np.array([s["free_dofs"] for s in rows])
        c = colors[dim]
        ev = np.array([s["event_median_total"] for s in rows])
        fl = np.array([s["floor_median_total"] for s in rows])
        fit = fits.get(f"{dim}D")
        ax.loglog(n, ev, "o-", color=c,
                  label=f"{dim}D event" + (f" (b = {fit['event']:.2f})" if fit else ""))
        ax.loglog(n, fl, "^--", color=c, alpha=0.7, label=f"{dim}D floor: downdate + solve")
        nv = [(s["free_dofs"], s["naive_median_total"]) for s in rows if s["naive_samples"]]
        if nv:
            ax.loglog(*zip(*nv), "s:", color=c, alpha=0.6, label=f"{dim}D naive: factor + solve")
    for s in extra:
        ax.loglog([s["free_dofs"]], [s["event_median_total"]], "D", color="tab:red",
                  label=f"{describe(s)} event")
        ax.loglog([s["free_dofs"]], [s["floor_median_total"]], "v", color="tab:red",
                  markerfacecolor="none", markersize=10, label=f"{describe(s)} floor")
    ax.set_xlabel("free dofs")
    ax.set_ylabel("seconds")
    ax.set_title("tdem event loop: per-event cost")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small lattices, few events (smoke run)")
    ap.add_argument("--doc", type=Path, help="markdown file (default docs/performance.md; "
                    "out/bench/performance_quick.md with --quick)")
    ap.add_argument("--plot", type=Path, help="PNG (default docs/event_scaling.png)")
    ap.add_argument("--json", type=Path, help="raw results (default out/bench/bench_events.json)")
    ap.add_argument("--no-3d-scaling", action="store_true", help="skip the 3D growth series")
    ap.add_argument("--render", type=Path, metavar="JSON",
                    help="only rewrite the section and plot from a saved results file")
    args = ap.parse_args(argv)
    if args.render:
        data = json.loads(args.render.read_text())
        args.quick = data["settings"]["quick"]
        doc = args.doc or ROOT / ("out/bench/performance_quick.md" if args.quick
                                  else "docs/performance.md")
        plot = args.plot or ROOT / ("out/bench/event_scaling_quick.png" if args.quick
                                    else "docs/event_scaling.png")
        finish(data, args, doc, plot)
        return 0

    import taichi as ti
    ti.init(arch=ti.cpu, default_fp=ti.f64, log_level=ti.ERROR)

    if args.quick:
        main_set = [("2D plate", plate_spec(32)), ("3D cube", box_spec((6, 6, 6), (1, 1, 1))),
                    ("3D beam", box_spec((30, 3, 2), (5.0, 0.5, 0.2)))]
        plates, cubes = [12, 16, 24], [4, 5]
        events, naives, s_events, s_naives = 6, 2, 6, 1
        doc = args.doc or ROOT / "out/bench/performance_quick.md"
        plot = args.plot or ROOT / "out/bench/event_scaling_quick.png"
        js = args.json or ROOT / "out/bench/bench_events_quick.json"
    else:
        main_set = [("2D plate", plate_spec(128)), ("3D cube", box_spec((20, 20, 20), (1, 1, 1))),
                    ("3D beam", box_spec((150, 15, 6), (5.0, 0.5, 0.2)))]
        plates, cubes = [32, 64, 192], [8, 12, 16]
        events, naives, s_events, s_naives = 20, 3, 20, 2
        doc = args.doc or ROOT / "docs/performance.md"
        plot = args.plot or ROOT / "docs/event_scaling.png"
        js = args.json or ROOT / "out/bench/bench_events.json"
    if args.no_3d_scaling:
        cubes = []

    t0 = T()
    info = machine()

    def log(msg):
        print(f"[{T() - t0:6.0f} s] {msg}", flush=True)

    log(machine_line(info))
    main_res = [measure(name, spec, events, naives, log)
                for name, spec in main_set]
    scaling = [s for s in main_res if s["name"] in ("2D plate", "3D cube")]
    for n in plates:
        scaling.append(measure("2D plate", plate_spec(n), s_events, s_naives, log))
    for n in cubes:
        scaling.append(measure("3D cube", box_spec((n, n, n), (1, 1, 1)), s_events, s_naives, log))
    fits = {}
    for dim in (2, 3):
        rows = [s for s in scaling if s["dim"] == dim]
        if len(rows) < 2:
            continue
        n = [s["free_dofs"] for s in rows]
        nv = [s for s in rows if s["naive_samples"]]
        fits[f"{dim}D"] = {
            "event": loglog_slope(n, [s["event_median_total"] for s in rows])[0],
            "floor": loglog_slope(n, [s["floor_median_total"] for s in rows])[0],
            "naive": loglog_slope([s["free_dofs"] for s in nv], [s["naive_median_total"] for s in nv])[0]
            if len(nv) >= 2 else None,
            "n_min": min(n), "n_max": max(n)}
    data = {"machine": info, "main": main_res, "scaling": scaling, "fits": fits,
            "wall": T() - t0, "settings": {"quick": args.quick},
            "date": time.strftime("%Y-%m-%d %H:%M")}
    js.parent.mkdir(parents=True, exist_ok=True)
    js.write_text(json.dumps(data, indent=1, default=float))
    finish(data, args, doc, plot)
    log(f"wrote {doc}, {plot}, {js}")
    return 0


def finish(data: dict, args, doc: Path, plot: Path) -> None:
    main_res, scaling, fits = data["main"], data["scaling"], data["fits"]
    plot_scaling(scaling, [s for s in main_res if s["name"] == "3D beam"], fits, plot)
    body = report(main_res, scaling, fits, data["machine"], args, data["wall"], plot, doc,
                  data.get("date"))
    write_section(doc, "Event loop", body)
    print(body)


if __name__ == "__main__":
    sys.exit(main())
