"""Validation of the facet-traction criterion against references nobody here wrote: Brazilian
splitting of a 3D mesh disk (MC2010: f_ct = 0.9 f_sp), plain 4-point bending in 2D (MC2010's
f_ctm,fl) and equibiaxial compression in 2D (Kupfer: 1.16 f_c), each under failure = "traction"
and under the paper's strain criterion, on seeds the identification did not use.

    python tools/validate/traction.py [--concrete c30|mivelaz|c50] [--seeds 4 5 6]
        [--write docs/validation.md]

Each concrete (CONCRETES) has its tables in scenes/concrete/ and its own section; its targets
(E, nu, f_t, f_c) are read from its traction tables' first lines, the calibrate commands. A
concrete without the strain criterion's tables gets the facet law's rows only.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

import tdem  # noqa: F401 - the package (Taichi is started below)
from tdem.assembly import make_dofmap
from tdem.backend import init_taichi
from tdem.geometry import Solid
from tdem.lattice import build_lattice
from tdem.material import envelope_fell
from tdem.model import build_model
from tdem.prediction import Predictor
from tdem.scene import LatticeSpec, load_concrete

DROP = 0.3           # a run stops once the post-peak envelope falls below this fraction of its peak
SPLIT = 0.9          # a disk is split once broken facets cross this share of its ligament's cells


def events_curve(model, dofmap, force_of, max_events: int, drop: float = DROP, split=None) -> dict:
    """Run the event loop until the envelope falls below ``drop`` x the peak, the loaded part is
    cut off, or ``max_events``; ``force_of(event)`` gives the recorded force. ``split``: a
    function of the beam states, true once the specimen is split (the run stops there too).
    Returns the forces, the events, the stop and the seconds."""
    pred = Predictor(model, dofmap)
    forces, peak, reason = [], 0.0, "max_events"
    t0 = time.perf_counter()
    while pred.state.events < max_events:
        try:
            ev = pred.step()
        except StopIteration:
            reason = "no_breakable_beam"
            break
        forces.append(force_of(ev))
        peak = max(peak, forces[-1])
        if split is not None and ev.beams.size and split(pred.state.beam_state):
            reason = "split"
            break
        if ev.disconnected:
            reason = "disconnected"
            break
        if envelope_fell(forces[-25:], peak, drop):
            reason = "force_drop"
            break
    return {"forces": np.array(forces), "events": len(forces), "stop": reason,
            "seconds": time.perf_counter() - t0}


# ------------------------------------------------------------------ Brazilian splitting (3D mesh disk)
def disk_lattice(diameter: float, length: float, cells: int, seed: int, sections: int = 64):
    """(solid, lattice) of a cylinder of axis z, ``cells`` grid cells across its diameter."""
    import trimesh
    mesh = trimesh.creation.cylinder(radius=diameter / 2, height=length, sections=sections)
    mesh.apply_translation([diameter / 2, diameter / 2, length / 2])
    lo, hi = mesh.bounds[0].astype(float), mesh.bounds[1].astype(float)
    h = diameter / cells
    nz = max(1, int(round(length / h)))
    solid = Solid(3, lo, hi, mesh)
    return solid, build_lattice(LatticeSpec((cells, cells, nz), 1.0), solid, seed=seed, file="disk")


def brazilian(concrete, seed: int, diameter: float = 0.15, length: float = 0.03, cells: int = 20,
              strip: float = 0.1, max_events: int = 3000) -> dict:
    """Splitting of a disk between two rigid frictionless strips of width strip x D along y: the
    particles within one cell of the top and bottom generatrices and |x - D/2| <= b/2, u_y held
    at the bottom and imposed at the top. The run stops at the split (``split`` below), a 70 %
    fall of the envelope or max_events. f_sp = 2 P / (pi D L), P the
    largest force before the stop."""
    solid, lat = disk_lattice(diameter, length, cells, seed)
    model = build_model(lat, concrete)
    h = diameter / cells
    x, y = lat.points[:, 0] - diameter / 2, lat.points[:, 1]
    band = np.abs(x) <= strip * diameter / 2 + 1e-12
    top = np.flatnonzero(band & (y >= diameter - h))
    bottom = np.flatnonzero(band & (y <= h))
    # frictionless strips: u_y only; two bottom particles at different z hold the rigid motions
    # the strips leave free (x and z translations, the rotation about y)
    pin = bottom[np.argsort(np.abs(lat.points[bottom, 2] - length / 2) + np.abs(x[bottom]))]
    other = pin[np.argmax(np.abs(lat.points[pin, 2] - lat.points[pin[0], 2]))]
    cons = [(bottom, 1, 0.0, "bottom"), (top, 1, -1e-4 * diameter, "top"),
            (pin[:1], 0, 0.0, "pin"), (pin[:1], 2, 0.0, "pin"), (np.array([other]), 0, 0.0, "pin")]
    dofmap = make_dofmap(6, lat.particle_count, cons)
    scale = 1e-4 * diameter
    # split: the ligament, cells of one grid cell in (y, z) over the band |y - D/2| < D/2 - 2 h
    # (away from the strips' zones), crossed by broken facets facing x (|n_x| > 0.5) whose
    # centroids lie within D/6 of the loading plane, over SPLIT of its cells
    cy, cz = lat.beam_centroid[:, 1], lat.beam_centroid[:, 2]
    facing = (np.abs(lat.beam_normal[:, 0]) > 0.5) & (np.abs(lat.beam_centroid[:, 0] - diameter / 2) < diameter / 6)
    inband = facing & (np.abs(cy - diameter / 2) < diameter / 2 - 2 * h)
    nz = max(1, int(round(length / h)))
    cell = np.floor((cy - 2 * h) / h).astype(np.int64) * nz + np.clip(np.floor(cz / (length / nz)), 0, nz - 1).astype(np.int64)
    cells = np.unique(cell[inband])

    def split(state) -> bool:
        hit = np.unique(cell[inband & (state != 0)])
        return len(hit) >= SPLIT * len(cells)

    out = events_curve(model, dofmap, lambda ev: ev.force, max_events, split=split)
    p = out["forces"].max() if out["events"] else 0.0
    return out | {"f_sp": 2.0 * p / (np.pi * diameter * length), "particles": lat.particle_count,
                  "beams": lat.beam_count, "strip_particles": (len(top), len(bottom)), "scale": scale}


def brazilian_2d(concrete, seed: int, diameter: float = 0.15, thickness: float = 0.1,
                 cells: int = 20, strip: float = 0.1, max_events: int = 3000,
                 sides: int = 72) -> dict:
    """The 2D splitting test: a disk outline (``[geometry] polygon``, a ``sides``-gon with its
    vertices on the circle), ``cells`` grid cells across, between the same rigid frictionless
    strips as the 3D disk (u_y of the particles within one cell of the top and bottom and
    |x - D/2| <= b/2); one bottom particle pinned along x. The split: broken facets facing x
    within D/6 of the loading plane over SPLIT of the ligament's grid rows (|y - D/2| < D/2 - 2
    h). f_sp = 2 P / (pi D t), P the largest force before the stop."""
    a = 2 * np.pi * np.arange(sides) / sides
    outline = np.column_stack([diameter / 2 * (1 + np.cos(a - np.pi / 2)),
                               diameter / 2 * (1 + np.sin(a - np.pi / 2))])
    solid = Solid(2, outline.min(axis=0), outline.max(axis=0), outline=outline)
    lat = build_lattice(LatticeSpec((cells, cells), 1.0), solid, seed=seed, thickness=thickness,
                        file="disk2d")
    model = build_model(lat, concrete)
    h = diameter / cells
    x, y = lat.points[:, 0] - diameter / 2, lat.points[:, 1]
    band = np.abs(x) <= strip * diameter / 2 + 1e-12
    top = np.flatnonzero(band & (y >= y.max() - h))
    bottom = np.flatnonzero(band & (y <= y.min() + h))
    pin = bottom[np.argsort(np.abs(x[bottom]))][:1]
    cons = [(bottom, 1, 0.0, "bottom"), (top, 1, -1e-4 * diameter, "top"), (pin, 0, 0.0, "pin")]
    dofmap = make_dofmap(3, lat.particle_count, cons)
    cy = lat.beam_centroid[:, 1]
    facing = (np.abs(lat.beam_normal[:, 0]) > 0.5) & (np.abs(lat.beam_centroid[:, 0] - diameter / 2) < diameter / 6)
    inband = facing & (np.abs(cy - diameter / 2) < diameter / 2 - 2 * h)
    row = np.floor((cy - 2 * h) / h).astype(np.int64)
    rows = np.unique(row[inband])

    def split(state) -> bool:
        return len(np.unique(row[inband & (state != 0)])) >= SPLIT * len(rows)

    out = events_curve(model, dofmap, lambda ev: ev.force, max_events, split=split)
    p = out["forces"].max() if out["events"] else 0.0
    return out | {"f_sp": 2.0 * p / (np.pi * diameter * thickness), "particles": lat.particle_count}


# ------------------------------------------------------------------ plain 4-point bending (2D)
def box_lattice(size, cells, seed: int, thickness: float):
    solid = Solid(len(size), np.zeros(len(size)), np.array(size, float))
    return solid, build_lattice(LatticeSpec(tuple(cells), 1.0), solid, seed=seed, thickness=thickness,
                                file="box")


def near(lat, x: float, y: float, half: float, layer: np.ndarray) -> np.ndarray:
    """The particles of ``layer`` within ``half`` of x (at least the nearest one)."""
    d = np.abs(lat.points[layer, 0] - x)
    got = layer[d <= half]
    return got if len(got) else layer[[int(np.argmin(d))]]


def bending(concrete, seed: int, depth: float, cell: float = 0.01, thickness: float = 0.1,
            max_events: int = 4000) -> dict:
    """A plain beam of depth h in 4-point bending: span 3 h, loads at its thirds, 0.1 h beyond
    the supports; supports and loads on the particles of the bottom and top layers within h / 20
    of their points (u_y; one support particle also u_x). MOR = 3 P / (t h), P the peak total
    load (the moment P h / 2 between the loads over W = t h^2 / 6)."""
    from tdem.homogenize import axis_layers
    length = 3.2 * depth
    cells = (int(round(length / cell)), int(round(depth / cell)))
    solid, lat = box_lattice((length, depth), cells, seed, thickness)
    model = build_model(lat, concrete)
    bottom, top = axis_layers(lat, 1)
    half = depth / 20
    s1, s2 = near(lat, 0.1 * depth, 0, half, bottom), near(lat, 3.1 * depth, 0, half, bottom)
    l1, l2 = near(lat, 1.1 * depth, depth, half, top), near(lat, 2.1 * depth, depth, half, top)
    delta = -1e-4 * depth
    cons = [(np.concatenate([s1, s2]), 1, 0.0, "support"), (s1[:1], 0, 0.0, "support"),
            (np.concatenate([l1, l2]), 1, delta, "load")]
    dofmap = make_dofmap(3, lat.particle_count, cons)
    out = events_curve(model, dofmap, lambda ev: ev.force, max_events, drop=0.7)
    p = out["forces"].max() if out["events"] else 0.0
    return out | {"MOR": 3.0 * p / (thickness * depth), "particles": lat.particle_count}


# ------------------------------------------------------------------ equibiaxial compression (2D)
def biaxial(concrete, seed: int, side: float = 0.1, cell: float = 0.01, thickness: float = 0.1,
            both: bool = True, max_events: int = 4000) -> dict:
    """A square of side a between frictionless platens: the x_min (and y_min) layers held
    normally, the x_max (and y_max) layers pushed in by the same displacement; ``both`` False
    is the uniaxial test of the same square. Peak stress = peak force / (platens a t)."""
    from tdem.homogenize import axis_layers
    n = int(round(side / cell))
    solid, lat = box_lattice((side, side), (n, n), seed, thickness)
    model = build_model(lat, concrete)
    delta = -1e-4 * side
    cons = []
    for axis in (0, 1) if both else (0,):
        lo, hi = axis_layers(lat, axis)
        cons += [(lo, axis, 0.0, "platen"), (hi, axis, delta, "platen")]
    if not both:
        centre = int(np.argmin(np.sum((lat.points - side / 2) ** 2, axis=1)))
        cons.append((np.array([centre]), 1, 0.0, "pin"))
    dofmap = make_dofmap(3, lat.particle_count, cons)
    out = events_curve(model, dofmap, lambda ev: ev.force, max_events, drop=0.8)
    p = out["forces"].max() if out["events"] else 0.0
    return out | {"peak_stress": p / ((2 if both else 1) * side * thickness), "particles": lat.particle_count}


# ------------------------------------------------------------------ uniaxial tests
PRISM = {2: ((40, 20), 0.01), 3: ((16, 8, 8), 0.033)}   # the strain tables' calibration prisms


def prism_test(concrete, dim: int, seed: int, mode: str) -> dict:
    """A uniaxial test of the calibration prism (frictionless platens along x), stopped as the
    calibration stops it (tdem.calibrate.STRENGTH_DROP)."""
    from tdem.calibrate import STRENGTH_DROP, prism_sample
    from tdem.material import run_strength
    cells, h = PRISM[dim]
    solid, lat = prism_sample(dim, cells, h, seed)
    r = run_strength(build_model(lat, concrete), solid, 0, mode, "frictionless", 20000,
                     STRENGTH_DROP[mode])
    return r | {"stop": r["stop_reason"]}


# ------------------------------------------------------------------ the validation rows
TABLES = {("strain", 2): "scenes/concrete/c30_2d.toml", ("strain", 3): "scenes/concrete/c30_3d.toml",
          ("traction", 2): "scenes/concrete/c30_2d_traction.toml",
          ("traction", 3): "scenes/concrete/c30_3d_traction.toml"}
F_T, F_C = 2.9e6, 38e6       # the tables' targets (their first lines: the calibrate commands)
DEPTHS = (0.1, 0.2, 0.4)
TITLE = "Facet-traction criterion: splitting, bending and biaxial compression"
# the concretes: name -> its label; tables scenes/concrete/{name}_{dim}d[_traction].toml
CONCRETES = {"c30": "C30", "mivelaz": "Mivelaz", "c50": "C50/60"}


def tables_of(name: str) -> dict:
    """The concrete's tables that exist, by (failure, dim): the traction tables always (an
    error if one is missing), the strain criterion's where shipped."""
    from pathlib import Path
    if name == "c30":
        return dict(TABLES)
    out = {}
    for failure, tail in (("strain", ""), ("traction", "_traction")):
        for dim in (2, 3):
            path = f"scenes/concrete/{name}_{dim}d{tail}.toml"
            if Path(path).is_file():
                out[failure, dim] = path
            elif failure == "traction":
                raise SystemExit(f"error: {path}: the {CONCRETES[name]} concrete has no facet-law table")
    return out


