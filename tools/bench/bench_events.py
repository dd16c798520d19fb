#!/usr/bin/env python
"""Benchmark of the event loop: each event against two floors on the same beams, side by side.

Writes the "## Event loop" section of docs/performance.md (only that section is replaced) and
the plot docs/event_scaling.png.

    .venv/bin/python tools/bench/bench_events.py            # the targets' lattices (a few minutes)
    .venv/bin/python tools/bench/bench_events.py --growth   # also 2D 32^2 and 3D 8^3 to 16^3
    .venv/bin/python tools/bench/bench_events.py --quick    # smoke run on small lattices (out/bench/)

The protocol is PROTOCOL below (it is written into the report too): events and the bare and fused
floors alternate one by one on the very same beams, as ratios in one run.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
from tdem.studies.report import machine, machine_line, replace_titled_section  # noqa: E402

PHASES = ("kernels", "downdate", "solve", "connectivity", "refactor")
PROTOCOL = (
    "Protocol: one process; per lattice one Predictor and two mirror factors of the same K_ff. "
    "After each event (`Predictor.step()`: tdem's one-pass downdate carries the forward "
    "solve, then the back solve alone) the mirrors take the very beams the event broke "
    "(`Predictor.beam_term`), timed: *bare floor*, CHOLMOD's bare downdate "
    "`downdate(rows, C)` of an untracked factor plus one full solve `solve(rhs)` (an event with "
    "CHOLMOD alone and no tracked right-hand side); *fused floor*, CHOLMOD's fused "
    "`cholmod_updown_solve` "
    "(`Factor(..., method=\"cholmod\").downdate(rows, C, delta)` of a tracked factor) plus "
    "CHOLMOD's back solve (`solution_by_cholmod()`: cholmod_solve2, CHOLMOD_DLt, one thread; the "
    "event's own back solve is the shim's, bitwise the same, on two threads where L is large). "
    "So events and both floors alternate one by one on identical beams and the shared machine's "
    "noise hits them alike.")
TARGET_OLD, TARGET_NEW = 0.75, 1.15      # targets: 3D event / bare floor, 2D event / fused floor
T, CPU = time.perf_counter, time.process_time      # wall; CPU of every thread of the process


# --------------------------------------------------------------------------- lattices
def plate_spec(n: int) -> dict:
    """1 m x 1 m plate, n x n cells, tension along x (tdem.studies.variants.plate supports and load)."""
    from tdem.studies.variants import plate
    d = plate(cells=(n, n), seed=1)
    d["geometry"]["box"] = [1.0, 1.0]
    return d


def box_spec(cells, box) -> dict:
    """3D box in tension along x (tdem.studies.variants.bar3d supports and load)."""
    from tdem.studies.variants import bar3d
    d = bar3d(cells=tuple(cells))
    d["geometry"]["box"] = [float(b) for b in box]
    return d


# --------------------------------------------------------------------------- measurement
class Bench:
    """One lattice: a Predictor and its two mirror factors (bare floor, fused floor)."""

    def __init__(self, spec: dict):
        from tdem.prediction import Predictor
        from tdem.run import prepare
        from tdem.studies.variants import parse
        t = T()
        pipe = prepare(parse(spec, Path("test.toml"), digest="test"))
        self.t_build = T() - t
        t = T()
        self.pred = Predictor(pipe.model, pipe.dofmap)
        self.t_setup = T() - t
        lat = pipe.lattice
        self.info = {"dim": lat.dim, "cells": list(spec["lattice"]["cells"]),
                     "box": spec["geometry"]["box"], "particles": lat.particle_count,
                     "beams": lat.beam_count, "free_dofs": self.pred.factor.n,
                     "t_build": self.t_build, "t_setup": self.t_setup}
        self.t_factor = self._mirror()
        self.events, self.old, self.new = [], [], []
        self.done_ops, self.stopped = 0, None

    def _mirror(self) -> float:
        """(Re)build both mirrors from the predictor's current K_ff; returns one factor time."""
        from tdem.solver import Factor
        k = self.pred.current_k_ff()
        t = T()
        self.f_old = Factor(k)
        t_factor = T() - t
        self.rhs = self.pred.state.rhs.copy()
        self.rhs_old = self.rhs.copy()
        self.f_new = Factor(k, rhs=self.rhs, method="cholmod")
        return t_factor

    def step(self) -> None:
        """One event, then the same beams on the mirrors."""
        pred = self.pred
        before = {p: pred.state.timers.get(p, 0.0) for p in PHASES}
        t, c = T(), CPU()
        try:
            ev = pred.step()
        except StopIteration:
            self.stopped = "no breakable beam"
            return
        wall, cpu = T() - t, CPU() - c
        row = {p: pred.state.timers.get(p, 0.0) - before[p] for p in PHASES}
        row["total"], row["bookkeeping"] = wall, wall - sum(row.values())
        row["cpu"] = cpu
        self.events.append(row)
        self.stopped = "disconnected" if ev.disconnected else None
        f = pred.factor
        order = (1, 2) if len(self.events) % 2 else (2, 1)     # alternated: no cache bias
        setting = f.threads                          # what the run's own events use
        for threads in order:                        # the event's back solve, alone, both ways
            f.back_threads(threads, any_load=threads == 2)
            t = T()
            f.solution()
            row[f"back{threads}"] = T() - t
        f.back_threads(*setting)
        self._follow(pred.state.ops[self.done_ops:])
        self.done_ops = len(pred.state.ops)

    def _follow(self, ops: list) -> None:
        from tdem.prediction import OP_BREAK
        if any(kind != OP_BREAK for kind, _ in ops):
            self._mirror()
            return
        terms = [self.pred.beam_term(e) for _, e in ops]
        t, cpu = T(), CPU()
        for rows, c, delta in terms:
            self.f_old.downdate(rows, c)
            if delta is not None:
                self.rhs_old[rows] += delta
        t_dd = T() - t
        self.f_old.solve(self.rhs_old)
        self.old.append(sample(t, t_dd, cpu))
        t, cpu = T(), CPU()
        for rows, c, delta in terms:
            self.f_new.downdate(rows, c, delta)
        t_dd = T() - t
        self.f_new.solution_by_cholmod()
        self.new.append(sample(t, t_dd, cpu))


