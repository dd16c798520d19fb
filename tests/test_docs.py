"""The user guide (docs/user-guide.md) against the code: every scene key the parser reads is in
the guide's key tables and every key there is one the parser reads; every command-line option
is in the guide."""
from __future__ import annotations

import argparse
import ast
import re
from pathlib import Path

import pytest

from tdem import cli, scene
from tdem.errors import TdemError

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "user-guide.md"
TABLES = ("geometry", "lattice", "concrete", "rebar", "support", "load", "plate", "analysis",
          "output")
REGION_PARTS = {"box", "point", "lo", "hi"}     # the forms of a region, documented as a whole

BASE = {
    "name": "s", "dim": 2, "seed": 1,
    "geometry": {"box": [1.0, 0.2], "thickness": 0.1},
    "lattice": {"cells": [4, 2]},
    "concrete": {"E_b": 40e9, "alpha": 0.85, "eps_cr": 1.2e-4, "theta_cr": 8e-4},
    "rebar": [{"points": [[0.0, 0.1], [1.0, 0.1]], "diameter": 0.01}],
    "support": [{"region": {"box": [[0.0, 0.0], [0.1, 0.2]]}, "fix": ["ux", "uy"]}],
    "load": [{"region": {"point": [1.0, 0.1]}, "displacement": {"ux": 1e-4}}],
    "plate": [{"region": "x_min"}],
}
VARIANTS = {
    "fracture": BASE,
    "uniaxial": {**{k: v for k, v in BASE.items() if k not in ("support", "load")},
                 "analysis": {"kind": "uniaxial"}},
    "bar path": {**BASE, "rebar": [{"path": "missing.dxf", "diameter": 0.01}]},
    "mesh": {**BASE, "dim": 3, "geometry": {"mesh": "missing.stl"}},
    "bond slip": {**BASE, "rebar": [{**BASE["rebar"][0], "link": "composite", "bond": "slip",
                                     "bond_f_cm": 30e6}]},
}


def guide_keys() -> set[str]:
    """The keys in the first column of the guide's tables whose header row starts with `key`."""
    keys, in_keys = set(), False
    for line in GUIDE.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")] if line.startswith("|") else []
        if not cells:
            in_keys = False
        elif cells[0] == "key":
            in_keys = True
        elif in_keys and not set(cells[0]) <= set("-: "):
            keys.update(re.findall(r"`([A-Za-z_.][A-Za-z0-9_.]*)`", cells[0]))
    return keys


def normalized(key: str) -> str:
    """rebar[0].diameter -> rebar.diameter; support[0].region.box.lo -> support.region."""
    key = re.sub(r"\[[0-9]+\]", "", key)
    return key.split(".region.")[0] + ".region" if ".region." in key else key


def keys_read(data: dict, tmp_path: Path, monkeypatch) -> set[str]:
    """Every key path the parser asks for while reading ``data`` (present or not)."""
    seen: set[str] = set()
    original = scene._Reader.get

    def get(self, name, *args, **kwargs):
        seen.add(normalized(self.prefix + name))
        return original(self, name, *args, **kwargs)

    with monkeypatch.context() as m:
        m.setattr(scene._Reader, "get", get)
        try:
            scene.parse_scene(data, tmp_path / "s.toml")
        except TdemError:               # the variants with missing files stop there, keys read
            pass
    return seen


def test_every_key_the_parser_reads_is_in_the_guide(tmp_path, monkeypatch):
    text, documented = GUIDE.read_text(), guide_keys()
    read = set().union(*(keys_read(d, tmp_path, monkeypatch) for d in VARIANTS.values()))
    tables = {k for k in read if k in TABLES}
    assert all(f"[{t}]" in text or f"[[{t}]]" in text for t in tables)
    assert sorted(read - tables - documented) == []
    assert sorted(documented - read) == []          # no key the parser does not know


def literal_names() -> set[str]:
    """The key names scene.py reads by literal (r.get("E_b", ...), input_file(r, "mesh", ...))."""
    names = set()
    for node in ast.walk(ast.parse((ROOT / "tdem" / "scene.py").read_text())):
        if not isinstance(node, ast.Call) or not node.args:
            continue
        f = node.func
        at = {"get": 0, "quantity": 0, "positive": 0, "vector": 0, "table_of": 0}.get(
            f.attr if isinstance(f, ast.Attribute) else "")
        if at is None and isinstance(f, ast.Name) and f.id in ("input_file", "_array_of_tables"):
            at = 1
        if at is not None and len(node.args) > at and isinstance(node.args[at], ast.Constant) \
                and isinstance(node.args[at].value, str):
            names.add(node.args[at].value)
    return names


def test_every_literal_key_of_the_parser_is_in_the_guide():
    """A cross-check that needs no scene: a key read in a branch the variants above miss."""
    last = {k.rsplit(".", 1)[-1] for k in guide_keys()}
    assert sorted(literal_names() - last - REGION_PARTS - set(TABLES)) == []


def cli_options() -> dict[str, list[str]]:
    sub = next(a for a in cli.parser()._actions if isinstance(a, argparse._SubParsersAction))
    return {name: [o for a in p._actions for o in a.option_strings if o not in ("-h", "--help")]
            for name, p in sub.choices.items()}


@pytest.mark.parametrize("command", sorted(cli_options()))
def test_every_command_and_option_is_in_the_guide(command):
    text = GUIDE.read_text()
    assert f"### `tdem {command}`" in text
    missing = [o for o in cli_options()[command] if f"`{o}" not in text and f" {o}" not in text]
    assert missing == []
