"""Small scene builders shared by the tests (plain dicts -> validated Scene objects or TOML)."""
from __future__ import annotations

import copy
from pathlib import Path

from tdem.io import scene_toml as toml_text  # noqa: F401 - the tests' name for it
from tdem.scene import parse_scene
from tdem.variants import CONCRETE, bar3d, plate  # noqa: F401 (the tests' scene builders)


def scene(data: dict, path: str = "test.toml"):
    return parse_scene(copy.deepcopy(data), Path(path), digest="test")


def write_scene(tmp_path: Path, data: dict, name: str = "scene.toml") -> Path:
    path = Path(tmp_path) / name
    path.write_text(toml_text(data))
    return path
