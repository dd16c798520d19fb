#!/usr/bin/env python
"""Benchmark of the one pass's SIMD row loop and of batched downdates, side by side in one run.

Writes the section "The one pass in SIMD, batched downdates" of docs/performance.md (only that
section is replaced); the raw numbers go to out/bench/bench_onepass.json.

    .venv/bin/python tools/bench/bench_onepass.py           # 3D 20^3 (about 15 min)
    .venv/bin/python tools/bench/bench_onepass.py --quick   # 3D 10^3 smoke run (out/bench/)

Everything runs on one solver thread (TDEM_SOLVER_THREADS=1, set here). PROTOCOL_EVENTS and
PROTOCOL_PEAK below say what is measured; they are written into the report too.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from tdem.solver import SOLVER_THREADS_VAR, Factor
from tdem.studies.report import machine, machine_line, replace_titled_section

ROOT = Path(__file__).resolve().parents[2]
TITLE = "The one pass in SIMD, batched downdates"
DROP, BATCH = 0.7, 0.01          # a run stops below DROP x its peak; the batch tolerance
TARGET_EVENT, TARGET_SPEEDUP, TARGET_PEAK = 0.8, 2.0, 0.01
T, CPU, TCPU = time.perf_counter, time.process_time, time.thread_time
PROTOCOL_EVENTS = (
    "Per-event protocol: one Predictor (the exact loop) and two mirror factors of the same "
    "K_ff; after each event the mirrors take the very beams it broke (`Predictor.beam_term`): "
    "the tracked mirror by tdem's one pass with each of its row loops in turn, AVX-512, AVX2 "
    "and scalar (`Factor.simd`; in an order that rotates from event to event, each downdate but "
    "the last undone by the update), the bare mirror by CHOLMOD's bare downdate "
    "(`cholmod_updown` of an untracked factor); then the tracked mirror's back solve "
    "(`solution()`) and the bare mirror's full solve (`solve(rhs)`). *Event* = one "
    "pass + back solve, *bare floor* = CHOLMOD's bare downdate + full solve (an event with "
    "CHOLMOD alone). Times are this thread's CPU time (`time.thread_time`: the machine is "
    "shared, and its other jobs inflate CPU time far less than wall time); ratios are per "
    "event, then their median and quartiles over the events.")
PROTOCOL_PEAK = (
    "Time-to-peak protocol: the same lattice run from the Predictor's set-up (the factorization "
    "included) to the event of the largest force, the run going on until the force falls below "
    f"{DROP} x its peak; exact loop (`batch_tolerance = 0`) and batched (`batch_tolerance = "
    f"{BATCH}`: every beam within {BATCH:.0%} of the critical load factor breaks in the same "
    "event), the batch's beams one after another in one call (`Factor.downdate_many`, the "
    "default) and in one pass over the union of their paths (`Factor.batch_groups(8)`: passes "
    "of up to 8 beams; bitwise the same factor); the "
    "runs alternate, repeated. Times are the process's CPU time (`time.process_time`, the "
    "Taichi kernels' threads included) and wall time.")


# --------------------------------------------------------------------------- lattice
def spec(n: int) -> dict:
    """The 3D n^3 box (1 m) in tension along x, theta_cr = 1 rad (tools/bench/bench_peer.py's case)."""
    from tdem.studies.variants import bar3d
    d = bar3d(cells=(n, n, n))
    d["geometry"]["box"] = [1.0, 1.0, 1.0]
    d["concrete"]["theta_cr"] = 1.0
    d["analysis"] = {"max_events": 20000, "stop_force_drop": DROP}
    return d


def pipeline(n: int):
    from tdem.run import prepare
    from tdem.studies.variants import parse
    return prepare(parse(spec(n), Path("bench.toml"), digest="bench"))


# --------------------------------------------------------------------------- per event
def timed(fn) -> float:
    t = TCPU()
    fn()
    return TCPU() - t


def mirror_step(mirrors: dict, terms: list, rhs: np.ndarray, turn: int) -> dict:
    """The event's beams on the tracked mirror at each SIMD level (rotating order; undone by
    the update after each but the last) and on the bare one, then the back and full solves."""
    row = {}
    f, bare = mirrors["tracked"], mirrors["bare"]
    levels = list(enumerate(Factor.SIMD_LEVELS))
    order = levels[turn % 3:] + levels[:turn % 3]
    for k, (level, name) in enumerate(order):
        f.simd(level)

        def go():
            for rows, c, delta in terms:
                f.downdate(rows, c, delta)
        row[name] = timed(go)
        if k < len(order) - 1:
            for rows, c, delta in terms:
                f.update(rows, c, None if delta is None else -delta)

    def go_bare():
        for rows, c, delta in terms:
            bare.downdate(rows, c)
            if delta is not None:
                rhs[rows] += delta
    row["bare"] = timed(go_bare)
    f.simd()
    row["back"] = timed(f.solution)
    row["full"] = timed(lambda: bare.solve(rhs))
    return row


def per_event(pipe, events: int, log) -> dict:
    from tdem.prediction import OP_BREAK, Predictor
    pred = Predictor(pipe.model, pipe.dofmap)
    k = pred.current_k_ff()
    mirrors = {"tracked": Factor(k, rhs=pred.state.rhs.copy()), "bare": Factor(k)}
    levels = [mirrors["tracked"].simd(level) for level in range(3)]
    rhs = pred.state.rhs.copy()
    rows, done = [], 0
    pred.step()                                    # compiles the Taichi kernels: not timed
    for turn in range(events + 1):
        if turn:
            t, c = T(), CPU()
            ev = pred.step()
            wall, cpu = T() - t, CPU() - c
        ops = pred.state.ops[done:]
        done = len(pred.state.ops)
        if any(kind != OP_BREAK for kind, _ in ops):
            raise RuntimeError("a pin or refactorization in the timed events: take fewer events")
        row = mirror_step(mirrors, [pred.beam_term(e) for _, e in ops], rhs, turn)
        if turn:
            row.update(event_wall=wall, event_cpu=cpu, beams=len(ev.beams))
            rows.append(row)
    f = mirrors["tracked"]
    u, ref = pred.factor.solution(), mirrors["bare"].solve(rhs)
    out = {"rows": rows, "levels": levels, "n": k.shape[0], "l_entries": f.info()["l_entries"],
           "mirror_rel_diff": float(np.linalg.norm(u - ref) / np.linalg.norm(ref))}
    log(f"  {len(rows)} events: AVX-512 {ms(med(rows, 'AVX-512'))} ms, AVX2 {ms(med(rows, 'AVX2'))} ms, "
        f"scalar {ms(med(rows, 'scalar'))} ms, bare {ms(med(rows, 'bare'))} ms, back "
        f"{ms(med(rows, 'back'))} ms, full {ms(med(rows, 'full'))} ms")
    return out


# --------------------------------------------------------------------------- time to the peak
def to_peak(pipe, tol: float, groups: int) -> dict:
    """One run from the Predictor's set-up to DROP below its peak."""
    from tdem.prediction import Predictor
    t0, c0 = T(), CPU()
    pred = Predictor(pipe.model, pipe.dofmap, batch_tolerance=tol)
    pred.factor.batch_groups(groups)
    t_setup, cpu_setup = T() - t0, CPU() - c0
    peak = {"force": 0.0}
    beams = events = 0
    while True:
        try:
            ev = pred.step()
        except StopIteration:
            break
        events += 1
        beams += len(ev.beams)
        if ev.force > peak["force"]:
            peak = {"force": float(ev.force), "event": events, "beams": beams,
                    "wall": T() - t0, "cpu": CPU() - c0}
        if ev.disconnected or ev.force < DROP * peak["force"]:
            break
    return dict(peak, tol=tol, groups=groups, t_setup=t_setup, cpu_setup=cpu_setup,
                events_run=events, downdate=pred.state.timers["downdate"], solve=pred.state.timers["solve"])


def peaks(pipe, repeats: int, log) -> list[dict]:
    runs = []
    variants = [(0.0, 1), (BATCH, 1), (BATCH, 8)]
    for rep in range(repeats):
        for tol, groups in variants[rep % 3:] + variants[:rep % 3]:
            r = to_peak(pipe, tol, groups)
            runs.append(r)
            log(f"  batch {tol:g}, groups {groups}: peak {r['force']:.6g} N at event {r['event']} "
                f"({r['beams']} beams), {r['cpu']:.2f} s CPU ({r['cpu_setup']:.2f} set-up), "
                f"{r['wall']:.2f} s wall")
    return runs


# --------------------------------------------------------------------------- report
def med(rows: list[dict], key: str) -> float:
    return float(np.median([r[key] for r in rows]))


def quart(values) -> str:
    q = np.percentile(values, [25, 50, 75])
    return f"{q[1]:.2f} ({q[0]:.2f}-{q[2]:.2f})"


def ms(x: float) -> str:
    x *= 1e3
    return f"{x:.3g}" if x < 100 else f"{x:.0f}"


def spread(values) -> str:
    v = np.asarray(values, dtype=float)
    return f"{np.median(v):.2f}" + (f" ({v.min():.2f}-{v.max():.2f})" if len(v) > 1 else "")


def cpu_flags() -> str:
    """The CPU's family/model and its SIMD flags, from /proc/cpuinfo."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return "?"
    field = {}
    for line in text.splitlines():
        if ":" in line:
            key, _, value = line.partition(":")
            field.setdefault(key.strip(), value.strip())
    flags = set(field.get("flags", "").split())
    simd = [f for f in ("avx2", "fma", "avx512f") if f in flags]
    return f"family {field.get('cpu family', '?')} model {field.get('model', '?')}, " \
           f"flags {', '.join(simd) or 'no AVX2'}"


def event_table(ev: dict) -> list[str]:
    rows = ev["rows"]
    names = ("AVX-512", "AVX2", "scalar")
    ratio = lambda a, b: [r[a] / r[b] for r in rows]  # noqa: E731
    event = {name: [(r[name] + r["back"]) / (r["bare"] + r["full"]) for r in rows] for name in names}
    best = names[2 - max(ev["levels"])]
    verdict = "met" if np.median(event[best]) <= TARGET_EVENT else "missed"
    used = ", ".join(f"{name} {'yes' if level == want else 'no (scalar below it here)'}"
                     for name, level, want in zip(names[:2], ev["levels"][::-1][:2], (2, 1)))
    return [
        f"{len(rows)} events of the exact loop ({ev['n']} free dofs, {ev['l_entries']} entries "
        f"of L), one beam each (rank 6); medians (quartiles) over the events, CPU ms:", "",
        "| one pass: AVX-512 | AVX2 | scalar | CHOLMOD bare downdate | back solve | full solve |"
        " AVX-512 / scalar | AVX2 / scalar | AVX-512 / bare | **event / bare floor**: AVX-512 |"
        " AVX2 | scalar |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        f"| {ms(med(rows, 'AVX-512'))} | {ms(med(rows, 'AVX2'))} | {ms(med(rows, 'scalar'))} | "
        f"{ms(med(rows, 'bare'))} | {ms(med(rows, 'back'))} | {ms(med(rows, 'full'))} | "
        f"{quart(ratio('AVX-512', 'scalar'))} | {quart(ratio('AVX2', 'scalar'))} | "
        f"{quart(ratio('AVX-512', 'bare'))} | **{quart(event['AVX-512'])}** | "
        f"{quart(event['AVX2'])} | {quart(event['scalar'])} |", "",
        f"Target: event <= {TARGET_EVENT} x bare floor on one thread ({best}, the default here): "
        f"{verdict} (the three row loops give bitwise the same factor: "
        f"tests/test_onepass_batch.py); row loops in use: {used}. The whole event "
        f"(`Predictor.step()`, the Taichi kernels included): median {ms(med(rows, 'event_cpu'))} "
        f"ms CPU, {ms(med(rows, 'event_wall'))} ms wall; its unit solution against the bare "
        f"mirror's: relative difference {ev['mirror_rel_diff']:.0e}."]


def peak_table(runs: list[dict]) -> list[str]:
    exact = [r for r in runs if r["tol"] == 0.0]
    ref = max(r["force"] for r in exact)
    out = ["| run | events to the peak | beams to the peak | peak (N) | peak error | set-up, CPU s |"
           " to the peak, CPU s | to the peak, wall s | loop alone, CPU s | speed-up (CPU, with "
           "set-up) | speed-up (CPU, loop alone) |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    base = np.median([r["cpu"] for r in exact])
    base_loop = np.median([r["cpu"] - r["cpu_setup"] for r in exact])
    verdicts = []
    for tol, groups, name in ((0.0, 1, "exact loop"), (BATCH, 1, f"batch {BATCH} (beams one after another, the default)"),
                              (BATCH, 8, f"batch {BATCH}, one pass per batch (up to 8 beams)")):
        rs = [r for r in runs if r["tol"] == tol and r["groups"] == groups]
        cpu = [r["cpu"] for r in rs]
        loop = [r["cpu"] - r["cpu_setup"] for r in rs]
        err = (rs[0]["force"] - ref) / ref
        out.append(f"| {name} | {rs[0]['event']} | {rs[0]['beams']} | {rs[0]['force']:.6g} | "
                   f"{err:+.2%} | {spread([r['cpu_setup'] for r in rs])} | {spread(cpu)} | "
                   f"{spread([r['wall'] for r in rs])} | {spread(loop)} | "
                   f"{spread([base / c for c in cpu])} | {spread([base_loop / c for c in loop])} |")
        if tol:
            verdicts.append(f"{name}: {np.median([base / c for c in cpu]):.2f}x the exact loop's "
                            f"CPU time to the peak with set-up, "
                            f"{np.median([base_loop / c for c in loop]):.2f}x without, peak {err:+.2%}")
    batched = [r for r in runs if r["tol"] and r["groups"] == 1]
    slower = np.median([r["cpu"] for r in runs if r["tol"] and r["groups"] == 8]) > \
        np.median([r["cpu"] for r in batched])
    ok = base / np.median([r["cpu"] for r in batched]) >= TARGET_SPEEDUP and \
        abs(batched[0]["force"] - ref) <= TARGET_PEAK * ref
    return out + ["", f"Target: batched at least {TARGET_SPEEDUP:g}x faster to the peak, within "
                  f"{TARGET_PEAK:.0%}: {'met' if ok else 'missed'} with set-up ("
                  + "; ".join(verdicts) + ").", "",
                  "Reading: the batched runs break about as many beams as the exact loop but "
                  "solve far fewer times, so the set-up (the factorization, the same in every "
                  "run) and the beams' downdates are what is left of their time. The pass over "
                  "the union of a batch's paths brings each shared column of L into the cache "
                  "once for all the beams whose paths hold it (each beam's steps on the column in "
                  "turn), where one after another reads it from memory once a beam; each entry "
                  "still takes every beam's steps: here it is the " +
                  ("slower" if slower else "faster") + " of the two."]


def report(data: dict, cmd: str) -> str:
    info = data["machine"]
    lines = [f"Written by `{cmd}` ({data['date']}, {data['wall'] / 60:.1f} min).", "",
             machine_line(info) + f" CPU {cpu_flags()}; one solver thread.", "",
             f"Lattice: 3D {data['n']}^3 box (1 m), tension along x, theta_cr = 1 rad, "
             f"{data['particles']} particles.", "",
             "The one pass's row loop runs in AVX-512 or AVX2 where the CPU has it (chosen at "
             "run time; eight or four rows of a path column at once, each lane doing the scalar "
             "loop's multiplies and adds in its order, no fused multiply-add: bitwise the scalar "
             "factor); its workspace is slot-major, so a block of consecutive rows (most of a "
             "3D path's entries) loads each of its slots as one vector, other blocks being "
             "gathered and scattered. A "
             "batch's beams go to the factor in one call (`Factor.downdate_many`), one after "
             "another, or in one pass over the union of their paths (`Factor.batch_groups`: "
             "at each column of the union, each beam whose path holds it takes its steps on the "
             "whole column in turn, bitwise the beams one after another).",
             "", PROTOCOL_EVENTS, ""] + event_table(data["events"]) + [
             "", PROTOCOL_PEAK, "", f"{data['repeats']} repeats; medians (range):", ""] + \
        peak_table(data["peaks"])
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="3D 10^3, few events (smoke run)")
    ap.add_argument("--events", type=int, default=20, help="timed events of the per-event part")
    ap.add_argument("--repeats", type=int, default=2, help="runs of each time-to-peak variant")
    ap.add_argument("--doc", type=Path, help="markdown file (default docs/performance.md; "
                    "out/bench/performance_quick.md with --quick)")
    ap.add_argument("--report", type=Path, help="write the section again from a saved "
                    "out/bench/bench_onepass.json (no run)")
    args = ap.parse_args(argv)
    os.environ[SOLVER_THREADS_VAR] = "1"
    doc = args.doc or ROOT / ("out/bench/performance_quick.md" if args.quick else "docs/performance.md")
    if args.report:
        data = json.loads(args.report.read_text())
        replace_titled_section(doc, TITLE, report(data, data["command"]))
        return 0
    from tdem.backend import init_taichi
    init_taichi("cpu")
    t0, info = T(), machine(ROOT)
    n = 10 if args.quick else 20

    def log(msg):
        print(f"[{T() - t0:6.0f} s] {msg}", flush=True)

    log(machine_line(info) + " " + cpu_flags())
    pipe = pipeline(n)
    log(f"3D {n}^3: {pipe.lattice.particle_count} particles")
    events = per_event(pipe, 6 if args.quick else args.events, log)
    runs = peaks(pipe, 1 if args.quick else args.repeats, log)
    flags = " --quick" if args.quick else ""
    flags += f" --events {args.events}" if args.events != 20 and not args.quick else ""
    flags += f" --repeats {args.repeats}" if args.repeats != 2 and not args.quick else ""
    data = {"machine": info, "n": n, "particles": pipe.lattice.particle_count, "events": events,
            "peaks": runs, "repeats": 1 if args.quick else args.repeats, "wall": T() - t0,
            "date": time.strftime("%Y-%m-%d %H:%M"),
            "command": ".venv/bin/python tools/bench/bench_onepass.py" + flags}
    (ROOT / "out/bench").mkdir(parents=True, exist_ok=True)
    (ROOT / "out/bench/bench_onepass.json").write_text(json.dumps(data, indent=1, default=float))
    body = report(data, data["command"])
    doc.parent.mkdir(parents=True, exist_ok=True)
    replace_titled_section(doc, TITLE, body)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