def targets_of(tables: dict) -> dict:
    """E, nu, f_t, f_c of the tables' calibrate commands (their first lines), the same in all."""
    import shlex
    from pathlib import Path
    got = {}
    for path in tables.values():
        words = shlex.split(Path(path).read_text().splitlines()[0].lstrip("# "))
        t = {k: float(words[words.index(flag) + 1])
             for k, flag in (("E", "--E"), ("nu", "--nu"), ("f_t", "--ft"), ("f_c", "--fc"))}
        if got and t != got:
            raise SystemExit(f"error: {path}: targets {t} differ from the other tables' {got}")
        got = t
    return got


def _stats(values) -> tuple[float, float]:
    v = np.asarray(values, float)
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else float("nan")


def _cost(runs: list[dict]) -> str:
    events = [r["events"] for r in runs]
    secs = sum(r["seconds"] for r in runs) / max(1, sum(events))
    return f"{np.mean(events):.0f} | {1e3 * secs:.1f}"


class SharedCache:
    """A JsonCache that several runs of this tool may fill at once: each new result is written
    into the file as it is then (read again just before), so no run drops another's."""

    def __init__(self, path):
        from pathlib import Path
        self.path = Path(path)

    def _read(self) -> dict:
        import json
        return json.loads(self.path.read_text()) if self.path.is_file() else {}

    def get(self, key: str, fn):
        import json
        from tdem import io
        data = self._read()
        if key not in data:
            value = fn()
            data = self._read()
            data[key] = value
            self.path.parent.mkdir(parents=True, exist_ok=True)
            io.atomic_write(self.path, json.dumps(data, indent=1, sort_keys=True).encode())
        return data[key]


