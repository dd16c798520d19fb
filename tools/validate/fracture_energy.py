#!/usr/bin/env python
"""Fracture energy identified: `tdem calibrate --GF` against the target it was given, on seeds the
fit did not use.

    nice -n 10 .venv/bin/python tools/validate/fracture_energy.py [--dim 2] [--seeds 3]
        [--failure strain|traction] [--concrete c30|mivelaz|c50]

The C30/37 targets of scenes/concrete/c30_2d.toml (E 33 GPa, nu 0.2, f_t 2.9 MPa, f_c 38 MPa) at
the calibration cell size (tdem.material.CALIBRATED_CELL), with the fracture energy fib Model
Code 2010 gives for f_cm = 38 MPa (tdem.references.mc2010_fracture_energy) as --GF. The fit
(tdem.calibrate.calibrate_strength with gf, seeds 1..N on the default prism) is then tested on
the held-out seeds (tdem.material.HELD_OUT_SEEDS; with --seeds N above 3, N + 1 to N + 3): the
fracture-energy test the fit uses (tdem.fracture_test: the n x 4n box, its work of fracture up to
MC2010's w_c = 5 G_F / f_t), the strength prism in tension run to separation (the energy measure
the fit replaced, its tail shown beside) and in compression to 80 % of the peak; beside it the
brittle table fitted without --GF (scenes/concrete/c30_2d.toml) on the same seeds, for the cost
(events, s / event). Writes the section "Fracture energy identified" of docs/validation.md;
results cached in out/validate_fracture_energy/results.json, and each virtual test as tdem calibrate
caches it (tdem.testcache), so a killed run resumes.

With --failure traction the same for the facet-traction law (tdem.traction_fit.identify with
gf, `tdem calibrate ... --failure traction --GF`), against scenes/concrete/c30_2d_traction.toml
fitted without --GF: the held-out tests, with E, nu and the strain at the compressive peak
against EC2's eps_c1 besides, the tension prism stopped as the fit stops it (its run on to
separation follows the facet law's bridging tail, no G_F); the section "Fracture energy
identified: the facet-traction criterion".

With --dim 3 the same at 3D's calibration cell size and prisms, into the sections "Fracture
energy identified in 3D" (and "...in 3D: the facet-traction criterion"), with the fit's wall and
CPU seconds; the 2D section's diagnoses of the strain criterion (the 25-event envelope, the
energy's scatter on 8 seeds and 3 boxes) are left out there. A fit whose target is out of reach
(the exit-2 error `tdem calibrate` prints) is cached with its error; its section gives the
error, the fit's energy tests, and on the held-out seeds the brittle table beside the least
saw-tooth the fit could try.

With --concrete mivelaz or c50 the same for that concrete's targets and tables
(scenes/concrete/{name}_{dim}d[_traction].toml, the --GF table {name}_{dim}d_traction_gf.toml),
in sections of their own (the title followed by ", Mivelaz concrete" or ", C50/60 concrete") and
under cache keys of their own.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from tdem.backend import init_taichi
from tdem.errors import TdemError
from tdem.calibrate import (GF_DROP, GF_EVENTS_FACTOR, STRENGTH_CELLS, STRENGTH_DROP, STRENGTH_EVENTS,
                            calibrate_strength, prism_sample, test_key)
from tdem.fracture_test import fracture_cells, run_fracture, work_to_opening
from tdem.material import (CALIBRATED_CELL, HELD_OUT_SEEDS, envelope_fell, envelope_window,
                           run_strength)
from tdem.model import build_model
from tdem.references import ec2_peak_strain, mc2010_crack_opening, mc2010_fracture_energy
from tdem.scene import Concrete, load_concrete
from tdem.testcache import cached, caching, default_directory
from tdem.studies.report import JsonCache, machine, machine_line, replace_titled_section

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "validation.md"
TITLE = "Fracture energy identified"
TOOL = "nice -n 10 .venv/bin/python tools/validate/fracture_energy.py"
# the concretes: name -> (label, targets); the C30/37 ones are TARGET until main picks another
CONCRETES = {"c30": ("C30/37", dict(E=33e9, nu=0.2, ft=2.9e6, fc=38e6)),
             "mivelaz": ("Mivelaz", dict(E=32e9, nu=0.2, ft=2.6e6, fc=39e6)),
             "c50": ("C50/60", dict(E=37e9, nu=0.2, ft=4.1e6, fc=58e6))}
TARGET = dict(CONCRETES["c30"][1])
CONCRETE = {"name": "c30"}          # the concrete of this invocation (main sets it)


def concrete_name() -> str:
    return CONCRETE["name"]


def targets_text() -> str:
    """The targets as the sections give them: 'the C30/37 targets (E 33 GPa, ...)'."""
    label = CONCRETES[concrete_name()][0]
    return (f"the {label} targets (E {TARGET['E'] / 1e9:g} GPa, nu {TARGET['nu']:g}, f_t "
            f"{TARGET['ft'] / 1e6:g} MPa, f_c {TARGET['fc'] / 1e6:g} MPa)")


def table_path(dim: int, tail: str = "") -> str:
    """scenes/concrete/{name}_{dim}d{tail}.toml of this invocation's concrete, from the root."""
    return f"{concrete_name()}_{dim}d{tail}.toml"


