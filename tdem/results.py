"""A finished run folder, read back: summary, curve, envelope, cracks, snapshots, lattice; two
folders of one scene compared.

Everything a report needs from ``tdem run`` OUT (docs/user-guide.md, "Output files") without re-running anything.
"""
from __future__ import annotations

import json
import math
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import io, outdir
from .cracks import CRACK_COLUMNS, crack_table, openings
from .errors import TdemError
from .metrics import crack_stats, curve_envelope, max_rel_diff
from .model import BeamState


def read_summary(out: str | Path) -> dict:
    """OUT/summary.json; a missing or damaged one is a TdemError naming it."""
    path = Path(out) / "summary.json"
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise TdemError(str(path), "", f"damaged run file ({type(exc).__name__})",
                        has_value=False) from None
    if not isinstance(data, dict):
        raise TdemError(str(path), "", "damaged run file (not a JSON object)", has_value=False)
    return data


def read_curve(out: str | Path) -> np.ndarray:
    """curve.csv -> (K, 5): event, load_factor, displacement (m), force (N), beam."""
    return io.read_curve(Path(out) / "curve.csv")


def same_broken(old: str | Path, new: str | Path) -> bool | None:
    """Whether the final beam states of two run folders' checkpoints agree (None without both)."""
    a, b = Path(old) / "checkpoint.npz", Path(new) / "checkpoint.npz"
    if not (a.is_file() and b.is_file()):
        return None
    return bool(np.array_equal(io.read_npz(a)["beam_state"], io.read_npz(b)["beam_state"]))


def compare_runs(old: str | Path, new: str | Path) -> dict:
    """Two run folders of one scene (two code versions): ``events`` of ``old``, ``same_events``
    (the event and beam columns of curve.csv agree), ``same_broken`` (:func:`same_broken`) and
    ``rel_diff``: the largest relative difference (tdem.metrics.max_rel_diff) of the load factor,
    displacement and force columns (nan where the events differ)."""
    co, cn = read_curve(old), read_curve(new)
    same = co.shape == cn.shape and bool(np.array_equal(co[:, [0, 4]], cn[:, [0, 4]]))
    diff = {c: max_rel_diff(co[:, k], cn[:, k]) if same else math.nan
            for k, c in enumerate(("load_factor", "displacement", "force"), 1)}
    return {"events": len(co), "same_events": same, "same_broken": same_broken(old, new), "rel_diff": diff}