def ring_table(rings: int, cache, dim: int = 2) -> object:
    """The C30 concrete fitted under the facet law with ``rings`` (tdem.traction_fit.identify,
    seeds 1 to 3 as the tables; 3D on a 12 x 6 x 6 prism of 10 mm cells), kept in
    ``cache``."""
    from tdem.scene import Concrete
    from tdem.traction_fit import identify
    key = f"fit/{dim}d/rings{rings}/cap"
    r = cache.get(key, lambda: {k: v for k, v in identify(
        dim, 33e9, 0.2, F_T, F_C, 0.01, n=None if dim == 2 else 6, rings=rings).items()
        if not isinstance(v, dict)})
    return Concrete(E_b=r["E_b"], alpha=r["alpha"], eps_cr=r["eps_cr"], theta_cr=r["theta_cr"],
                    nu_b=r["nu_b"], failure="traction", sigma_t=r["sigma_t"], cohesion=r["cohesion"],
                    mu=r["mu"], sigma_c=r["sigma_c"], rings=int(r["rings"]))


def measure(seeds, cache, cases=("disk", "bending", "biaxial"), tables=None) -> dict:
    """Every run of the validation, kept in ``cache`` (a JsonCache) by case, criterion and seed;
    ``tables``: the concrete's (tables_of), the C30 ones by default."""
    out = {}
    tables = TABLES if tables is None else tables
    if "rings" in cases:                 # the facet law with 1 and 2 rings of averaging
        for rings in (1, 2):
            c = ring_table(rings, cache)
            for seed in seeds:
                for h in DEPTHS:
                    out[f"traction, rings = {rings}", f"bending{h}", seed] = cache.get(
                        f"rings{rings}/cap/bending/{h}/{seed}", lambda: {k: (v if k == "stop" else float(v))
                        for k, v in bending(c, seed, h).items() if k in ("MOR", "events", "seconds", "stop")})
        c = ring_table(2, cache, 3)
        for seed in seeds:
            out["traction, rings = 2", "disk", seed] = cache.get(f"rings2/cap/disk/{seed}", lambda: {
                k: (v if k == "stop" else float(v)) for k, v in brazilian(c, seed).items()
                if k in ("f_sp", "events", "seconds", "stop", "particles")})
    for failure in ("strain", "traction"):
        if (failure, 2) not in tables:
            continue
        c2 = load_concrete(tables[failure, 2]) if {"bending", "biaxial", "disk2d"} & set(cases) else None
        c3 = load_concrete(tables[failure, 3]) if "disk" in cases else None
        c2u, c3u = ((load_concrete(tables[failure, 2]), load_concrete(tables[failure, 3]))
                    if "uniaxial" in cases else (None, None))
        from tdem.studies.report import table_tag
        t2, t3 = table_tag(tables[failure, 2]), table_tag(tables[failure, 3])
        for seed in seeds:
            def keep(r, *names):
                return {k: (float(r[k]) if k not in ("stop",) else r[k]) for k in names}
            if "disk" in cases:
                out[failure, "disk", seed] = cache.get(f"{failure}/{t3}/disk/{seed}", lambda: keep(
                    brazilian(c3, seed), "f_sp", "events", "seconds", "stop", "particles"))
            if "disk2d" in cases:
                out[failure, "disk2d", seed] = cache.get(f"{failure}/{t2}/disk2d/{seed}", lambda: keep(
                    brazilian_2d(c2, seed), "f_sp", "events", "seconds", "stop", "particles"))
            if "bending" in cases:
                for h in DEPTHS:
                    out[failure, f"bending{h}", seed] = cache.get(f"{failure}/{t2}/bending/{h}/{seed}", lambda: keep(
                        bending(c2, seed, h), "MOR", "events", "seconds", "stop", "particles"))
            if "uniaxial" in cases:
                for dim, table, tag in ((2, c2u, t2), (3, c3u, t3)):
                    for mode in ("tension", "compression"):
                        out[failure, f"prism{dim}-{mode}", seed] = cache.get(
                            f"{failure}/{tag}/prism{dim}/{mode}/{seed}",
                            lambda: keep(prism_test(table, dim, seed, mode), "peak_stress", "E", "nu",
                                         "strain_at_peak", "events", "seconds", "stop"))
            if "biaxial" in cases:
                for both in (False, True):
                    name = "biaxial" if both else "uniaxial"
                    out[failure, name, seed] = cache.get(f"{failure}/{t2}/{name}/{seed}", lambda: keep(
                        biaxial(c2, seed, both=both), "peak_stress", "events", "seconds", "stop", "particles"))
    return out