def sample(t: float, t_dd: float, cpu: float) -> dict:
    """A floor sample started at t (CPU clock at cpu) whose downdate took t_dd."""
    total = T() - t
    return {"downdate": t_dd, "solve": total - t_dd, "total": total, "cpu": CPU() - cpu}


def median(rows: list[dict], key: str) -> float:
    return float(np.median([r[key] for r in rows])) if rows else float("nan")


def measure(spec: dict, events: int, log) -> dict:
    t0 = T()
    b = Bench(spec)
    s = dict(b.info)
    log(f"{describe(s)}: {s['particles']} particles, {s['free_dofs']} free dofs; build "
        f"{b.t_build:.2f} s, setup {b.t_setup:.2f} s, mirror factor {b.t_factor:.2f} s")
    t = T()
    b.step()                                   # compiles the Taichi kernels: timed apart
    s["t_first_event"] = T() - t
    b.events, b.old, b.new = [], [], []
    while len(b.events) < events and not b.stopped:
        b.step()
    for key in PHASES + ("bookkeeping", "total", "cpu", "back1", "back2"):
        s[f"event_{key}"] = median(b.events, key)
        s[f"event_mean_{key}"] = float(np.mean([r[key] for r in b.events]))
    for name, rows in (("old", b.old), ("new", b.new)):
        for key in ("downdate", "solve", "total", "cpu"):
            s[f"{name}_{key}"] = median(rows, key)
    check = b.pred.factor.solution()
    s["mirror_rel_diff"] = float(np.linalg.norm(b.f_new.solution_by_cholmod() - check) / np.linalg.norm(check))
    s.update(events=len(b.events), stopped=b.stopped, t_factor=b.t_factor, wall=T() - t0,
             refactorizations=b.pred.state.refactorizations, max_residual=b.pred.state.max_residual,
             ratio_old=s["event_total"] / s["old_total"], ratio_new=s["event_total"] / s["new_total"],
             cpu_old=s["event_cpu"] / s["old_cpu"], cpu_new=s["event_cpu"] / s["new_cpu"])
    log(f"  event {ms(s['event_total'])} ms, bare floor {ms(s['old_total'])} ms, fused floor "
        f"{ms(s['new_total'])} ms: event / bare {s['ratio_old']:.2f}, event / fused {s['ratio_new']:.2f}")
    return s