def read_envelope(out: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """The force envelope against the displacement, from the origin (tdem.metrics.curve_envelope)."""
    return curve_envelope(read_curve(out))


def read_cracks(out: str | Path) -> np.ndarray:
    """cracks.csv -> (R, 12) float array, columns as tdem.cracks.CRACK_COLUMNS."""
    path = Path(out) / "cracks.csv"
    if not path.is_file():
        raise TdemError(str(out), "", "not a finished run folder (no cracks.csv)", has_value=False)
    with warnings.catch_warnings():         # a run without cracks (homogenize): header only
        warnings.filterwarnings("ignore", "loadtxt: input contained no data", UserWarning)
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return data.reshape(-1, len(CRACK_COLUMNS))


def read_lattice(out: str | Path):
    """The run's Lattice (lattice.npz)."""
    return io.load_lattice(Path(out))


def snapshot_files(out: str | Path) -> dict[int, Path]:
    """Snapshot file of each recorded event in ``out/snapshots``, by ascending event."""
    files = Path(out).glob("snapshots/snapshot_[0-9]*.npz")
    return dict(sorted((int(f.stem.split("_")[1]), f) for f in files
                       if outdir.own_file("snapshots", f.name)))


def snapshots(out: str | Path):
    """Per snapshot, ascending: dict(event, load_factor, force, beams (broken), ids (their crack
    ids), opening (m), u (N, nd) = lambda u1, broken_event)."""
    out = Path(out)
    lat = read_lattice(out)
    curve = read_curve(out)
    force = dict(zip(curve[:, 0].astype(int).tolist(), curve[:, 3].tolist()))
    for ev, f in snapshot_files(out).items():
        s = io.read_npz(f)
        beams = np.flatnonzero(s["beam_state"] == BeamState.BROKEN)
        u = float(s["load_factor"]) * s["u1"]
        _, ids, opening = crack_table(lat, u, beams, s["broken_event"], ev)
        yield {"event": ev, "load_factor": float(s["load_factor"]), "force": force.get(ev, np.nan),
               "beams": beams, "ids": ids, "opening": opening, "u": u,
               "broken_event": s["broken_event"]}


def section_area(scene) -> float:
    """Cross-section normal to x of a box scene (m^2): height x thickness (2D) or x depth (3D)."""
    box = scene.geometry.box
    return box[1] * scene.geometry.thickness if scene.dim == 2 else box[1] * box[2]


def read_run(out: str | Path, scene, fraction: float = 0.5, wall: float = 0.0,
             cpu: float = 0.0) -> dict:
    """What tdem.metrics.compare and drift need of a run folder: summary, curve, broken_event
    and u1 of the last snapshot, the scene's stop displacement, the macro-crack count and mean
    spacing (cracks reaching ``fraction`` of the section), the per-phase timers of the summary,
    and the wall and CPU seconds the caller measured."""
    out = Path(out)
    summary = read_summary(out)
    last = io.read_npz(list(snapshot_files(out).values())[-1])
    n, s = crack_stats(read_cracks(out), section_area(scene), fraction)
    return {"summary": summary, "curve": read_curve(out), "broken_event": last["broken_event"],
            "u1": last["u1"], "wall": wall, "cpu": cpu, "stop": scene.analysis.stop_displacement,
            "cracks_n": n, "cracks_s": s, "snapshot_event": int(last["event"]),
            "timers": dict(summary.get("timers", {}))}


def crack_history(out_dir: str | Path, crack: int | None = None, beams=None):
    """Follow a crack's opening over the recorded snapshots of a finished run.

    Give either ``crack`` (its id, the event of its first break, as in cracks.csv) or ``beams``
    (a set of beam indices). Returns a dict of arrays: event, load_factor, displacement, force,
    opening_mean, opening_max (m), facets.
    """
    out = Path(out_dir)
    lat = read_lattice(out)
    curve = read_curve(out)
    res = {k: [] for k in ("event", "load_factor", "displacement", "force", "opening_mean",
                           "opening_max", "facets")}
    for snap in snapshot_files(out).values():
        s = io.read_npz(snap)
        broken = np.flatnonzero(s["beam_state"] == BeamState.BROKEN)
        u = s["load_factor"] * s["u1"]
        if crack is not None:
            _, ids, op = crack_table(lat, u, broken, s["broken_event"], int(s["event"]))
            m = ids == crack
            sel, op = broken[m], op[m]
        else:
            sel = np.intersect1d(broken, np.asarray(beams))
            op = openings(lat, u, sel)
        a = lat.beam_facet[sel]
        ev = int(s["event"])
        row = curve[curve[:, 0] == ev]
        res["event"].append(ev)
        res["load_factor"].append(float(s["load_factor"]))
        res["displacement"].append(float(row[0, 2]) if len(row) else np.nan)
        res["force"].append(float(row[0, 3]) if len(row) else np.nan)
        res["opening_mean"].append(float((a * op).sum() / a.sum()) if len(sel) else 0.0)
        res["opening_max"].append(float(op.max()) if len(sel) else 0.0)
        res["facets"].append(len(sel))
    return {k: np.asarray(v) for k, v in res.items()}


# ---------------------------------------------------------------- a run as named arrays (tdem.load)
CURVE_COLUMNS = ("event", "load_factor", "displacement", "force", "beam")
INTEGER_COLUMNS = {"event", "beam", "crack", "facets", "engineering", "service", "cracks",
                   "one_facet_cracks", "engineering_cracks"}


_EMPTY_FIELD = re.compile(r"(?:^|(?<=,))(?=,|$)")     # a field with nothing in it


def read_table(path: Path) -> np.ndarray:
    """A CSV file tdem writes (a header, then numbers) as a numpy structured array: one field
    a column, named as in the header, counts as int64 and the rest float64; an empty field (a
    measure that does not exist) reads as NaN."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
        names = lines[0].split(",")
        rows = [_EMPTY_FIELD.sub("nan", x) if ",," in x or x.startswith(",") or x.endswith(",")
                else x for x in lines[1:]]
        values = np.loadtxt(rows, delimiter=",", ndmin=2).reshape(-1, len(names)) \
            if any(x.strip() for x in rows) else np.zeros((0, len(names)))
    except (OSError, IndexError, ValueError) as exc:
        raise TdemError(str(path), "", f"damaged run file ({type(exc).__name__})",
                        has_value=False) from None
    dtype = [(n, np.int64 if n in INTEGER_COLUMNS else np.float64) for n in names]
    table = np.zeros(len(values), dtype=dtype)
    for k, n in enumerate(names):
        table[n] = values[:, k]
    return table


@dataclass(frozen=True)
class RunResult:
    """A finished run folder read back (``tdem.run`` and ``tdem.load`` return it).

    summary: summary.json as a dict; curve, cracks, crack_widths, crack_stages: the CSV files
    as numpy structured arrays (``run.curve["force"]``: N; columns and units in
    docs/user-guide.md and docs/engineering.md; crack_widths and crack_stages are empty for a
    run written before tdem measured them); scene: scene.json (None when the folder has none).
    """

    out: Path
    summary: dict
    curve: np.ndarray
    cracks: np.ndarray
    crack_widths: np.ndarray
    crack_stages: np.ndarray
    scene: dict | None

    def __repr__(self) -> str:
        s = self.summary
        return (f"RunResult({str(self.out)!r}: scene {s.get('scene')!r}, {s.get('events')} events, "
                f"stop {s.get('stop_reason')!r}, peak_force {s.get('peak_force')!r} N)")


def _measures(out: Path, name: str, columns: tuple[str, ...]) -> np.ndarray:
    path = out / name
    if path.is_file():
        return read_table(path)
    return np.zeros(0, dtype=[(c, np.int64 if c in INTEGER_COLUMNS else np.float64) for c in columns])


def load_run(out: str | Path) -> RunResult:
    """The finished run in ``out`` (TdemError naming the folder otherwise)."""
    from .cracks import STAGE_COLUMNS, WIDTH_COLUMNS
    from .record import read_scene_record
    out = Path(out)
    if outdir.folder_state(out) != "finished":
        raise TdemError(str(out), "", "not a finished tdem run folder", has_value=False)
    try:
        summary = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError) as exc:
        raise TdemError(str(out / "summary.json"), "", f"damaged run file ({type(exc).__name__})",
                        has_value=False) from None
    return RunResult(out, summary, read_table(out / "curve.csv"), read_table(out / "cracks.csv"),
                     _measures(out, "crack_widths.csv", WIDTH_COLUMNS),
                     _measures(out, "crack_stages.csv", STAGE_COLUMNS), read_scene_record(out))