def cpu_name() -> str:
    """The processor's model name (/proc/cpuinfo), or the machine type."""
    import platform
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.machine()


def section(res: dict, seeds, command: str, concrete: str = "c30") -> str:
    """The section of the concrete ``concrete`` (CONCRETES) from the runs ``res`` (measure)."""
    from tdem.references import (KUPFER_EQUIBIAXIAL, ec2_peak_strain, mc2010_biaxial_ratio,
                                 mc2010_flexural_strength, splitting_strength)
    seeds = list(seeds)
    rows = ["| test | reference | criterion | tdem (mean, sd over seeds) | gap | events | ms/event |",
            "|---|---|---|---|---|---|---|"]

    def runs(failure, case):
        return [res[failure, case, s] for s in seeds if (failure, case, s) in res]
    tables = tables_of(concrete)
    targets = targets_of(tables)
    F_T, F_C = targets["f_t"], targets["f_c"]
    eps_c1 = ec2_peak_strain(F_C)
    for failure in ("strain", "traction"):
        for dim in (2, 3):
            t, c = runs(failure, f"prism{dim}-tension"), runs(failure, f"prism{dim}-compression")
            if not (t and c):
                continue
            cells, h = PRISM[dim]
            box = " x ".join(map(str, cells)) + f" cells of {1e3 * h:.0f} mm"
            for name, values, ref, tol, unit, scale in (
                    ("E", [x["E"] for x in t], targets["E"], "3 %", "GPa", 1e-9),
                    ("nu", [x["nu"] for x in t], targets["nu"], "3 %", "", 1.0),
                    ("f_t", [x["peak_stress"] for x in t], targets["f_t"], "5 %", "MPa", 1e-6),
                    ("f_c", [x["peak_stress"] for x in c], targets["f_c"], "10 %", "MPa", 1e-6),
                    ("strain at the compressive peak", [abs(x["strain_at_peak"]) for x in c], eps_c1,
                     "30 %", "per mille", 1e3)):
                m, sd = _stats(values)
                u = f" {unit}" if unit else ""
                rows.append(f"| uniaxial, {dim}D prism {box}: {name} | {'EC2 eps_c1 ' if name.startswith('strain') else 'target '}"
                            f"{ref * scale:.3g}{u}, within {tol} | {failure} | {m * scale:.3g} (sd {sd * scale:.2g}){u} "
                            f"| {100 * (m / ref - 1):+.1f} % | {_cost(t + c)} |")
    ref_sp = splitting_strength(F_T) / F_T
    for shape, case, failures in (("2D polygon disk", "disk2d", ("strain", "traction")),
                                  ("3D disk", "disk", ("strain", "traction", "traction, rings = 2"))):
        for failure in failures:
            r = runs(failure, case)
            if r:
                m, sd = _stats([x["f_sp"] / F_T for x in r])
                split = sum(x["stop"] == "split" for x in r)
                rows.append(f"| Brazilian splitting, {shape}, f_sp / f_t | EC2 1 / 0.9 = {ref_sp:.3f}; target [1.0, 1.25] "
                            f"| {failure} | {m:.3f} (sd {sd:.3f}); split in {split} of {len(r)} | "
                            f"{100 * (m / ref_sp - 1):+.0f} % | {_cost(r)} |")
    for failure in ("strain", "traction", "traction, rings = 1", "traction, rings = 2"):
        mors = {}
        for h in DEPTHS:
            r = runs(failure, f"bending{h}")
            if not r:
                continue
            ref = mc2010_flexural_strength(F_T, h) / F_T
            m, sd = _stats([x["MOR"] / F_T for x in r])
            mors[h] = m
            rows.append(f"| 4-point bending h = {1e3 * h:.0f} mm, MOR / f_t | MC2010 f_ctm,fl: {ref:.3f} | {failure} "
                        f"| {m:.3f} (sd {sd:.3f}) | {100 * (m / ref - 1):+.0f} % | {_cost(r)} |")
        if len(mors) == len(DEPTHS):
            got = mors[DEPTHS[0]] / mors[DEPTHS[-1]]
            ref = mc2010_flexural_strength(1.0, DEPTHS[0]) / mc2010_flexural_strength(1.0, DEPTHS[-1])
            rows.append(f"| MOR(100 mm) / MOR(400 mm) | MC2010: {ref:.3f} | {failure} | {got:.3f} | "
                        f"{100 * (got / ref - 1):+.0f} % | | |")
    for failure in ("strain", "traction"):
        b, u = runs(failure, "biaxial"), runs(failure, "uniaxial")
        if b and u:
            ratio = [x["peak_stress"] / y["peak_stress"] for x, y in zip(b, u)]
            m, sd = _stats(ratio)
            rows.append(f"| equibiaxial / uniaxial compression, 2D square | Kupfer {KUPFER_EQUIBIAXIAL:.2f} | {failure} "
                        f"| {m:.3f} (sd {sd:.3f}); uniaxial {np.mean([y['peak_stress'] for y in u]) / 1e6:.1f} MPa "
                        f"| {100 * (m / KUPFER_EQUIBIAXIAL - 1):+.0f} % | {_cost(b)} |")
    cost = {}
    for (failure, case, _), r in res.items():
        name = ("disk" if case == "disk" else "disk 2D" if case == "disk2d" else "bending" if case.startswith("bending") else
                "uniaxial" if case.startswith("prism") else "biaxial")
        cost[failure, name] = cost.get((failure, name), 0.0) + r["seconds"]
    spent = "; ".join(f"{c} {f}: {t:.0f} s" for (f, c), t in sorted(cost.items()))
    rows.append("")
    rows.append(f"Event-loop seconds of all the runs of each case (3 seeds): {spent}.")
    with_rings = any(f.startswith("traction, rings") for f, _, _ in res)
    rings_text = ("; rows \"rings = 1\" and \"rings = 2\": the law fitted again the same way with "
                  "that averaging (tdem.traction_fit.identify, seeds 1 to 3, the tables' prisms "
                  "and boxes)") if with_rings else ""
    files = {k: v.rsplit("/", 1)[-1] for k, v in tables.items()}
    strain = (f"`{files['strain', 2]}`, `{files['strain', 3]}` for\nthe strain criterion; "
              if ("strain", 2) in files else "no tables of the strain criterion: the facet law's rows only;\n")
    both = ", both criteria measured in the same run of the tool" if ("strain", 2) in files else ""
    head = f"""Regenerate: `{command}` (results kept in `docs/figures/traction_runs.json` under a digest of
each table: a table fitted again is run again). Concrete: the {CONCRETES[concrete]} tables of `scenes/concrete/`
fitted to f_t = {F_T / 1e6:.1f} MPa and f_c = {F_C / 1e6:.0f} MPa ({strain}`{files['traction', 2]}`, `{files['traction', 3]}` by `tdem calibrate ...
--failure traction`, their first lines the commands; that fit also sets the facet law's cap for
fib Model Code 2010's equibiaxial strength f_c2c = (1.2 - f_ck / 1000) f_c = {mc2010_biaxial_ratio(F_C):.3f} f_c,
measured on n x n (x n) boxes), on seeds 1 to 3; these runs use seeds {", ".join(map(str, seeds))},
which no fit used. Kupfer's 1.16 is the experiment at equal principal stresses, here on other
specimens (the 100 mm square below) and other seeds than the fit's boxes. Uniaxial: the strain
tables' calibration prisms (2D 40 x 20 cells of 10 mm, 3D 16 x 8 x 8 cells of 33 mm; each
traction table's first line names the specimens it was fitted on), frictionless platens, stopped
as the calibration stops them; EC2's eps_c1 = 0.7 f_cm^0.31 per mille (Table 3.1). Splitting: a
disk of D = 150 mm, L = 30 mm, 20 cells across (7.5 mm, the 3D tables' prisms scaled: stresses do
not depend on the cell size), rigid frictionless strips b / D = 0.1 (u_y imposed on the particles
within one cell of the generatrices); f_sp = 2 P / (pi D L) with P the largest force before the
split: broken facets facing x within D/6 of the loading plane cross 90 % of the ligament (its
cells of one grid cell in y and z, away from the strips' zones: |y - D/2| < D/2 - 2 cells); after
it the halves stand as struts on the strips, which hold them in tension too. A run that does not
split stops at a 70 % fall of the envelope or 3,000 events. The 2D disk: the same test on a
72-gon outline (`[geometry] polygon`, vertices on the circle), 20 cells across, 0.1 m thick,
its split read over the ligament's grid rows. Bending:
2D, 10 mm cells, 0.1 m thick, span 3 h, loads at the thirds, stopped at a 30 % fall of the
envelope. Biaxial: a 100 mm square, 10 mm cells, frictionless platens, against the uniaxial test of
the same square. "traction" is the law's default, the particles' own stresses
(`rings = 0`){rings_text}. Events and ms/event: means per run (CPU: {cpu_name()}, 2 cores shared
with other work: times are indicative{both}).
"""
    return head + "\n" + "\n".join(rows) + "\n"


