"""Small scene builders shared by the tests (plain dicts -> validated Scene objects or TOML)."""
from __future__ import annotations

import copy
from pathlib import Path

from tdem.scene import parse_scene

CONCRETE = {"E_b": 40e9, "alpha": 0.85, "eps_cr": 1.2e-4, "theta_cr": 8.0e-4}


def plate(cells=(16, 8), randomness=1.0, seed=1, **analysis) -> dict:
    """A 2D plate in uniaxial tension (x), as a scene dict."""
    return {
        "name": "plate", "dim": 2, "seed": seed,
        "geometry": {"box": [0.2, 0.1], "thickness": 0.1},
        "lattice": {"cells": list(cells), "randomness": randomness},
        "concrete": dict(CONCRETE),
        "support": [{"region": "x_min", "fix": ["ux"]},
                    {"region": {"point": [0.0, 0.0]}, "fix": ["uy"]}],
        "load": [{"region": "x_max", "displacement": {"ux": 1e-5}}],
        "analysis": {"max_events": 200, **analysis},
        "output": {"every": 10, "vtu": False, "render": False},
    }


def bar3d(cells=(10, 3, 3), **analysis) -> dict:
    """A 3D prism in tension along x."""
    return {
        "name": "bar3d", "dim": 3, "seed": 2,
        "geometry": {"box": [0.3, 0.1, 0.1]},
        "lattice": {"cells": list(cells)},
        "concrete": dict(CONCRETE),
        "support": [{"region": "x_min", "fix": ["ux"]},
                    {"region": {"point": [0.0, 0.0, 0.0]}, "fix": ["uy", "uz", "rx", "ry", "rz"]}],
        "load": [{"region": "x_max", "displacement": {"ux": 1e-5}}],
        "analysis": {"max_events": 100, **analysis},
        "output": {"every": 10, "vtu": False, "render": False},
    }


def scene(data: dict, path: str = "test.toml"):
    return parse_scene(copy.deepcopy(data), Path(path), digest="test")


def toml_text(data: dict) -> str:
    """Serialize the scene dicts used here to TOML (tables, arrays of tables, inline tables)."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (int, float)):
            return repr(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        raise TypeError(v)

    lines = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, (dict, list)) or
             (isinstance(v, list) and not (v and isinstance(v[0], dict)))]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines += [f"{kk} = {value(x)}" for kk, x in v.items()]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                lines.append(f"\n[[{k}]]")
                lines += [f"{kk} = {value(x)}" for kk, x in item.items()]
    return "\n".join(lines) + "\n"


def write_scene(tmp_path: Path, data: dict, name: str = "scene.toml") -> Path:
    path = Path(tmp_path) / name
    path.write_text(toml_text(data))
    return path
