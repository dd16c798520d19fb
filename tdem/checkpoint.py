"""The checkpoint of a fracture run (checkpoint.npz): its schema and its validation.

What a run writes there: the scene's origin (digest, seed), the run's records (rows, snapshots,
crack rows, the stop), the event state (tdem.prediction.EventState.checkpoint: beam states,
labels, the rhs, the op log, pins, counters) and the laws' own members. The factor and the laws'
arrays are not stored: they are rebuilt by replaying the op log (Predictor.restore), whose codes
are those of the core and of the scene's laws (tdem.laws). ``check`` refuses, as a corrupt
checkpoint (TdemError, exit 2), any member missing, of another kind or shape, non-finite, or with
an index out of range.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import laws
from .errors import TdemError
from .laws import OP_REFACTOR
from .prediction import settings


def layout(pipe) -> dict[str, tuple[str, tuple]]:
    """Member -> (dtype: kind and size, or kind only for strings; shape, None: any length) of
    a checkpoint of this scene."""
    lat = pipe.lattice
    b, n, f = lat.beam_count, lat.particle_count, len(pipe.dofmap.free)
    return {"digest": ("U", ()), "seed": ("i8", ()), "events": ("i8", ()),
            "stop_reason": ("U", ()), "stop_detail": ("U", ()), "rows": ("f8", (None, 5)),
            "broken_event": ("i8", (b,)), "beam_state": ("i4", (b,)), "labels": ("i4", (n,)),
            "rhs": ("f8", (f,)), "ops": ("i8", (None, 2)), "live": ("i8", (None,)),
            "pin_ptr": ("i8", (None,)), "pin_parts": ("i8", (None,)), "stats": ("f8", (4,)),
            "counts": ("i8", (2,)), "snapshots": ("i8", (None,)), "crack_rows": ("f8", (None, 12)),
            "final_event": ("i8", ()), "final_rows": ("f8", (None, 12)),
            "local_failure": ("U", ())} | service_layout(pipe)


def service_layout(pipe) -> dict[str, tuple[str, tuple]]:
    """The checkpoint members of a scene with output.service_force (ServiceTracker.arrays)."""
    if pipe.scene.output.service_force is None:
        return {}
    n, nd = pipe.lattice.particle_count, pipe.model.dofs_per_particle
    return {"service_events": ("i8", (2,)), "service_values": ("f8", (2, 3)),
            "service_u1": ("f8", (2, n, nd))}


def local_failure_of(ck: dict, path: Path) -> dict | None:
    """The checkpoint's local failure ({} in the file for none)."""
    try:
        value = json.loads(str(ck["local_failure"]))
    except ValueError:
        raise TdemError(str(path), "local_failure", "corrupt checkpoint: not JSON", has_value=False) from None
    if not isinstance(value, dict) or (value and set(value) != {"region", "particles"}):
        raise TdemError(str(path), "local_failure", "corrupt checkpoint: not a local failure",
                        has_value=False)
    return value or None


def check_origin(ck: dict, path: Path, scene) -> None:
    for key in ("digest", "seed", "stop_reason", "events"):
        if key not in ck:
            raise TdemError(str(path), key, "corrupt checkpoint: member missing", has_value=False)
    if str(ck["digest"]) != scene.digest or int(ck["seed"]) != scene.seed:
        raise TdemError(str(path.parent), "--resume", "the checkpoint belongs to another scene "
                        "(the scene file, a file it reads, or its seed changed)", str(path))


def check(ck: dict, path: Path, pipe, stops: tuple[str, ...]) -> None:
    """A checkpoint must come from this scene and hold arrays of the kinds and shapes the scene
    gives, with indices in range: anything else is a corrupt checkpoint (TdemError, exit 2)."""
    check_origin(ck, path, pipe.scene)
    for key, (kind, shape) in layout(pipe).items():
        a = ck.get(key)
        if a is None:
            raise TdemError(str(path), key, "corrupt checkpoint: member missing", has_value=False)
        fits = len(a.shape) == len(shape) and all(w is None or w == h for w, h in zip(shape, a.shape))
        if (a.dtype.kind if kind == "U" else a.dtype.str[1:]) != kind or not fits:
            raise TdemError(str(path), key, f"corrupt checkpoint: want {kind} {shape}",
                            f"{a.dtype} {a.shape}")
        if kind == "f8" and not np.all(np.isfinite(a)):
            raise TdemError(str(path), key, "corrupt checkpoint: non-finite values", has_value=False)
    _check_indices(ck, path, pipe, stops)


def _check_indices(ck: dict, path: Path, pipe, stops: tuple[str, ...]) -> None:
    lat = pipe.lattice
    events, ops, ptr = int(ck["events"]), ck["ops"], ck["pin_ptr"]
    pins = len(ptr) - 1
    used = laws.wanted_laws(pipe.model, settings(pipe.scene.analysis))
    arg_limit = laws.arg_limits(used, ops, lat.beam_count, len(pipe.dofmap.free), pins)
    checks = {
        "events": len(ck["rows"]) in (events, events - 1) and 0 <= events,
        "ops": bool(np.all(np.isin(ops[:, 0], list(laws.op_codes(used)))) and
                    np.all((ops[:, 0] == OP_REFACTOR) | ((ops[:, 1] >= 0) & (ops[:, 1] < arg_limit))) and
                    all(law.check_ops(pipe.model, ops) for law in used)),
        "pin_ptr": pins >= 0 and ptr[0] == 0 and bool(np.all(np.diff(ptr) >= 0)) and
                   ptr[-1] == len(ck["pin_parts"]),
        "pin_parts": bool(np.all((ck["pin_parts"] >= 0) & (ck["pin_parts"] < lat.particle_count))),
        "beam_state": bool(np.all(np.isin(ck["beam_state"], (0, 1, 2)))),
        "broken_event": bool(np.all((ck["broken_event"] >= -1) & (ck["broken_event"] <= events))),
        "labels": bool(np.all((ck["labels"] >= 0))),
        "snapshots": bool(np.all(np.diff(ck["snapshots"]) > 0) and
                          np.all((ck["snapshots"] > 0) & (ck["snapshots"] <= events))),
        "final_event": 0 <= int(ck["final_event"]) <= events,
        "stop_reason": str(ck["stop_reason"]) in stops + ("max_events", ""),
    }
    for key, ok in checks.items():
        if not ok:
            raise TdemError(str(path), key, "corrupt checkpoint: values out of range",
                            has_value=False)