def key(text: str) -> str:
    """A cache key: C30's as it always was, another concrete's behind its name."""
    return text if concrete_name() == "c30" else f"{concrete_name()}-{text}"


def concrete_arg() -> str:
    """The --concrete option of this invocation as its Regenerate line gives it."""
    return "" if concrete_name() == "c30" else f" --concrete {concrete_name()}"


def doc_title(title: str) -> str:
    return title if concrete_name() == "c30" else f"{title}, {CONCRETES[concrete_name()][0]} concrete"


KEYS = ("E_b", "alpha", "eps_cr", "theta_cr", "nu_b", "G_F")
FACET_KEYS = KEYS + ("failure", "sigma_t", "cohesion", "mu", "sigma_c", "rings")
TITLE_FACET = TITLE + ": the facet-traction criterion"


def section_title(dim: int, facet: bool = False) -> str:
    """The section of docs/validation.md a run in ``dim`` writes: 2D's TITLE (TITLE_FACET), 3D's
    with "in 3D" after TITLE, so that one dimension's section never replaces the other's."""
    head = TITLE if dim == 2 else f"{TITLE} in {dim}D"
    return head + (TITLE_FACET[len(TITLE):] if facet else "")


def timed(run) -> dict:
    """``run(progress)``'s result with its wall and CPU seconds (time.process_time: every thread
    of the process) and its progress lines (printed as they come); a fit that ends in an exit-2
    error (tdem.errors.TdemError: a target out of reach) gives ``error``, the line the command
    prints, in place of the result. The virtual tests are cached as `tdem calibrate` caches them
    (tdem.testcache), so a killed fit resumes; the seconds then add what the tests read from the
    cache had cost when they ran (``cached_tests`` says how many)."""
    t, cpu, lines = time.perf_counter(), time.process_time(), []

    def progress(text: str) -> None:
        lines.append(text)
        print(text, flush=True)
    with caching(default_directory()) as reads:
        try:
            r = run(progress)
        except TdemError as exc:
            r = {"error": f"error: {exc}"}
    return r | {"seconds": time.perf_counter() - t + reads.seconds,
                "cpu_seconds": time.process_time() - cpu + reads.cpu_seconds,
                "cached_tests": reads.tests, "progress": lines}


def fit(dim: int, seeds: int, gf: float) -> dict:
    return timed(lambda progress: calibrate_strength(
        dim, TARGET["E"], TARGET["nu"], TARGET["ft"], TARGET["fc"], CALIBRATED_CELL[dim], None,
        seeds, progress, gf))


def held_seeds(count: int) -> tuple[int, ...]:
    """The three seeds a fit on seeds 1..count did not use."""
    return tuple(range(count + 1, count + 4)) if count > 3 else HELD_OUT_SEEDS


def peak_before_window_stop(force: np.ndarray, drop: float, window: int) -> float:
    """The peak force a strength test would have stopped with had its envelope been the largest
    force of the last ``window`` events (tdem.material.envelope_fell): read from the rows of a
    run that went on."""
    peak = 0.0
    for k, f in enumerate(force):
        peak = max(peak, f)
        if envelope_fell(force[max(k + 1 - window, 0):k + 1], peak, drop, window):
            break
    return float(peak)


def diagnosis(dim: int, table: dict, seeds, gf: float) -> dict:
    """The work of fracture of one table's tension tests on three boxes (the strength prism
    2n x n, n x 2n, n x 4n), run to separation (the envelope under GF_DROP, or disconnected),
    read to separation and to w_c: (mean, sd) over the seeds of each."""
    c = Concrete(**{k: table.get(k) for k in KEYS})
    n = STRENGTH_CELLS[dim]
    events = STRENGTH_EVENTS[dim] * GF_EVENTS_FACTOR
    out = {}
    for cells in ((2 * n, n), (n, 2 * n), (n, 4 * n)):
        sep, cut = [], []
        for seed in seeds:
            solid, lat = prism_sample(dim, cells, CALIBRATED_CELL[dim], seed)
            r = run_strength(build_model(lat, c), solid, 0, "tension", "frictionless", events, GF_DROP)
            area = float(np.prod(solid.size[1:])) * lat.thickness
            sep.append(r["fracture_energy"])
            cut.append(work_to_opening(r["rows"][:, 2], r["rows"][:, 3],
                                       mc2010_crack_opening(gf, TARGET["ft"]),
                                       r["stop_reason"] == "disconnected") / area)
        out[" x ".join(map(str, cells))] = {"separation": sep, "w_c": cut}
    return out


