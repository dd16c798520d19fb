"""Small scene builders shared by the tests (plain dicts -> validated Scene objects or TOML)."""
from __future__ import annotations

import copy
from pathlib import Path

from tdem.scene import parse_scene
from tdem.variants import CONCRETE, bar3d, plate  # noqa: F401 (the tests' scene builders)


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