def title_of(name: str) -> str:
    """The section's title: TITLE for C30, with the concrete's label for the others."""
    return TITLE if name == "c30" else f"{TITLE}, {CONCRETES[name]} concrete"


def main(argv=None) -> int:
    from pathlib import Path
    from tdem.studies.report import replace_titled_section
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--concrete", choices=tuple(CONCRETES), default="c30",
                    help="the concrete whose tables are run (default c30)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[4, 5, 6])
    ap.add_argument("--cases", nargs="+", default=["uniaxial", "disk", "disk2d", "bending", "biaxial"],
                    help='the tests; "rings" (C30 only) adds the law fitted again with 1 and 2 rings')
    ap.add_argument("--cache", default="docs/figures/traction_runs.json")
    ap.add_argument("--write", help="write the section into this markdown file")
    args = ap.parse_args(argv)
    if "rings" in args.cases and args.concrete != "c30":
        ap.error("--cases rings: the refits with rings are of the C30 concrete only")
    tables = tables_of(args.concrete)
    init_taichi("cpu")
    res = measure(args.seeds, SharedCache(Path(args.cache)), args.cases, tables)
    flag = "" if args.concrete == "c30" else f"--concrete {args.concrete} "
    text = section(res, args.seeds, f"python tools/validate/traction.py {flag}--write docs/validation.md",
                   args.concrete)
    print(text)
    if args.write:
        replace_titled_section(Path(args.write), title_of(args.concrete), text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