# --------------------------------------------------------------------------- report
def ms(x: float) -> str:
    if x is None or not np.isfinite(x):
        return "-"
    x *= 1e3
    return f"{x:.3g}" if x < 100 else f"{x:.0f}"


def describe(s: dict) -> str:
    size = " x ".join(str(x) for x in s["cells"])
    return f"{s['dim']}D {size} ({' x '.join(f'{x:g}' for x in s['box'])} m)"


def verdict(s: dict) -> str:
    key, target, name = ("old", TARGET_OLD, "bare") if s["dim"] == 3 else ("new", TARGET_NEW, "fused")
    wall, cpu = s[f"ratio_{key}"], s[f"cpu_{key}"]
    return f"event / {name} floor {wall:.2f} (target <= {target}: " \
           f"{'met' if wall <= target else 'missed'}; in CPU time {cpu:.2f})"


def report(res: list[dict], data: dict, cmd: str) -> str:
    lines = [f"Written by `{cmd}` ({data['date']}, {data['wall'] / 60:.1f} min).", "",
             machine_line(data["machine"]), "", PROTOCOL, "",
             "Times are medians over the events after the first (which compiles the Taichi "
             "kernels); ratios are of medians. Targets: 3D event <= "
             f"{TARGET_OLD} x bare floor; 2D event <= {TARGET_NEW} x fused floor.", "",
             "| lattice | particles | free dofs | events | first event (s) | factor (s) | kernels "
             "| downdate | solve | connectivity | bookkeeping | **event** | bare floor: downdate + "
             "solve | fused floor: downdate + back solve | **event / bare floor** | **event / fused "
             "floor** | CPU: event / bare, / fused floor | back solve: 1 thread, 2 threads | mirror "
             "rel. diff |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for s in res:
        e = lambda k: ms(s[f"event_{k}"])  # noqa: E731
        lines.append(
            f"| {describe(s)} | {s['particles']} | {s['free_dofs']} | {s['events']} | "
            f"{s['t_first_event']:.2f} | {s['t_factor']:.2f} | {e('kernels')} | {e('downdate')} | "
            f"{e('solve')} | {e('connectivity')} | {e('bookkeeping')} | **{e('total')}** | "
            f"{ms(s['old_downdate'])} + {ms(s['old_solve'])} = {ms(s['old_total'])} | "
            f"{ms(s['new_downdate'])} + {ms(s['new_solve'])} = {ms(s['new_total'])} | "
            f"**{s['ratio_old']:.2f}** | **{s['ratio_new']:.2f}** | {s['cpu_old']:.2f}, "
            f"{s['cpu_new']:.2f} | {e('back1')}, {e('back2')} | {s['mirror_rel_diff']:.0e} |")
    lines += ["", "Times in ms except where marked (s). *CPU*: the same ratios of medians in CPU "
              "time (`time.process_time`, every thread of the process), which the other jobs of a "
              "shared machine do not inflate (an upper bound of the quiet machine's wall ratio: "
              "the kernels' and the back solve's two threads both count). *Back solve*: after each "
              "event, the predictor's back solve `solution()` timed again alone with one thread "
              "and with two, in alternating order (`Factor.back_threads`; bitwise the same "
              "result; the event itself "
              "uses two where L is large enough). *Mirror rel. diff*: the fused-floor mirror's "
              "unit solution against the predictor's after the last event (same beams broken).",
              "", "Reading:"]
    lines += [f"- {describe(s)}: {verdict(s)}; overhead above the event's own downdate + solve: "
              f"kernels {ms(s['event_kernels'])} ms (mean {ms(s['event_mean_kernels'])}), "
              f"bookkeeping {ms(s['event_bookkeeping'])} ms, connectivity "
              f"{ms(s['event_connectivity'])} ms; max residual {s['max_residual']:.1e}, "
              f"{s['refactorizations']} refactorizations." for s in res]
    rel = os.path.relpath(data["plot"], Path(data["doc"]).parent)
    return "\n".join(lines + ["", f"![per-event cost against dofs]({rel})", ""])


def plot(res: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 5))
    for dim, c in ((2, "tab:blue"), (3, "tab:orange")):
        rows = sorted((s for s in res if s["dim"] == dim), key=lambda s: s["free_dofs"])
        n = [s["free_dofs"] for s in rows]
        for key, mark, label in (("event_total", "o-", "event"), ("old_total", "^--", "bare floor"),
                                 ("new_total", "v:", "fused floor")):
            if rows:
                ax.loglog(n, [s[key] for s in rows], mark, color=c, label=f"{dim}D {label}")
    ax.set_xlabel("free dofs")
    ax.set_ylabel("seconds per event")
    ax.set_title("tdem event loop: event against its floors (same beams)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def lattices(args) -> list[dict]:
    if args.quick:
        return [plate_spec(24), plate_spec(32), box_spec((6, 6, 6), (1, 1, 1)),
                box_spec((30, 3, 2), (5.0, 0.5, 0.2))]
    out = [plate_spec(n) for n in ([32] if args.growth else []) + [64, 128, 192]]
    out += [box_spec((n, n, n), (1, 1, 1)) for n in ([8, 12, 16] if args.growth else [])]
    return out + [box_spec((20, 20, 20), (1, 1, 1)), box_spec((150, 15, 6), (5.0, 0.5, 0.2))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small lattices, few events (smoke run)")
    ap.add_argument("--growth", action="store_true", help="also the smaller 2D and 3D lattices")
    ap.add_argument("--events", type=int, default=20, help="timed events per lattice")
    ap.add_argument("--doc", type=Path, help="markdown file (default docs/performance.md; "
                    "out/bench/performance_quick.md with --quick)")
    args = ap.parse_args(argv)
    out = ROOT / ("out/bench" if args.quick else "docs")
    doc = args.doc or out / ("performance_quick.md" if args.quick else "performance.md")
    png = out / ("event_scaling_quick.png" if args.quick else "event_scaling.png")
    from tdem.backend import init_taichi
    init_taichi("cpu")
    t0, info = T(), machine()

    def log(msg):
        print(f"[{T() - t0:6.0f} s] {msg}", flush=True)

    log(machine_line(info))
    res = [measure(spec, 6 if args.quick else args.events, log) for spec in lattices(args)]
    data = {"machine": info, "results": res, "wall": T() - t0, "plot": str(png), "doc": str(doc),
            "date": time.strftime("%Y-%m-%d %H:%M")}
    (ROOT / "out/bench").mkdir(parents=True, exist_ok=True)
    (ROOT / "out/bench/bench_events.json").write_text(json.dumps(data, indent=1, default=float))
    plot(res, png)
    flags = "".join(f" --{k}" for k in ("quick", "growth") if getattr(args, k))
    flags += f" --events {args.events}" if args.events != 20 else ""
    body = report(res, data, ".venv/bin/python tools/bench/bench_events.py" + flags)
    replace_titled_section(doc, "Event loop", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
