"""Small scene builders shared by the tests (plain dicts -> validated Scene objects or TOML)."""
from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np

from tdem.io import read_npz
from tdem.io import scene_toml as toml_text  # noqa: F401 - the tests' name for it
from tdem.scene import parse_scene
from tdem.studies.variants import CONCRETE, bar3d, plate  # noqa: F401 (the tests' scene builders)


def scene(data: dict, path: str = "test.toml"):
    return parse_scene(copy.deepcopy(data), Path(path), digest="test")


def write_scene(tmp_path: Path, data: dict, name: str = "scene.toml") -> Path:
    path = Path(tmp_path) / name
    path.write_text(toml_text(data))
    return path


def punch_beam() -> dict:
    """A beam punched out under its load, as a scene dict: a 1.0 x 0.2 m beam (0.1 m thick,
    100 x 20 cells, the paper's concrete), one elastic 12 mm bar 30 mm above the soffit, supports
    on the first and last 30 mm of the bottom layer, driven on one top layer over 100 mm without
    a plate. A 50-particle block holding every loaded particle is punched out after 512 events
    (a local failure at load[0]); at event 149 a fragment is detached and pinned."""
    return {
        "name": "default", "dim": 2, "seed": 1,
        "geometry": {"box": [1.0, 0.2], "thickness": 0.1},
        "lattice": {"cells": [100, 20]},
        "concrete": {"E_b": 40e9, "alpha": 0.85, "eps_cr": 1.2e-4, "theta_cr": 8.0e-4},
        "rebar": [{"points": [[0.0, 0.03], [1.0, 0.03]], "diameter": 0.012}],
        "support": [{"region": {"box": [[0.0, 0.0], [0.03, 0.01]]}, "fix": ["ux", "uy"]},
                    {"region": {"box": [[0.97, 0.0], [1.0, 0.01]]}, "fix": ["uy"]}],
        "load": [{"region": {"box": [[0.45, 0.19], [0.55, 0.2]]}, "displacement": {"uy": -1.0e-4}}],
        "analysis": {"max_events": 1500, "stop_displacement": 2.0e-3},
        "output": {"every": 100},
    }


TIMINGS = ("wall_seconds", "seconds_per_event", "timers")   # summary fields that differ between runs


def assert_same_run(a: Path, b: Path) -> None:
    """Two run folders hold the same results: the same files; every array of every .npz
    (snapshots, checkpoint, lattice) equal in dtype, shape and value, named when not;
    summary.json equal but for its timings; every other file equal byte for byte."""
    a, b = Path(a), Path(b)
    files = sorted(str(p.relative_to(a)) for p in a.rglob("*") if p.is_file())
    assert files == sorted(str(p.relative_to(b)) for p in b.rglob("*") if p.is_file())
    for name in files:
        if name.endswith(".npz"):
            x, y = read_npz(a / name), read_npz(b / name)
            assert x.keys() == y.keys(), name
            for key in x:
                assert x[key].dtype == y[key].dtype and x[key].shape == y[key].shape, (name, key)
                differ = np.count_nonzero(x[key] != y[key])
                assert differ == 0, f"{name}[{key}]: {differ} entries differ"
        elif name == "summary.json":
            x, y = (json.loads((f / name).read_text()) for f in (a, b))
            assert {k: v for k, v in x.items() if k not in TIMINGS} == \
                {k: v for k, v in y.items() if k not in TIMINGS}
        else:
            assert (a / name).read_bytes() == (b / name).read_bytes(), name
