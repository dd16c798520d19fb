"""What a run folder records of its scene (OUT/scene.json) and what the pictures and the report
read back from a finished run: the scene's values, where its concrete was calibrated, the
regions of its supports, loads and plates, the stop reason in words, the milestones of the curve.

scene.json is the parsed scene (every key with its value, defaults filled in) without the scene
file's path, so that a run of a scene file and a sweep's run of the same scene with that seed
write the same bytes. ``concrete_source`` holds the comment lines ``tdem calibrate -o`` writes
above its [concrete] table, when the scene file has them.
"""
from __future__ import annotations

import dataclasses
import json
import shlex
from pathlib import Path

import numpy as np

from . import io

SCENE_RECORD = "scene.json"
CALIBRATE_HEADER = "# tdem calibrate"


# ----------------------------------------------------------------------------- writing
def _plain(value):
    """A scene value as JSON: dataclasses as dicts, arrays and tuples as lists, paths by name."""
    if dataclasses.is_dataclass(value):       # a field marked "unless default" only when set
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if f.metadata.get("record") != "unless default" or getattr(value, f.name) != f.default}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, Path):
        return value.name
    if isinstance(value, (np.integer, np.floating)):
        return value.item()
    return value


def calibrate_source(text: str) -> dict | None:
    """The first ``# tdem calibrate --...`` line of a scene text (the command calibrate -o
    writes above its [concrete] table) and the ``# measured: ...`` line after it:
    {"command", "flags" (flag: value), "measured"}; None without one."""
    lines = text.splitlines()
    for k, line in enumerate(lines):
        if line.startswith(CALIBRATE_HEADER + " --"):
            command = line[2:].strip()
            try:
                words = shlex.split(command)
            except ValueError:
                words = command.split()
            flags = {w[2:]: words[i + 1] for i, w in enumerate(words[:-1])
                     if w.startswith("--") and not words[i + 1].startswith("--")}
            nxt = lines[k + 1] if k + 1 < len(lines) else ""
            measured = nxt[len("# measured:"):].strip() if nxt.startswith("# measured:") else ""
            return {"command": command, "flags": flags, "measured": measured}
    return None


def scene_record(scene) -> dict:
    """scene.json's content: the Scene's fields but its path and digest, plus concrete_source."""
    data = {f.name: _plain(getattr(scene, f.name)) for f in dataclasses.fields(scene)
            if f.name not in ("path", "digest")}
    try:
        text = Path(scene.path).read_text()
    except (OSError, TypeError, UnicodeDecodeError):
        text = ""
    data["concrete_source"] = calibrate_source(text)
    return data


def record_json(data, depth: int = 0) -> str:
    """JSON text, one key a line, lists of numbers (points, cells) kept on one line."""
    pad, inner = " " * depth, " " * (depth + 1)
    if isinstance(data, dict) and data:
        items = [f"{inner}{json.dumps(k)}: {record_json(v, depth + 1)}" for k, v in data.items()]
        text = "{\n" + ",\n".join(items) + "\n" + pad + "}"
    elif isinstance(data, list) and any(isinstance(x, dict) for x in data):
        text = "[\n" + ",\n".join(inner + record_json(x, depth + 1) for x in data) + "\n" + pad + "]"
    else:
        text = json.dumps(data, allow_nan=False)
    return text + ("\n" if depth == 0 else "")


def write_scene_record(out: Path, scene) -> None:
    io.atomic_write(Path(out) / SCENE_RECORD, record_json(scene_record(scene)))