def windows(dim: int, table: dict, seeds) -> dict:
    """f_c (Pa) of one table's compression tests per seed, stopped at 80 % of the envelope of
    tdem.material.envelope_window and (read from the same runs) of the last 25 events."""
    c = Concrete(**{k: table.get(k) for k in KEYS})
    n = STRENGTH_CELLS[dim]
    out = {"window": [], "25": [], "teeth": 0}
    for seed in seeds:
        solid, lat = prism_sample(dim, (2 * n,) + (n,) * (dim - 1), CALIBRATED_CELL[dim], seed)
        m = build_model(lat, c)
        k = run_strength(m, solid, 0, "compression", "frictionless",
                         STRENGTH_EVENTS[dim] * GF_EVENTS_FACTOR, STRENGTH_DROP["compression"])
        area = float(np.prod(solid.size[1:])) * lat.thickness
        out["window"].append(k["peak_stress"])
        out["25"].append(peak_before_window_stop(k["rows"][:, 3], STRENGTH_DROP["compression"],
                                                 envelope_window(m) // (m.teeth + 1)) / area)
        out["teeth"] = m.teeth
    return out


def held_out(dim: int, table: dict, seeds=HELD_OUT_SEEDS, gf: float = 0.0, keys=KEYS,
             tension_drop: float = GF_DROP) -> dict:
    c = Concrete(**{k: table.get(k) for k in keys})
    n = STRENGTH_CELLS[dim]
    events = STRENGTH_EVENTS[dim] * GF_EVENTS_FACTOR
    opening = mc2010_crack_opening(gf, TARGET["ft"])
    rows = []
    for seed in seeds:
        solid_c, lat_c = prism_sample(dim, (2 * n,) + (n,) * (dim - 1), CALIBRATED_CELL[dim], seed)
        m = build_model(lat_c, c)
        # each run kept as calibrate keeps its tests (tdem.testcache): a killed run resumes
        t = cached("strength", test_key(solid_c, lat_c, c, mode="tension", events=events,
                                        drop=tension_drop),
                   lambda: run_strength(m, solid_c, 0, "tension", "frictionless", events, tension_drop))
        drop = STRENGTH_DROP["compression"]
        k = cached("strength", test_key(solid_c, lat_c, c, mode="compression", events=events, drop=drop),
                   lambda: run_strength(m, solid_c, 0, "compression", "frictionless", events, drop))
        solid, lat = prism_sample(dim, fracture_cells(dim, n), CALIBRATED_CELL[dim], seed)
        w = cached("fracture", test_key(solid, lat, c, opening=opening, events=events),
                   lambda: run_fracture(build_model(lat, c), solid, opening, events))
        runs = (w, t, k)
        window = envelope_window(m) // (m.teeth + 1)
        f_c25 = peak_before_window_stop(k["rows"][:, 3], STRENGTH_DROP["compression"], window)
        rows.append({"f_t": t["peak_stress"], "f_c": k["peak_stress"], "W": w["work_of_fracture"],
                     "f_c25": f_c25 / float(np.prod(solid_c.size[1:]) * lat_c.thickness),
                     "W_prism": t["fracture_energy"], "events_w": w["events"],
                     "E": t["E"], "nu": t["nu"], "eps_peak": abs(k["strain_at_peak"]),
                     "events_t": t["events"], "events_c": k["events"],
                     "s_event": sum(x["seconds"] for x in runs) / max(sum(x["events"] for x in runs), 1),
                     "s_event_w": w["seconds"] / max(w["events"], 1)})
    return {key: [float(np.mean([r[key] for r in rows])), float(np.std([r[key] for r in rows], ddof=1))]
            for key in rows[0]} | {"W_seeds": [r["W"] for r in rows],
                                   "W_prism_seeds": [r["W_prism"] for r in rows]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dim", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--failure", choices=("strain", "traction"), default="strain")
    ap.add_argument("--concrete", choices=tuple(CONCRETES), default="c30")
    args = ap.parse_args()
    CONCRETE["name"] = args.concrete
    TARGET.update(CONCRETES[args.concrete][1])
    init_taichi("cpu")
    with caching(default_directory()):
        return sections(args)


def sections(args) -> None:
    dim = args.dim
    gf = mc2010_fracture_energy(TARGET["fc"])
    cache = JsonCache(ROOT / "out" / "validate_fracture_energy" / "results.json")
    if args.failure == "traction":
        return facet_section(dim, args.seeds, gf, cache)
    fitted = cache.get(key(f"fit-{dim}-{args.seeds}"), lambda: fit(dim, args.seeds, gf))
    brittle = load_concrete(ROOT / "scenes" / "concrete" / table_path(dim))
    if "error" in fitted:
        return unreached_section(dim, args.seeds, gf, gf, cache, fitted, table_path(dim),
                                 brittle, facet=False)
    fits = sorted(int(k.rsplit("-", 1)[1]) for k in cache.data if k.startswith(key(f"fit-{dim}-")))
    n = STRENGTH_CELLS[dim]
    table = ["| table | fit seeds | held-out seeds | work of fracture to w_c (J/m^2) | / target | "
             "per seed | prism to separation (J/m^2) | per seed | f_t (MPa) | f_c (MPa) | "
             "f_c, 25-event envelope (MPa) | events fracture + tension + compression | s / event |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    notes = []
    for count in fits:
        fitted = cache.data[key(f"fit-{dim}-{count}")]
        held = held_seeds(count)
        rows = {"--GF": cache.get(key(f"held-{dim}-{count}"), lambda: held_out(dim, fitted, held, gf)),
                "brittle": cache.get(key(f"held-brittle-{dim}-{held[0]}"), lambda: held_out(
                    dim, {k: getattr(brittle, k) for k in KEYS}, held, gf))}
        for name, h in rows.items():
            table.append(f"| {name} | {'1-%d' % count if name == '--GF' else '-'} | "
                         f"{', '.join(map(str, held))} | {h['W'][0]:.1f} +- {h['W'][1]:.1f} | "
                         f"{h['W'][0] / gf:.2f} | {', '.join(f'{w:.0f}' for w in h['W_seeds'])} | "
                         f"{h['W_prism'][0]:.1f} +- {h['W_prism'][1]:.1f} | "
                         f"{', '.join(f'{w:.0f}' for w in h['W_prism_seeds'])} | "
                         f"{h['f_t'][0] / 1e6:.2f} +- {h['f_t'][1] / 1e6:.2f} | {h['f_c'][0] / 1e6:.2f} +- "
                         f"{h['f_c'][1] / 1e6:.2f} | {h['f_c25'][0] / 1e6:.2f} +- {h['f_c25'][1] / 1e6:.2f} | "
                         f"{h['events_w'][0]:.0f} + {h['events_t'][0]:.0f} + "
                         f"{h['events_c'][0]:.0f} | {h['s_event'][0] * 1e3:.2f} ms |")
        notes.append(f"Fit on seeds 1-{count} ({spent(fitted, dim, count)}): G_F = {fitted['G_F']:.4g} "
                     f"J/m^2 per facet, eps_cr = {fitted['eps_cr']:.4g}, theta_cr = "
                     f"{fitted['theta_cr']:.4g}; on its own seeds its work of fracture was "
                     f"{fitted['fracture_energy']['mean']:.1f} +- {fitted['fracture_energy']['sd']:.1f} "
                     f"J/m^2 with f_c {fitted['f_c']['mean'] / 1e6:.1f} +- "
                     f"{fitted['f_c']['sd'] / 1e6:.1f} MPa. "
                     + (" ".join(fitted.get("warnings", [])) or "It met f_c / f_t with the saw-tooth."))
    first = min(fits)
    if dim != 2:        # the 2D section's diagnoses (8 seeds x 3 boxes to separation) are hours in 3D
        body = "\n".join([
            f"Regenerate: `{TOOL}{concrete_arg()} --dim {dim} --seeds N` for N = {', '.join(map(str, fits))}. The "
            f"{CONCRETES[concrete_name()][0]} targets and MC2010's G_F = {gf:.1f} J/m^2 as in 2D (section \"{TITLE}\"), "
            f"{dim}D, {CALIBRATED_CELL[dim] * 1e3:g} mm cells, the {2 * n} x {n} x {n} strength prism "
            f"and the {' x '.join(map(str, fracture_cells(dim, n)))}-cell fracture-energy test. "
            + machine_line(machine()), "", *table, "", *notes])
        replace_titled_section(DOC, doc_title(section_title(dim)), body)
        return print("\n".join(table))
    seeds = tuple(range(first + 1, first + 9))
    fitted = cache.data[key(f"fit-{dim}-{first}")]
    ratio = brittle.theta_cr / brittle.eps_cr
    at_brittle = {**fitted, "theta_cr": fitted["eps_cr"] * ratio}
    variants = {"the fit's": fitted, f"theta_cr / eps_cr {ratio:.1f} (the brittle table's)": at_brittle}
    why = ["| table | box (cells along the load x across) | to separation: mean +- sd (J/m^2) | cv | "
           "per seed | to w_c: mean +- sd (J/m^2) | cv |", "|---|---|---|---|---|---|---|"]
    for name, t in variants.items():
        diag = cache.get(key(f"diagnosis-{dim}-{first}-{name.split()[0]}"), lambda: diagnosis(dim, t, seeds, gf))
        for box, v in diag.items():
            a, b = np.array(v["separation"]), np.array(v["w_c"])
            why.append(f"| {name} | {box} | {a.mean():.1f} +- {a.std(ddof=1):.1f} | "
                       f"{a.std(ddof=1) / a.mean():.2f} | {', '.join(f'{x:.0f}' for x in a)} | "
                       f"{b.mean():.1f} +- {b.std(ddof=1):.1f} | {b.std(ddof=1) / b.mean():.2f} |")
    held = held_seeds(first)
    win = cache.get(key(f"windows-{dim}-{first}"), lambda: windows(dim, at_brittle, held))
    fc_new, fc_25 = np.array(win["window"]) / 1e6, np.array(win["25"]) / 1e6
    cells = " x ".join(map(str, fracture_cells(dim, n)))
    body = "\n".join([
        f"Regenerate: `{TOOL}{concrete_arg()} --dim {dim} --seeds N` for N = {', '.join(map(str, fits))} (each "
        f"adds its fit to the cached others). {targets_text()[0].upper()}{targets_text()[1:]} and MC2010's "
        f"G_F = 73 f_cm^0.18 = {gf:.1f} J/m^2 for f_cm = {TARGET['fc'] / 1e6:g} MPa, {dim}D, {CALIBRATED_CELL[dim] * 1e3:g} mm cells; f_t and f_c on the "
        f"{2 * n} x {n}{' x %d' % n if dim == 3 else ''} strength prism, the energy on the "
        f"fracture-energy test ({cells} cells, short along the load; its work of fracture per "
        "ligament area up to the event whose crack opening passes MC2010's w_c = 5 G_F / f_t = "
        f"{mc2010_crack_opening(gf, TARGET['ft']) * 1e3:.3f} mm, the elastic energy still stored "
        "there left out; docs/model.md, section 7). Each fit tested on three seeds it did not use "
        f"(mean +- sd); `brittle` is scenes/concrete/{table_path(dim)} (no --GF) on the same seeds. "
        "\"prism to separation\": the strength prism's tension run until the envelope falls under "
        "2 % of the peak or the prism separates, the energy the fit read before: its tail (a few "
        "beams bridging the open crack in bending or shear, a few per cent of the peak over millimetres) "
        "scatters it. s / event: the event loop's wall time over the events of the three tests. "
        + machine_line(machine()),
        "", *table, "", *notes, "",
        "f_c, 25-event envelope: the peak the compression test had stopped at had its envelope "
        "been the last 25 events whatever the saw-tooth (read from the same runs): the window "
        "of 25 x (teeth + 1) events of tdem.material.envelope_window lets a saw-tooth test "
        f"reach its peak. With the fit on seeds 1-{first} at the brittle table's theta_cr / "
        f"eps_cr ({ratio:.1f}, where a fit that cannot reach f_c / f_t stays; {win['teeth']} "
        f"teeth), seeds {', '.join(map(str, held))}: f_c {fc_new.mean():.1f} +- "
        f"{fc_new.std(ddof=1):.1f} MPa with the window, {fc_25.mean():.1f} +- "
        f"{fc_25.std(ddof=1):.1f} MPa with 25 events (per seed "
        f"{', '.join(f'{a:.1f} / {b:.1f}' for a, b in zip(fc_new, fc_25))}).", "",
        f"Why the energy scattered: the tension tests of the fit on seeds 1-{first}, and of the "
        "same table at the brittle table's theta_cr / eps_cr, on seeds "
        f"{seeds[0]}-{seeds[-1]}, on three boxes, each run until its envelope falls under 2 % of "
        "the peak or it separates, read to separation and to w_c (the crack opening, the "
        "displacement less the elastic elongation at the event's force; cv: sd over mean).",
        "", *why])
    replace_titled_section(DOC, doc_title(section_title(dim)), body)
    print("\n".join(table))


def fit_facet(dim: int, seeds: int, gf: float) -> dict:
    from tdem.traction_fit import identify
    return timed(lambda progress: identify(
        dim, TARGET["E"], TARGET["nu"], TARGET["ft"], TARGET["fc"], CALIBRATED_CELL[dim], None,
        seeds, progress, gf=gf))


def least_saw_tooth(dim: int, table: dict, seeds, gf: float, keys=FACET_KEYS) -> dict:
    """The fracture-energy test of ``table`` with the least saw-tooth a --GF fit tries (its
    first energy test: G_F 1.001 x the largest energy a brittle beam of the seeds' strength
    prisms and fracture boxes dissipates, E_b eps_cr^2 l / 2), per seed: the work of fracture to
    MC2010's w_c (J/m^2), events and the event loop's seconds per event."""
    n = STRENGTH_CELLS[dim]
    boxes = {seed: [prism_sample(dim, cells, CALIBRATED_CELL[dim], seed)
                    for cells in ((2 * n,) + (n,) * (dim - 1), fracture_cells(dim, n))] for seed in seeds}
    least = 1.001 * max(float(table["E_b"] * table["eps_cr"] ** 2 * lat.beam_length.max() / 2)
                        for pair in boxes.values() for _, lat in pair)
    c = Concrete(**({k: table.get(k) for k in keys} | {"G_F": least}))
    out = {"G_F": least, "W": [], "events": [], "s_event": []}
    for seed in seeds:
        solid, lat = boxes[seed][1]
        w = run_fracture(build_model(lat, c), solid, mc2010_crack_opening(gf, TARGET["ft"]),
                         STRENGTH_EVENTS[dim] * GF_EVENTS_FACTOR)
        out["W"].append(w["work_of_fracture"])
        out["events"].append(w["events"])
        out["s_event"].append(w["seconds"] / max(w["events"], 1))
        print(f"least saw-tooth, seed {seed}: G_F {least:.4g} J/m^2: work of fracture "
              f"{w['work_of_fracture']:.4g} J/m^2, {w['events']} events", flush=True)
    return out


def fit_time(fitted: dict, seeds: int) -> str:
    """The fit's wall and CPU seconds, and per seed of the fit."""
    return (f"{fitted['seconds']:.0f} s wall, {fitted['cpu_seconds']:.0f} s CPU: "
            f"{fitted['seconds'] / seeds:.0f} s wall, {fitted['cpu_seconds'] / seeds:.0f} s CPU a seed")


def spent(fitted: dict, dim: int, seeds: int) -> str:
    """A fit's time as its section gives it: the wall seconds in 2D (as those sections were
    written), wall and CPU in all and per seed in 3D."""
    return f"{fitted['seconds']:.0f} s" if dim == 2 else fit_time(fitted, seeds)


def facet_row(name: str, fit_seeds: str, held, h: dict, gf: float, eps_c1: float) -> str:
    """One row of the facet law's table: mean +- sd over the held-out seeds."""
    def ms(key, scale=1.0, f=".2f"):
        return f"{h[key][0] * scale:{f}} +- {h[key][1] * scale:{f}}"
    return (f"| {name} | {fit_seeds} | {', '.join(map(str, held))} | {ms('W', f='.1f')} | "
            f"{h['W'][0] / gf:.2f} | {', '.join(f'{w:.0f}' for w in h['W_seeds'])} | "
            f"{ms('f_t', 1e-6)} | {ms('f_c', 1e-6)} | {ms('E', 1e-9, '.1f')} | {ms('nu', f='.3f')} | "
            f"{ms('eps_peak', 1e3)} | {100 * (h['eps_peak'][0] / eps_c1 - 1):+.0f} % | "
            f"{h['events_w'][0]:.0f} + {h['events_t'][0]:.0f} + {h['events_c'][0]:.0f} | "
            f"{h['s_event'][0] * 1e3:.2f} ms |")


def facet_section(dim: int, seeds: int, mc2010: float, cache: JsonCache) -> None:
    """The facet law's fit with --GF against its brittle table on held-out seeds: the section
    TITLE_FACET of docs/validation.md. The target is MC2010's G_F as a command line gives it
    (4 digits), so that the fit is the one `tdem calibrate` writes: GF_TABLE, where it exists,
    is compared key by key."""
    gf = float(f"{mc2010:.4g}")
    fitted = cache.get(key(f"traction-fit-{dim}-{seeds}"), lambda: fit_facet(dim, seeds, gf))
    name = table_path(dim, "_traction")
    brittle = load_concrete(ROOT / "scenes" / "concrete" / name)
    if "error" in fitted:
        return unreached_section(dim, seeds, mc2010, gf, cache, fitted, name, brittle)
    shipped = ROOT / "scenes" / "concrete" / table_path(dim, "_traction_gf")
    same = shipped.is_file() and all(getattr(load_concrete(shipped), k) == fitted[k] for k in FACET_KEYS)
    held = held_seeds(seeds)
    drop = STRENGTH_DROP["tension"]
    rows = {"--GF": cache.get(key(f"traction-held-{dim}-{seeds}"), lambda: held_out(
                dim, fitted, held, gf, FACET_KEYS, drop)),
            "brittle": cache.get(key(f"traction-held-brittle-{dim}-{held[0]}"), lambda: held_out(
                dim, {k: getattr(brittle, k) for k in FACET_KEYS}, held, gf, FACET_KEYS, drop))}
    eps_c1 = ec2_peak_strain(TARGET["fc"])
    table = ["| table | fit seeds | held-out seeds | work of fracture to w_c (J/m^2) | / target | "
             "per seed | f_t (MPa) | f_c (MPa) | E (GPa) | nu | strain at the compressive peak "
             "(per mille) | against EC2 eps_c1 | events fracture + tension + compression | "
             "s / event |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    table += [facet_row(k, f"1-{seeds}" if k == "--GF" else "1-3 (its own fit)", held, h, gf, eps_c1)
              for k, h in rows.items()]
    n, bi = STRENGTH_CELLS[dim], fitted["biaxial"]
    ratio = rows["--GF"]["s_event"][0] / rows["brittle"]["s_event"][0]
    events = sum(rows["--GF"][k][0] for k in ("events_w", "events_t", "events_c")) / sum(
        rows["brittle"][k][0] for k in ("events_w", "events_t", "events_c"))
    body = "\n".join([
        f"Regenerate: `{TOOL}{concrete_arg()} --dim {dim} --seeds {seeds} --failure traction`. "
        + "The facet-traction law (`failure = \"traction\"`)"
        + f" fitted with MC2010's G_F = 73 f_cm^0.18 = {mc2010:.2f} J/m^2 as `--GF {gf:g}` ("
        + "tdem.traction_fit.identify, what `tdem calibrate ... --failure traction --GF` runs"
        + f") to {targets_text()}, {dim}D, "
        f"{CALIBRATED_CELL[dim] * 1e3:g} mm cells, on seeds 1-{seeds}; `brittle` is "
        f"scenes/concrete/{name} (no --GF). Both tested on seeds {', '.join(map(str, held))}, "
        f"which no fit used (mean +- sd): the fracture-energy test ({' x '.join(map(str, fracture_cells(dim, n)))} "
        f"cells, its work of fracture per ligament area up to MC2010's w_c = 5 G_F / f_t = "
        f"{mc2010_crack_opening(gf, TARGET['ft']) * 1e3:.3f} mm), and on the {2 * n} x {n}"
        f"{' x %d' % n if dim == 3 else ''} strength prism f_t, E and nu in tension (stopped at "
        f"{100 * drop:.0f} % of the peak, as the fit stops it), f_c and the strain at its peak in "
        f"compression (stopped at {100 * STRENGTH_DROP['compression']:.0f} %), against EC2's "
        f"eps_c1 = 0.7 f_cm^0.31 = {eps_c1 * 1e3:.2f} per mille (target within 30 %). s / event: "
        "the event loop's wall time over the events of the three tests. " + machine_line(machine()),
        "", *table, "",
        f"The fit ({spent(fitted, dim, seeds)}): G_F = {fitted['G_F']:.4g} J/m^2 per facet, sigma_t = "
        f"{fitted['sigma_t'] / 1e6:.4g} MPa, sigma_c / sigma_t = {fitted['sigma_c'] / fitted['sigma_t']:.4g}, "
        f"cap / f_s = {bi['cap_over_shear']:.4g} (fitted brittle); on its own seeds its work of fracture "
        f"was {fitted['fracture_energy']['mean']:.1f} +- {fitted['fracture_energy']['sd']:.1f} J/m^2, "
        f"f_c {fitted['f_c']['mean'] / 1e6:.1f} +- {fitted['f_c']['sd'] / 1e6:.1f} MPa, and the "
        f"boxes' f_c2c / f_c {bi['measured']:.3f} with the saw-tooth against {bi['measured_brittle']:.3f} "
        f"brittle (target {bi['target']:.3f}). "
        + (" ".join(fitted.get("warnings", [])) or "No warning."),
        f"Against the brittle table on the same seeds the saw-tooth takes {events:.1f} x the events "
        f"of the three tests at {ratio:.2f} x the seconds per event. "
        + (f"scenes/concrete/{shipped.name} (its first line the command) holds this fit's values."
           if same else f"scenes/concrete/{shipped.name} does not hold this fit's values.")])
    replace_titled_section(DOC, doc_title(section_title(dim, True)), body)
    print("\n".join(table))


def unreached_section(dim: int, seeds: int, mc2010: float, gf: float, cache: JsonCache,
                      fitted: dict, name: str, brittle: Concrete, facet: bool = True) -> None:
    """The section of a --GF fit that ended in an error (the target out of reach): the error
    and the fit's energy tests as the fit printed them, the brittle table on the held-out seeds
    and, beside it, the least saw-tooth the fit could try on the same seeds. ``facet``: the
    facet-traction law's fit (else the paper's criterion's)."""
    held = held_seeds(seeds)
    keys, pre = (FACET_KEYS, "traction-") if facet else (KEYS, "")
    table_b = {k: getattr(brittle, k) for k in keys}
    drop = STRENGTH_DROP["tension"] if facet else GF_DROP
    h = cache.get(key(f"{pre}held-brittle-{dim}-{held[0]}"), lambda: held_out(dim, table_b, held, gf, keys, drop))
    least = cache.get(key(f"{pre}least-{dim}-{held[0]}"), lambda: least_saw_tooth(dim, table_b, held, gf, keys))
    eps_c1 = ec2_peak_strain(TARGET["fc"])
    n = STRENGTH_CELLS[dim]
    w = np.array(least["W"])
    table = ["| table | fit seeds | held-out seeds | work of fracture to w_c (J/m^2) | / target | "
             "per seed | f_t (MPa) | f_c (MPa) | E (GPa) | nu | strain at the compressive peak "
             "(per mille) | against EC2 eps_c1 | events fracture + tension + compression | "
             "s / event |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
             facet_row("brittle", "1-3 (its own fit)", held, h, gf, eps_c1)]
    reach = ["| table | G_F per facet (J/m^2) | held-out seeds | work of fracture to w_c (J/m^2) | "
             "/ target | per seed | events of the fracture test | s / event |", "|---|---|---|---|---|---|---|---|",
             f"| brittle | none | {', '.join(map(str, held))} | {h['W'][0]:.1f} +- {h['W'][1]:.1f} | "
             f"{h['W'][0] / gf:.2f} | {', '.join(f'{x:.0f}' for x in h['W_seeds'])} | "
             f"{h['events_w'][0]:.0f} | {h['s_event_w'][0] * 1e3:.2f} ms |",
             f"| least saw-tooth | {least['G_F']:.4g} | {', '.join(map(str, held))} | "
             f"{w.mean():.1f} +- {w.std(ddof=1):.1f} | {w.mean() / gf:.2f} | "
             f"{', '.join(f'{x:.0f}' for x in w)} | {np.mean(least['events']):.0f} | "
             f"{np.mean(least['s_event']) * 1e3:.2f} ms |"]
    energy = [line for line in fitted["progress"] if line.startswith(("fracture test", "energy line"))]
    body = "\n".join([
        f"Regenerate: `{TOOL}{concrete_arg()} --dim {dim} --seeds {seeds}"
        + (" --failure traction`. The facet-traction law (`failure = \"traction\"`)" if facet else
           "`. The paper's criterion (`failure = \"strain\"`)")
        + f" fitted with MC2010's G_F = 73 f_cm^0.18 = {mc2010:.2f} J/m^2 as `--GF {gf:g}` ("
        + ("tdem.traction_fit.identify, what `tdem calibrate ... --failure traction --GF` runs" if facet
           else "tdem.calibrate.calibrate_strength, what `tdem calibrate ... --GF` runs")
        + f") to {targets_text()}, {dim}D, "
        f"{CALIBRATED_CELL[dim] * 1e3:g} mm cells, on seeds 1-{seeds}. The fit ends in the error "
        f"the command prints ({fit_time(fitted, seeds)}):", "",
        f"    {fitted['error']}", "",
        "its energy tests (at unit scale, the work of fracture of the fracture-energy test, "
        f"{' x '.join(map(str, fracture_cells(dim, n)))} cells, to MC2010's w_c = 5 G_F / f_t = "
        f"{mc2010_crack_opening(gf, TARGET['ft']) * 1e3:.3f} mm, mean of the fit's seeds): "
        + "; ".join(f"`{line}`" for line in energy) + ". No table with --GF exists at this cell "
        f"size; scenes/concrete/{name}, fitted without --GF, on seeds {', '.join(map(str, held))}, "
        "which no fit used (mean +- sd), with the least saw-tooth a fit can try on the same seeds "
        "(G_F at 1.001 x the largest energy a brittle beam of the seeds' prisms and boxes "
        "dissipates, E_b eps_cr^2 l / 2: a smaller G_F is an error) beside it. The strength "
        f"prism ({2 * n} x {n}{' x %d' % n if dim == 3 else ''} cells): f_t, E and nu in tension "
        f"(stopped at {100 * drop:.0f} % of the peak), f_c and the strain at its "
        f"peak in compression (stopped at {100 * STRENGTH_DROP['compression']:.0f} %), against "
        f"EC2's eps_c1 = 0.7 f_cm^0.31 = {eps_c1 * 1e3:.2f} per mille. s / event: the event loop's "
        "wall time over the events of the tests. " + machine_line(machine()),
        "", *table, "", *reach])
    replace_titled_section(DOC, doc_title(section_title(dim, facet)), body)
    print("\n".join(table + reach))


if __name__ == "__main__":
    main()