# ----------------------------------------------------------------------------- reading
def read_scene_record(out: str | Path) -> dict | None:
    """OUT/scene.json, or None when the run folder has none (or it is damaged)."""
    try:
        data = json.loads((Path(out) / SCENE_RECORD).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def region_of(spec: dict):
    """A tdem.scene.Region from its scene.json form."""
    from .scene import Region
    return Region(spec["kind"], spec.get("face", ""), tuple(spec.get("lo", ())),
                  tuple(spec.get("hi", ())), tuple(spec.get("point", ())), spec.get("key", ""))


def axis_index(record: dict) -> int:
    """The axis of a uniaxial test (0, 1, 2; scene.json holds the index)."""
    axis = record["analysis"]["axis"]
    return "xyz".index(axis) if isinstance(axis, str) else int(axis)


def uniaxial_faces(record: dict) -> tuple[str, str]:
    """(held, driven) face names of a uniaxial test: the first and last layer along its axis."""
    axis = "xyz"[axis_index(record)]
    return f"{axis}_min", f"{axis}_max"


def regions(record: dict | None) -> list[tuple[str, str, object]]:
    """(name, role, Region) of the scene's supports ("support"), loads ("load") and plates
    ("plate"), in scene order; a uniaxial test's platens are its held and driven faces."""
    if record is None:
        return []
    from .scene import Region
    out = []
    if record["analysis"]["kind"] == "uniaxial":
        held, driven = uniaxial_faces(record)
        out += [(held, "support", Region("face", face=held)), (driven, "load", Region("face", face=driven))]
    elif record["analysis"]["kind"] == "fracture":
        out += [(f"support[{i}]", "support", region_of(s["region"])) for i, s in enumerate(record["supports"])]
        out += [(f"load[{i}]", "load", region_of(s["region"])) for i, s in enumerate(record["loads"])]
    out += [(f"plate[{i}]", "plate", region_of(p["region"])) for i, p in enumerate(record.get("plates", []))]
    return out


def region_boxes(record: dict | None, lat) -> list[tuple[str, str, np.ndarray, np.ndarray, int]]:
    """(name, role, lo, hi, particles) of each region of :func:`regions`: the bounding box of its
    particles (m), widened by half a cell so that a one-particle region shows."""
    from .geometry import region_particles
    out = []
    half = 0.5 * np.asarray(lat.spacing, float)
    for name, role, region in regions(record):
        parts = region_particles(region, lat.points, lat.cell_index)
        if len(parts) == 0:
            continue
        pts = lat.points[parts]
        out.append((name, role, pts.min(axis=0) - half, pts.max(axis=0) + half, len(parts)))
    return out


def load_direction(record: dict | None, dim: int) -> np.ndarray | None:
    """(dim,) unit direction of the imposed displacement of the first load (a uniaxial test:
    its axis, signed by its mode); None without one."""
    if record is None:
        return None
    a = record["analysis"]
    v = np.zeros(dim)
    if a["kind"] == "uniaxial":
        v[axis_index(record)] = 1.0 if a["mode"] == "tension" else -1.0
        return v
    if a["kind"] != "fracture" or not record["loads"]:
        return None
    for k, value in record["loads"][0]["displacement"]:
        if k in ("ux", "uy", "uz")[:dim]:
            v["xyz".index(k[1])] = value
    norm = np.linalg.norm(v)
    return v / norm if norm > 0 else None


STOP_WORDS = {
    "max_events": "reached the event limit ({max_events} events)",
    "force_drop": "the force fell below {drop:g} % of its peak",
    "displacement": "reached the target displacement ({target:g} mm)",
    "disconnected": "broken through: no loaded part is held by a support any more",
    "local_failure": "local failure: a piece of {particles} particles broke off at {region}",
    "no_breakable_beam": "no beam left that can break",
    "ill_conditioned": "stopped: the solution lost accuracy (ill-conditioned)",
    "displacement_limit": "the next event needs a displacement beyond 10 % of the specimen size",
    "homogenized": "homogenization (elastic, no event)",
}


def stop_words(summary: dict, record: dict | None = None) -> str:
    """The summary's stop_reason as a sentence."""
    reason = str(summary.get("stop_reason", ""))
    a = (record or {}).get("analysis", {})
    lf = summary.get("local_failure") or {}
    values = {"max_events": summary.get("events", "?"),
              "drop": 100 * (a.get("stop_force_drop") or 0.0),
              "target": 1e3 * (a.get("stop_displacement") or 0.0),
              "particles": lf.get("particles", "?"), "region": lf.get("region", "?")}
    text = STOP_WORDS.get(reason)
    if text is None:
        return reason or "unknown"
    if reason == "force_drop" and not a.get("stop_force_drop"):
        return "the force fell below the stop fraction of its peak"
    if reason == "displacement" and not a.get("stop_displacement"):
        return "reached the target displacement"
    return text.format(**values)


# ----------------------------------------------------------------------------- milestones
def milestones(curve: np.ndarray, lat) -> dict[str, int | None]:
    """Row indices into curve.csv of the first cracking (the first event at a concrete beam:
    its break, or its first saw-tooth step), the first yield (the first event at a steel beam:
    its first secant step; steel never breaks) and the peak (largest force); None where the
    run has none."""
    from .lattice import KIND_CONCRETE, KIND_STEEL
    if not len(curve):
        return {"first_cracking": None, "first_yield": None, "peak": None}
    beams = curve[:, 4].astype(np.int64)
    ok = (beams >= 0) & (beams < lat.beam_count)
    kind = np.full(len(beams), -1)
    kind[ok] = lat.beam_kind[beams[ok]]

    def first(k):
        hit = np.flatnonzero(kind == k)
        return int(hit[0]) if len(hit) else None

    return {"first_cracking": first(KIND_CONCRETE), "first_yield": first(KIND_STEEL),
            "peak": int(np.argmax(curve[:, 3]))}


def uniaxial_geometry(record: dict | None, lat, lo, hi) -> tuple[float, float] | None:
    """(length m, loaded face area m^2) of a uniaxial test (tdem.material.uniaxial_setup's:
    the distance between the mean positions of the first and last layers, the lateral sizes
    times the thickness in 2D); None for any other run."""
    if record is None or record["analysis"]["kind"] != "uniaxial":
        return None
    axis = axis_index(record)
    layer = lat.cell_index[:, axis]
    first, last = np.flatnonzero(layer == layer.min()), np.flatnonzero(layer == layer.max())
    length = float(lat.points[last, axis].mean() - lat.points[first, axis].mean())
    size = np.asarray(hi, float) - np.asarray(lo, float)
    lateral = [b for b in range(lat.dim) if b != axis]
    area = float(np.prod(size[lateral])) * (lat.thickness if lat.dim == 2 else 1.0)
    return length, area
