"""The Errors contract (docs/user-guide.md): bad input -> exit status 2, exactly one stderr line
``error: FILE: KEY: ... VALUE``, no traceback, nothing written in OUT.

Most cases call ``tdem.cli.main`` in-process: every one of them must be rejected before
``ti.init`` (``init_taichi`` is replaced by a tripwire, so a case that slips through validation
fails loudly and the test process never initializes Taichi). A smaller set runs the real
``tdem`` executable: the exit status, the absence of a traceback, and the errors that are only
found once the lattice exists (mesh files, rigid-body modes, empty regions, --resume). Where
what a command leaves in its folders is the point, not its process (the set-up runs, a
successful --overwrite, --resume or render), ``tdem`` runs in this process (conftest's
``tdem_cli``).
"""
from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from tdem import cli
from tdem.run import run_scene
from tdem.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
_EXE = ROOT / ".venv" / "bin" / "tdem"
TDEM = [str(_EXE)] if _EXE.exists() else [sys.executable, "-m", "tdem.cli"]

# --------------------------------------------------------------------------- the base scene
BASE = {
    "name": "errors-base",
    "dim": 2,
    "geometry": {"box": [0.2, 0.1]},
    "lattice": {"cells": [8, 4]},
    "concrete": {"E_b": 40e9, "alpha": 0.85, "eps_cr": 1.2e-4, "theta_cr": 8e-4},
    "support": [{"region": "x_min", "fix": ["ux"]},
                {"region": {"point": [0.0, 0.0]}, "fix": ["uy"]}],
    "load": [{"region": "x_max", "displacement": {"ux": 1e-5}}],
    "analysis": {"max_events": 5},
    "output": {"render": False, "vtu": False},
}
REBAR = {"points": [[0.0, 0.05], [0.2, 0.05]], "diameter": 0.01}


# --------------------------------------------------------------------------- a tiny TOML writer
def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)            # JSON string escapes are valid TOML basic strings
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _is_table_array(v) -> bool:
    return isinstance(v, list) and v and all(isinstance(x, dict) for x in v)


def to_toml(doc: dict) -> str:
    """Top-level scalars, then [tables], then [[arrays of tables]]; deeper dicts are inline."""
    lines = [f"{_key(k)} = {_value(v)}" for k, v in doc.items()
             if not isinstance(v, dict) and not _is_table_array(v)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines += ["", f"[{_key(k)}]"] + [f"{_key(a)} = {_value(b)}" for a, b in v.items()]
    for k, v in doc.items():
        if _is_table_array(v):
            for item in v:
                lines += ["", f"[[{_key(k)}]]"] + [f"{_key(a)} = {_value(b)}" for a, b in item.items()]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- mutations
def _parse_path(path: str) -> list:
    out = []
    for part in path.split("."):
        m = re.fullmatch(r"([^\[\]]+)((?:\[\d+\])*)", part)
        out.append(m.group(1))
        out += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return out


def _walk(doc, path):
    keys = _parse_path(path)
    for k in keys[:-1]:
        doc = doc[k]
    return doc, keys[-1]


def setv(path: str, value):
    def mutate(doc):
        parent, last = _walk(doc, path)
        parent[last] = copy.deepcopy(value)
    return mutate


def drop(path: str):
    def mutate(doc):
        parent, last = _walk(doc, path)
        del parent[last]
    return mutate


def both(*mutations):
    def mutate(doc):
        for m in mutations:
            m(doc)
    return mutate


def with_rebar(**fields):
    bar = {**REBAR, **fields}
    return setv("rebar", [{k: v for k, v in bar.items() if v is not None}])


def as_3d_mesh(mesh: str, **extra):
    """The base scene as a 3D mesh solid [0, .2] x [0, .1] x [0, .1]."""
    def mutate(doc):
        doc["dim"] = 3
        doc["geometry"] = {"mesh": mesh}
        doc["lattice"]["cells"] = [4, 2, 2]
        doc["support"] = [{"region": "x_min", "fix": ["ux", "uy", "uz"]}]
        doc.update(copy.deepcopy(extra))
    return mutate


def scene_doc(*mutations) -> dict:
    doc = copy.deepcopy(BASE)
    for m in mutations:
        m(doc)
    return doc


# --------------------------------------------------------------------------- checks
def error_lines(stderr: str) -> list[str]:
    """stderr lines that count: non-empty, not Taichi's banner."""
    return [ln for ln in stderr.splitlines() if ln.strip() and not ln.startswith("[Taichi]")]


def tree_state(folder: Path) -> dict:
    """relative path -> (kind, sha256 or None, mtime_ns) for everything under folder."""
    if not folder.exists():
        return {}
    state = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        if p.is_file():
            state[rel] = ("file", hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns)
        else:
            state[rel] = ("dir", None, None)
    return state


def _contains(line: str, fragment) -> bool:
    alternatives = fragment if isinstance(fragment, tuple) else (fragment,)
    return any(a in line for a in alternatives)


def check_error(rc, stdout, stderr, *, file=None, key=None, values=(), dotted=True):
    """The contract's error shape. ``dotted``: the key sits in the ``FILE: KEY: ...`` slot."""
    assert rc == 2, f"exit status {rc}, want 2\nstderr:\n{stderr}"
    assert "Traceback" not in stderr and "Traceback" not in stdout, stderr
    lines = error_lines(stderr)
    assert len(lines) == 1, f"want exactly one stderr line, got {len(lines)}:\n{stderr}"
    line = lines[0]
    assert line.startswith("error: "), line
    rest = line
    if file is not None:
        assert str(file) in line, f"file {str(file)!r} not named in {line!r}"
        rest = line.split(str(file), 1)[1]
    if key is not None:
        slot = f": {key}: " if dotted else key
        assert slot in rest, f"key {key!r} not named in {line!r}"
        rest = rest.split(slot, 1)[1]
    for v in values:
        assert _contains(rest, v), f"value {v!r} not named (after the key) in {line!r}"
    return line


class _ReachedTaichi(BaseException):
    """Raised instead of ti.init: validation let the input through."""


@pytest.fixture
def tdem_main(monkeypatch, tmp_path, capfd):
    """Run tdem.cli.main in-process in tmp_path; returns (rc, stdout, stderr)."""
    def tripwire(arch):
        raise _ReachedTaichi(arch)

    monkeypatch.setattr(cli, "init_taichi", tripwire)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("TDEM_DEBUG", raising=False)

    def run(argv):
        capfd.readouterr()
        try:
            rc = cli.main([str(a) for a in argv])
        except SystemExit as exc:
            rc = exc.code
        except _ReachedTaichi:
            pytest.fail(f"tdem {' '.join(map(str, argv))}: the input passed validation and "
                        "reached ti.init")
        out, err = capfd.readouterr()
        return rc, out, err
    return run


def run_tdem(argv, timeout=120):
    env = {k: v for k, v in os.environ.items() if k not in ("TDEM_DEBUG", "TDEM_LOG")}
    env["CI"] = "1"
    p = subprocess.run(TDEM + [str(a) for a in argv], capture_output=True, text=True, cwd=ROOT,
                       env=env, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def write_scene(folder: Path, doc: dict, name: str = "scene.toml") -> Path:
    path = folder / name
    path.write_text(to_toml(doc))
    return path


# --------------------------------------------------------------------------- the writer itself
def test_toml_writer_round_trips():
    doc = scene_doc(with_rebar(), setv("weird key\n", "a\"b\\c"), setv("analysis.x", float("inf")))
    assert tomllib.loads(to_toml(doc)) == doc


def test_base_scene_is_valid(tmp_path):
    from tdem.scene import load_scene
    scene = load_scene(write_scene(tmp_path, BASE))
    assert scene.dim == 2 and len(scene.supports) == 2
    load_scene(write_scene(tmp_path, scene_doc(with_rebar()), "bar.toml"))


def test_tripwire_is_armed(tdem_main, tmp_path):
    """A valid scene does reach ti.init in-process, so the cases below are not vacuous."""
    scene = write_scene(tmp_path, BASE)
    with pytest.raises(pytest.fail.Exception, match="reached ti.init"):
        tdem_main(["run", scene, "-o", tmp_path / "out"])
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- scene cases (in-process)
UNIAXIAL = both(drop("support"), drop("load"),
                setv("analysis", {"kind": "uniaxial", "axis": "x", "mode": "tension", "max_events": 5}))


def case(id, mutation, key, *values, marks=()):
    return pytest.param(mutation, key, values, id=id, marks=marks)


STR = lambda s: (f"'{s}'", f'"{s}"')          # noqa: E731 - a string value, either quoting
TRUE = ("True", "true")

SCENE_CASES = [
    # ---- a required key missing
    case("missing-name", drop("name"), "name"),
    case("missing-dim", drop("dim"), "dim"),
    case("missing-geometry", drop("geometry"), "geometry"),
    case("missing-geometry.box", drop("geometry.box"), "geometry.box"),
    case("missing-lattice", drop("lattice"), "lattice"),
    case("missing-lattice.cells", drop("lattice.cells"), "lattice.cells"),
    case("missing-concrete", drop("concrete"), "concrete"),
    case("missing-concrete.E_b", drop("concrete.E_b"), "concrete.E_b"),
    case("missing-concrete.alpha", drop("concrete.alpha"), "concrete.alpha"),
    case("missing-concrete.eps_cr", drop("concrete.eps_cr"), "concrete.eps_cr"),
    case("missing-concrete.theta_cr", drop("concrete.theta_cr"), "concrete.theta_cr"),
    case("missing-support", drop("support"), "support"),
    case("missing-load", drop("load"), "load"),
    case("missing-support.fix", drop("support[0].fix"), "support[0].fix"),
    case("missing-support.region", drop("support[1].region"), "support[1].region"),
    case("missing-load.displacement", drop("load[0].displacement"), "load[0].displacement"),
    case("missing-load.region", drop("load[0].region"), "load[0].region"),
    case("missing-rebar.diameter", with_rebar(diameter=None), "rebar[0].diameter"),
    case("missing-rebar.points", with_rebar(points=None), "rebar[0].points"),
    # ---- wrong type
    case("type-dim-str", setv("dim", "2"), "dim", STR("2")),
    case("type-dim-bool", setv("dim", True), "dim", TRUE),
    case("type-dim-float", setv("dim", 2.0), "dim", "2.0"),
    case("type-name-int", setv("name", 5), "name", "5"),
    case("type-seed-float", setv("seed", 1.5), "seed", "1.5"),
    case("type-E_b-str", setv("concrete.E_b", "x"), "concrete.E_b", STR("x")),
    case("type-E_b-list", setv("concrete.E_b", [40e9]), "concrete.E_b", "[40000000000.0]"),
    case("type-cells-float", setv("lattice.cells", [8.5, 4]), "lattice.cells", "8.5"),
    case("type-cells-bool", setv("lattice.cells", [True, 4]), "lattice.cells", TRUE),
    case("type-cells-str", setv("lattice.cells", "8x4"), "lattice.cells", STR("8x4")),
    case("type-randomness-bool", setv("lattice.randomness", True), "lattice.randomness", TRUE),
    case("type-box-str", setv("geometry.box", "big"), "geometry.box", STR("big")),
    case("type-box-item", setv("geometry.box", [0.2, "a"]), "geometry.box", STR("a")),
    case("type-thickness-str", setv("geometry.thickness", "thin"), "geometry.thickness", STR("thin")),
    case("type-geometry-int", setv("geometry", 5), "geometry", "5"),
    case("type-concrete-str", setv("concrete", "C30"), "concrete", STR("C30")),
    case("type-max_events-float", setv("analysis.max_events", 2.5), "analysis.max_events", "2.5"),
    case("type-stop_force_drop-bool", setv("analysis.stop_force_drop", True),
         "analysis.stop_force_drop", TRUE),
    case("type-criterion-int", setv("analysis.criterion", 1), "analysis.criterion", "1"),
    case("type-vtu-int", setv("output.vtu", 1), "output.vtu", "1"),
    case("type-every-str", setv("output.every", "often"), "output.every", STR("often")),
    case("type-support-int", setv("support", 5), "support", "5"),
    case("type-support-item", setv("support", [5]), "support[0]", "5"),
    case("type-fix-str", setv("support[0].fix", "ux"), "support[0].fix", STR("ux")),
    case("type-region-int", setv("support[0].region", 5), "support[0].region", "5"),
    case("type-displacement-float", setv("load[0].displacement", 1e-5), "load[0].displacement",
         "1e-05"),
    case("type-displacement-value", setv("load[0].displacement", {"ux": "a"}),
         "load[0].displacement.ux", STR("a")),
    case("type-rebar-steel", with_rebar(steel="yes"), "rebar[0].steel", STR("yes")),
    case("type-rebar-link-int", with_rebar(link=1), "rebar[0].link", "1"),
    case("range-rebar-link", with_rebar(link="glued"), "rebar[0].link", STR("glued")),
    case("range-rebar-link-no-steel", with_rebar(link="parallel", steel=False), "rebar[0].link",
         STR("parallel")),
    case("type-rebar-points-str", with_rebar(points=[[0.0, "a"], [0.2, 0.05]]), "rebar[0].points",
         STR("a")),
    # ---- out of range
    case("range-dim-4", setv("dim", 4), "dim", "4"),
    case("range-dim-1", setv("dim", 1), "dim", "1"),
    case("range-name-empty", setv("name", ""), "name", ("''", '""')),
    case("range-name-slash", setv("name", "a/b"), "name", STR("a/b")),
    case("range-seed-negative", setv("seed", -1), "seed", "-1"),
    case("range-E_b-negative", setv("concrete.E_b", -3), "concrete.E_b", "-3"),
    case("range-E_b-zero", setv("concrete.E_b", 0), "concrete.E_b", "0"),
    case("range-E_b-nan", setv("concrete.E_b", float("nan")), "concrete.E_b", "nan"),
    case("range-E_b-inf", setv("concrete.E_b", float("inf")), "concrete.E_b", "inf"),
    case("range-alpha-zero", setv("concrete.alpha", 0), "concrete.alpha", "0"),
    case("range-eps_cr-negative", setv("concrete.eps_cr", -1e-4), "concrete.eps_cr", "-0.0001"),
    case("range-theta_cr-zero", setv("concrete.theta_cr", 0.0), "concrete.theta_cr", "0.0"),
    case("range-nu_b", setv("concrete.nu_b", 0.5), "concrete.nu_b", "0.5"),
    case("range-randomness-high", setv("lattice.randomness", 1.5), "lattice.randomness", "1.5"),
    case("range-randomness-low", setv("lattice.randomness", -0.1), "lattice.randomness", "-0.1"),
    case("range-cells-zero", setv("lattice.cells", [0, 4]), "lattice.cells", "[0, 4]"),
    case("range-cells-negative", setv("lattice.cells", [8, -4]), "lattice.cells", "-4"),
    case("range-cells-too-many", setv("lattice.cells", [4000, 4000]), "lattice.cells",
         "[4000, 4000]"),
    case("range-cells-overflow", setv("lattice.cells", [2**32, 2**32]), "lattice.cells",
         str(2**32)),
    case("range-cells-slivers", setv("lattice.cells", [40, 1]), "lattice.cells", "[40, 1]",
         "0.005 x 0.1 m, 20:1"),
    case("range-cells-flat-box", setv("geometry.box", [1e4, 1e-4]), "lattice.cells", "[8, 4]",
         "5e+07:1"),
    case("range-thickness-zero", setv("geometry.thickness", 0), "geometry.thickness", "0"),
    case("range-max_events-zero", setv("analysis.max_events", 0), "analysis.max_events", "0"),
    case("range-max_events-negative", setv("analysis.max_events", -5), "analysis.max_events", "-5"),
    case("range-stop_force_drop-high", setv("analysis.stop_force_drop", 1.5),
         "analysis.stop_force_drop", "1.5"),
    case("range-stop_force_drop-zero", setv("analysis.stop_force_drop", 0),
         "analysis.stop_force_drop", "0"),
    case("range-criterion", setv("analysis.criterion", "foo"), "analysis.criterion", STR("foo")),
    case("range-kind", setv("analysis.kind", "bar"), "analysis.kind", STR("bar")),
    case("range-every-zero", setv("output.every", 0), "output.every", "0"),
    case("range-rebar-diameter", with_rebar(diameter=0.0), "rebar[0].diameter", "0.0"),
    case("range-rebar-E", with_rebar(E=-200e9), "rebar[0].E", "-200000000000.0"),
    # ---- unknown keys
    case("unknown-top", setv("foo", 1), "foo", "1"),
    case("unknown-top-table", setv("analyses", {"max_events": 5}), "analyses", "max_events"),
    case("unknown-concrete.Eb", setv("concrete.Eb", 40e9), "concrete.Eb", "40000000000.0"),
    case("unknown-lattice.cell", setv("lattice.cell", [8, 4]), "lattice.cell", "[8, 4]"),
    case("unknown-geometry", setv("geometry.boxx", [0.2, 0.1]), "geometry.boxx", "[0.2, 0.1]"),
    case("unknown-analysis", setv("analysis.max_event", 5), "analysis.max_event", "5"),
    case("unknown-output", setv("output.png", True), "output.png", TRUE),
    case("unknown-support", setv("support[0].fixed", ["uy"]), "support[0].fixed", "uy"),
    case("unknown-load", setv("load[0].factor", 2), "load[0].factor", "2"),
    case("unknown-rebar", with_rebar(diam=0.01), "rebar[0].diam", "0.01"),
    case("unknown-dof-in-displacement", setv("load[0].displacement", {"uz": 1e-5}),
         "load[0].displacement.uz", "1e-05"),
    case("unknown-key-with-newline", setv("bad\nkey", 1), None, "1"),
    # ---- lists of the wrong length, bad lengths
    case("length-cells-1", setv("lattice.cells", [8]), "lattice.cells", "[8]"),
    case("length-cells-3", setv("lattice.cells", [8, 4, 2]), "lattice.cells", "[8, 4, 2]"),
    case("length-box-1", setv("geometry.box", [0.2]), "geometry.box", "[0.2]"),
    case("length-box-3", setv("geometry.box", [0.2, 0.1, 0.1]), "geometry.box", "[0.2, 0.1, 0.1]"),
    case("box-negative", setv("geometry.box", [-0.2, 0.1]), "geometry.box", "-0.2"),
    case("box-zero", setv("geometry.box", [0.2, 0.0]), "geometry.box", "[0.2, 0.0]"),
    case("box-inf", setv("geometry.box", [0.2, float("inf")]), "geometry.box", "inf"),
    case("dim-3-with-2d-box", setv("dim", 3), "geometry.box", "[0.2, 0.1]"),
    # ---- files
    case("mesh-missing-file", as_3d_mesh("nope.stl"), "geometry.mesh", "nope.stl"),
    case("mesh-in-2d", setv("geometry", {"mesh": "nope.stl"}), "geometry.mesh", "nope.stl"),
    case("mesh-and-box", both(as_3d_mesh("nope.stl"), setv("geometry.box", [0.2, 0.1, 0.1])),
         "geometry.mesh", "nope.stl"),
    case("mesh-type", as_3d_mesh(5), "geometry.mesh", "5"),
    case("thickness-in-3d", both(setv("dim", 3), setv("geometry", {"box": [0.2, 0.1, 0.1],
                                                                   "thickness": 0.1}),
                                 setv("lattice.cells", [4, 2, 2]),
                                 setv("support[1].region", {"point": [0.0, 0.0, 0.0]})),
         "geometry.thickness", "0.1"),
    # ---- rebars
    case("rebar-outside", with_rebar(points=[[0.0, 0.05], [0.3, 0.05]]), "rebar[0].points", "0.3"),
    case("rebar-below", with_rebar(points=[[0.0, -0.01], [0.2, -0.01]]), "rebar[0].points", "-0.01"),
    case("rebar-one-point", with_rebar(points=[[0.0, 0.05]]), "rebar[0].points", "[[0.0, 0.05]]"),
    case("rebar-no-point", with_rebar(points=[]), "rebar[0].points", "[]"),
    case("rebar-repeated-point", with_rebar(points=[[0.0, 0.05], [0.0, 0.05], [0.2, 0.05]]),
         "rebar[0].points", "0.05"),
    case("rebar-3d-points-in-2d", with_rebar(points=[[0.0, 0.05, 0.0], [0.2, 0.05, 0.0]]),
         "rebar[0].points", "[0.2, 0.05, 0.0]"),
    case("rebar-flat-list", with_rebar(points=[0.0, 0.05, 0.2, 0.05]), "rebar[0].points",
         "[0.0, 0.05, 0.2, 0.05]"),
    case("rebar-not-table", setv("rebar", [[0.0, 0.05]]), "rebar[0]", "[0.0, 0.05]"),
    # ---- regions
    case("region-unknown-face", setv("support[0].region", "w_min"), "support[0].region",
         STR("w_min")),
    case("region-z-face-in-2d", setv("load[0].region", "z_max"), "load[0].region", STR("z_max")),
    case("region-point-outside", setv("support[1].region", {"point": [0.5, 0.0]}),
         "support[1].region.point", "0.5"),
    case("region-point-3d-in-2d", setv("support[1].region", {"point": [0.0, 0.0, 0.0]}),
         "support[1].region.point", "[0.0, 0.0, 0.0]"),
    case("region-box-one-corner", setv("support[0].region", {"box": [[0.0, 0.0]]}),
         "support[0].region.box", "[[0.0, 0.0]]"),
    case("region-box-reversed", setv("support[0].region", {"box": [[0.1, 0.0], [0.0, 0.1]]}),
         "support[0].region.box", "[[0.1, 0.0], [0.0, 0.1]]"),
    case("region-table-unknown", setv("support[0].region", {"plane": "x"}), "support[0].region",
         "plane"),
    # ---- dofs
    case("fix-uz-in-2d", setv("support[0].fix", ["uz"]), "support[0].fix", "uz"),
    case("fix-rx-in-2d", setv("support[0].fix", ["rx"]), "support[0].fix", "rx"),
    case("fix-empty", setv("support[0].fix", []), "support[0].fix", "[]"),
    case("fix-repeated", setv("support[0].fix", ["ux", "ux"]), "support[0].fix", "ux"),
    case("fix-not-str", setv("support[0].fix", [1]), "support[0].fix", "[1]"),
    # ---- loads
    case("load-zero-displacement", setv("load[0].displacement", {"ux": 0.0}),
         "load[0].displacement", "0.0"),
    case("load-empty-displacement", setv("load[0].displacement", {}), "load[0].displacement", "{}"),
    case("load-nan-displacement", setv("load[0].displacement", {"ux": float("nan")}),
         "load[0].displacement.ux", "nan"),
    # ---- a strength test too small to be one: no free layer between the platens, one layer across
    case("uniaxial-2-cells-along", both(UNIAXIAL, setv("lattice.cells", [2, 4])), "lattice.cells",
         "[2, 4]"),
    case("uniaxial-1-cell-across", both(UNIAXIAL, setv("lattice.cells", [8, 1])), "lattice.cells",
         "[8, 1]"),
    case("uniaxial-y-1-cell-along", both(UNIAXIAL, setv("analysis.axis", "y"),
                                         setv("lattice.cells", [5, 1])), "lattice.cells", "[5, 1]"),
    # ---- a bar as thick as the member
    case("rebar-thicker-than-box", setv("rebar", [dict(REBAR, diameter=0.1)]), "rebar[0].diameter",
         "0.1"),
    case("rebar-yield-without-steel", setv("rebar", [dict(REBAR, steel=False, f_y=500e6)]),
         "rebar[0].f_y", "500000000.0"),
    # ---- an integer no float64 holds (TOML integers have no bound), in a float key, a list and
    # an inline table
    case("huge-int-float-key", setv("concrete.E_b", 10 ** 400), "concrete.E_b", "1000000000"),
    case("huge-int-in-box", setv("geometry.box", [10 ** 400, 0.1]), "geometry.box", "[1000000000"),
    case("huge-int-rebar-point", with_rebar(points=[[0.0, 0.05], [-10 ** 400, 0.05]]),
         "rebar[0].points", "-1000000000"),
    case("huge-int-displacement", setv("load[0].displacement", {"ux": 10 ** 400}),
         "load[0].displacement.ux", "1000000000"),
]


@pytest.mark.parametrize("mutation,key,values", SCENE_CASES)
def test_scene_error(tdem_main, tmp_path, mutation, key, values):
    scene = write_scene(tmp_path, scene_doc(mutation))
    out = tmp_path / "out"
    before = tree_state(tmp_path)
    rc, stdout, stderr = tdem_main(["run", scene, "-o", out])
    check_error(rc, stdout, stderr, file=scene, key=key, values=values)
    assert not out.exists()
    assert tree_state(tmp_path) == before


def test_a_mesh_that_is_a_folder_is_named_so(tdem_main, tmp_path):
    (tmp_path / "part.stl").mkdir()
    scene = write_scene(tmp_path, scene_doc(as_3d_mesh("part.stl")))
    rc, stdout, stderr = tdem_main(["run", scene, "-o", tmp_path / "out"])
    line = check_error(rc, stdout, stderr, file=scene, key="geometry.mesh", values=["part.stl"])
    assert "is a folder, not a file" in line and not (tmp_path / "out").exists()


def test_scene_file_missing(tdem_main, tmp_path):
    scene = tmp_path / "nope.toml"
    rc, stdout, stderr = tdem_main(["run", scene, "-o", tmp_path / "out"])
    check_error(rc, stdout, stderr, file=scene)
    assert not (tmp_path / "out").exists()


def test_scene_file_is_a_folder(tdem_main, tmp_path):
    folder = tmp_path / "scene.toml"
    folder.mkdir()
    rc, stdout, stderr = tdem_main(["run", folder, "-o", tmp_path / "out"])
    check_error(rc, stdout, stderr, file=folder)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("text", [
    pytest.param('name = "x"\ndim = \n', id="missing-value"),
    pytest.param('name = "x"\n[concrete\nE_b = 1\n', id="broken-header"),
    pytest.param('name = "x"\nname = "y"\n', id="duplicate-key"),
    pytest.param(b'name = "\xff"\n', id="not-utf8"),
])
def test_invalid_toml(tdem_main, tmp_path, text):
    scene = tmp_path / "scene.toml"
    scene.write_bytes(text if isinstance(text, bytes) else text.encode())
    rc, stdout, stderr = tdem_main(["run", scene, "-o", tmp_path / "out"])
    check_error(rc, stdout, stderr, file=scene)
    assert not (tmp_path / "out").exists()


def test_key_nested_too_deep(tdem_main, tmp_path):
    """A dotted key 100,000 levels deep (a 200 kB file; tomllib needed 24 GB for it) is refused
    unread, and one 1,500 levels deep too."""
    base = write_scene(tmp_path, BASE).read_text()
    for depth in (1_500, 100_000):
        deep = tmp_path / f"deep{depth}.toml"
        deep.write_text("a" + ".b" * depth + " = 1\n" + base)
        rc, stdout, stderr = tdem_main(["run", deep, "-o", tmp_path / "out"])
        assert "64 levels" in check_error(rc, stdout, stderr, file=deep)
    assert not (tmp_path / "out").exists()


def test_value_nested_too_deep_for_repr():
    """An error naming a value nested deeper than repr can go (RecursionError) shows its first
    levels."""
    from tdem.errors import TdemError
    value = 1
    for _ in range(5_000):
        value = {"y": value}
    assert "got {'y': {'y': {'y': {'y': {...}}}}}" in str(TdemError("f.toml", "concrete.E_b", "must be a number", value))


def test_file_name_with_newline(tdem_main, tmp_path):
    scene = write_scene(tmp_path, scene_doc(setv("concrete.E_b", -3)), "bad\nname.toml")
    rc, stdout, stderr = tdem_main(["run", scene, "-o", tmp_path / "out"])
    check_error(rc, stdout, stderr, key="concrete.E_b", values=["-3"])


# --------------------------------------------------------------------------- command line (in-process)
CLI_CASES = [
    pytest.param(["run", "{scene}", "-o", "{out}", "--arch", "tpu"], "--arch", ["tpu"], id="arch-tpu"),
    pytest.param(["run", "{scene}", "-o", "{out}", "--max-events", "0"], "--max-events", ["0"],
                 id="max-events-0"),
    pytest.param(["run", "{scene}", "-o", "{out}", "--max-events", "-3"], "--max-events", ["-3"],
                 id="max-events-negative"),
    pytest.param(["run", "{scene}", "-o", "{out}", "--max-events", "x"], "--max-events", ["x"],
                 id="max-events-x"),
    pytest.param(["run", "{scene}", "-o", "{out}", "--bogus"], "--bogus", [], id="unknown-option"),
    pytest.param(["run"], "scene", [], id="run-without-scene"),
    pytest.param(["run", "-o", "{out}"], "scene", [], id="run-without-scene-with-out"),
    pytest.param(["frobnicate"], "frobnicate", [], id="unknown-command"),
    pytest.param(["calibrate", "--dim", "5", "--E", "30e9", "--nu", "0.2"], "--dim", ["5"],
                 id="calibrate-dim-5"),
    pytest.param(["calibrate", "--dim", "two", "--E", "30e9", "--nu", "0.2"], "--dim", ["two"],
                 id="calibrate-dim-two"),
    pytest.param(["calibrate", "--dim", "2", "--E", "-1", "--nu", "0.2"], "--E", ["-1"],
                 id="calibrate-E-negative"),
    pytest.param(["calibrate", "--dim", "2", "--E", "x", "--nu", "0.2"], "--E", ["x"],
                 id="calibrate-E-x"),
    pytest.param(["calibrate", "--dim", "2", "--E", "inf", "--nu", "0.2"], "--E", ["inf"],
                 id="calibrate-E-inf"),
    pytest.param(["calibrate", "--dim", "2", "--E", "30e9", "--nu", "0.7"], "--nu", ["0.7"],
                 id="calibrate-nu-high"),
    pytest.param(["calibrate", "--dim", "2", "--E", "30e9", "--nu", "nan"], "--nu", ["nan"],
                 id="calibrate-nu-nan"),
    pytest.param(["calibrate", "--dim", "2", "--E", "30e9"], "--nu", [], id="calibrate-no-nu"),
    pytest.param(["calibrate", "--dim", "2", "--E", "30e9", "--nu", "0.2", "--cells", "0"],
                 "--cells", ["0"], id="calibrate-cells-0"),
    pytest.param(["calibrate", "--dim", "2", "--E", "30e9", "--nu", "0.2", "--seed", "-1"],
                 "--seed", ["-1"], id="calibrate-seed-negative"),
    pytest.param(["run", "{scene}", "-o", "{out}", "--max-events", "\u0661\u0662"], "--max-events",
                 ["\u0661\u0662"], id="max-events-arabic-digits"),
    pytest.param(["run", "{scene}", "-o", ""], "-o", [], id="run-out-empty"),
    pytest.param(["sweep", "{scene}", "--seeds", "99999999999999999999", "-o", "{out}"], "--seeds",
                 ["99999999999999999999"], id="sweep-seed-too-large"),
    pytest.param(["sweep", "{scene}", "--seeds", "0-100000000", "-o", "{out}"], "--seeds",
                 ["0-100000000"], id="sweep-too-many-seeds"),
    pytest.param(["calibrate", "--dim", "2", "--E", "30e9", "--nu", "0.2", "-o", "{out}.toml"], "-o",
                 ["{out}.toml"], id="calibrate-out-without-strengths"),
    pytest.param(["calibrate", "--dim", "2", "--E", "30e9", "--nu", "0.2", "--ft", "3e6", "--fc", "3e7",
                  "-o", "{tmp}"], "-o", ["{tmp}"], id="calibrate-out-is-a-folder"),
    pytest.param(["calibrate", "--dim", "2", "--E", "30e9", "--nu", "0.2", "--cell", "-1"], "--cell",
                 ["-1"], id="calibrate-cell-negative"),
    pytest.param(["calibrate", "--dim", "2", "--E", "30e9", "--nu", "0.2", "--ft", "3e6", "--fc", "3e7",
                  "--cells", "1"], "--cells", ["1"], id="calibrate-strength-cells-1"),
    pytest.param(["sweep", "{scene}", "--seeds", "1", "--workers", "100000", "-o", "{out}"], "--workers",
                 ["100000"], id="sweep-workers-100000"),
    pytest.param(["render", "/nonexistent"], None, ["/nonexistent"], id="render-nonexistent"),
    pytest.param(["render", "{out}", "--event", "-1"], "--event", ["-1"], id="render-event-negative"),
]


@pytest.mark.parametrize("argv,key,values", CLI_CASES)
def test_command_line_error(tdem_main, tmp_path, argv, key, values):
    scene = write_scene(tmp_path, BASE)
    out = tmp_path / "out"
    before = tree_state(tmp_path)
    argv = [a.format(scene=scene, out=out, tmp=tmp_path) for a in argv]
    values = [v.format(out=out, tmp=tmp_path) for v in values]
    rc, stdout, stderr = tdem_main(argv)
    check_error(rc, stdout, stderr, key=key, values=values, dotted=False)
    assert not out.exists()
    assert tree_state(tmp_path) == before


# --------------------------------------------------------------------------- the real executable
@pytest.mark.parametrize("mutation,key,values", [
    case("E_b-negative", setv("concrete.E_b", -3), "concrete.E_b", "-3"),
    case("missing-name", drop("name"), "name"),
    case("unknown-concrete.Eb", setv("concrete.Eb", 1.0), "concrete.Eb", "1.0"),
    case("dim-str", setv("dim", "2"), "dim", STR("2")),
])
def test_exe_scene_error(tmp_path, mutation, key, values):
    scene = write_scene(tmp_path, scene_doc(mutation))
    out = tmp_path / "out"
    rc, stdout, stderr = run_tdem(["run", scene, "-o", out])
    check_error(rc, stdout, stderr, file=scene, key=key, values=values)
    assert not out.exists()


def test_exe_relative_scene_path(tmp_path):
    """The message names the scene as the user wrote it (here relative to the cwd)."""
    scene = write_scene(tmp_path, scene_doc(setv("lattice.cells", [8.5, 4])))
    rel = os.path.relpath(scene, ROOT)
    rc, stdout, stderr = run_tdem(["run", rel, "-o", tmp_path / "out"])
    line = check_error(rc, stdout, stderr, file=rel, key="lattice.cells", values=["8.5"])
    assert line.startswith(f"error: {rel}: "), line


def test_exe_missing_scene_and_invalid_toml(tmp_path):
    missing = tmp_path / "nope.toml"
    rc, stdout, stderr = run_tdem(["run", missing, "-o", tmp_path / "out"])
    check_error(rc, stdout, stderr, file=missing)
    broken = tmp_path / "broken.toml"
    broken.write_text('name = "x"\n[concrete\n')
    rc, stdout, stderr = run_tdem(["run", broken, "-o", tmp_path / "out"])
    check_error(rc, stdout, stderr, file=broken)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv,key,values", [
    pytest.param(["run", "{scene}", "-o", "{out}", "--arch", "tpu"], "--arch", ["tpu"], id="arch-tpu"),
    pytest.param(["run"], "scene", [], id="run-without-scene"),
    pytest.param(["calibrate", "--dim", "2", "--E", "-1", "--nu", "0.2"], "--E", ["-1"],
                 id="calibrate-E-negative"),
])
def test_exe_command_line_error(tmp_path, argv, key, values):
    scene = write_scene(tmp_path, BASE)
    out = tmp_path / "out"
    rc, stdout, stderr = run_tdem([a.format(scene=scene, out=out) for a in argv])
    check_error(rc, stdout, stderr, key=key, values=values, dotted=False)
    assert not out.exists()


# ---- errors found after ti.init, once the solid and the lattice exist: subprocess only
@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    """closed.stl (watertight box), open.stl (two triangles missing), garbage.stl (text)."""
    import trimesh
    folder = tmp_path_factory.mktemp("meshes")
    box = trimesh.creation.box(extents=[0.2, 0.1, 0.1])
    box.apply_translation([0.1, 0.05, 0.05])
    box.export(folder / "closed.stl")
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-2], process=False)
    assert not open_box.is_watertight
    open_box.export(folder / "open.stl")
    (folder / "garbage.stl").write_text("this is not an STL file\n")
    second = box.copy()
    second.apply_translation([0.3, 0.0, 0.0])
    trimesh.util.concatenate([box, second]).export(folder / "two.stl")   # two solids, 0.1 m apart
    for name, shift in (("overlapping", 0.1), ("touching", 0.2)):   # parts without a union
        part = box.copy()
        part.apply_translation([shift, 0.0, 0.0])
        trimesh.util.concatenate([box, part]).export(folder / f"{name}.stl")
    cavity = trimesh.creation.box(extents=[0.1, 0.04, 0.04])
    cavity.apply_translation([0.1, 0.05, 0.05])
    cavity.invert()                                                      # inward: a void
    trimesh.util.concatenate([box, cavity]).export(folder / "hollow.stl")
    inverted = box.copy()
    inverted.invert()
    inverted.export(folder / "inverted.stl")                             # faces inward
    huge = box.copy()
    huge.apply_scale(1e6)
    huge.export(folder / "huge.stl")                                     # 200 km long
    return folder


def _populated_out(folder: Path) -> Path:
    """An OUT folder from an earlier tdem run (its marker, stale snapshots/ and renders/)."""
    out = folder / "out"
    (out / "snapshots").mkdir(parents=True)
    (out / "renders").mkdir()
    (out / ".tdem-run.json").write_text('{"tdem": "run folder", "scene": "errors-base", '
                                        '"finished": false}\n')
    (out / "summary.json").write_text('{"scene": "earlier"}\n')
    (out / "snapshots" / "snapshot_0000001.npz").write_bytes(b"old")
    (out / "renders" / "crack.png").write_bytes(b"old")
    return out


@pytest.mark.parametrize("mesh", ["open.stl", "garbage.stl"])
def test_exe_mesh_not_a_watertight_solid(meshes, tmp_path, mesh):
    scene = write_scene(meshes, scene_doc(as_3d_mesh(mesh)), f"scene_{tmp_path.name}.toml")
    out = tmp_path / "out"
    rc, stdout, stderr = run_tdem(["run", scene, "-o", out])
    check_error(rc, stdout, stderr, file=scene, key="geometry.mesh", values=[mesh])
    assert not out.exists()


def test_exe_mesh_whose_faces_point_inward(meshes, tmp_path):
    """A closed box whose faces all point inward (a negative volume): named so, not as an open
    surface."""
    scene = write_scene(meshes, scene_doc(as_3d_mesh("inverted.stl")), f"scene_{tmp_path.name}.toml")
    out = tmp_path / "out"
    rc, stdout, stderr = run_tdem(["run", scene, "-o", out])
    line = check_error(rc, stdout, stderr, file=scene, key="geometry.mesh", values=["inverted.stl"])
    assert "faces point inward" in line and "-0.002 m^3" in line and not out.exists()


@pytest.mark.parametrize("mesh", ["overlapping.stl", "touching.stl"])
def test_exe_mesh_of_parts_without_a_union(meshes, tmp_path, mesh):
    """Two boxes in one file, overlapping by half (watertight, with a positive volume) or
    touching face to face (its edges there of four faces), but the lattice would be cut at the surfaces inside the material (the
    overlapping pair ran with a peak 40 x below the bar's): refused, naming the file."""
    scene = write_scene(meshes, scene_doc(as_3d_mesh(mesh)), f"scene_{tmp_path.name}.toml")
    out = tmp_path / "out"
    rc, stdout, stderr = run_tdem(["run", scene, "-o", out])
    line = check_error(rc, stdout, stderr, file=scene, key="geometry.mesh", values=[mesh])
    # touching faces share their vertices once the STL is read: edges of four faces
    assert ("overlap or touch" if mesh == "overlapping.stl" else "more than two faces") in line
    assert "without a union" in line and not out.exists()


def test_exe_composite_bars_on_a_solid_without_end_layers(tmp_path):
    """A triangle's outline: its lattice has no two end layers of cells along the bar for the
    composite correction's tension test, which cannot converge; refused naming the bar's link
    (the same scene with link = "replace" runs)."""
    doc = scene_doc(setv("geometry.polygon", [[0, 0], [1, 0], [0.5, 0.2]]))
    del doc["geometry"]["box"]
    doc["lattice"]["cells"] = [20, 4]
    doc["rebar"] = [dict(REBAR, points=[[0.2, 0.03], [0.8, 0.03]], link="composite")]
    doc["support"] = [{"region": {"point": [0.02, 0.0]}, "fix": ["ux", "uy"]},
                      {"region": {"point": [0.98, 0.0]}, "fix": ["uy"]}]
    doc["load"] = [{"region": {"point": [0.5, 0.19]}, "displacement": {"uy": -1e-4}}]
    scene = write_scene(tmp_path, doc)
    out = tmp_path / "out"
    rc, stdout, stderr = run_tdem(["run", scene, "-o", out])
    line = check_error(rc, stdout, stderr, file=scene, key="rebar[0].link", values=["composite"])
    assert "remeshing correction" in line and not out.exists()


def test_exe_a_late_error_with_composite_bars_names_the_file(tmp_path):
    """Composite bars' correction builds its own models of the lattice; an error found there
    (a fracture energy below the brittle beams') names the scene file as any other does."""
    doc = scene_doc(setv("concrete.G_F", 1.0))
    doc["rebar"] = [dict(REBAR, link="composite")]
    scene = write_scene(tmp_path, doc)
    out = tmp_path / "out"
    rc, stdout, stderr = run_tdem(["run", scene, "-o", out])
    check_error(rc, stdout, stderr, file=scene, key="concrete.G_F", values=["1.0"])
    assert not out.exists()


def test_mesh_bodies_apart_or_a_cavity_are_one_solid(meshes):
    """Closed surfaces apart, or a cavity's inward surface inside a solid's, are no overlap."""
    import trimesh
    from tdem.geometry import overlapping_bodies
    assert overlapping_bodies(trimesh.load(meshes / "two.stl")) is None
    hollow = trimesh.load(meshes / "hollow.stl")
    assert hollow.is_watertight and hollow.volume == pytest.approx(0.002 - 0.00016)
    assert overlapping_bodies(hollow) is None
    assert overlapping_bodies(trimesh.load(meshes / "closed.stl")) is None
    assert overlapping_bodies(trimesh.load(meshes / "overlapping.stl")) == (0, 1, 2)


def test_a_load_on_every_particle_is_refused(tdem_main, tmp_path):
    """A load region that holds the whole lattice moves it as a rigid body: refused (exit 2,
    naming the region), not reported as supports that barely hold the specimen."""
    doc = scene_doc(setv("load[0].region", {"box": [[-1.0, -1.0], [1.0, 1.0]]}))
    scene = write_scene(tmp_path, doc)
    rc, stdout, stderr = run_tdem(["run", scene, "-o", tmp_path / "out"])
    line = check_error(rc, stdout, stderr, file=scene, key="load[0].region")
    assert "selects every particle" in line and not (tmp_path / "out").exists()


def test_exe_separate_solid_held_by_the_load_only(meshes, tmp_path):
    """Two solids in one mesh: the supports hold the first, the load (ux on x_max) the second,
    which can still move sideways: a rigid-body mode, refused before any solve."""
    doc = scene_doc(as_3d_mesh("two.stl"), setv("lattice.cells", [10, 2, 2]))
    scene = write_scene(meshes, doc, f"scene_{tmp_path.name}.toml")
    out = tmp_path / "out"
    rc, stdout, stderr = run_tdem(["run", scene, "-o", out])
    line = check_error(rc, stdout, stderr, file=scene, key="support", values=["particles"])
    assert "rigid motion" in line and "the lattice falls into 2 pieces" in line, line
    assert not out.exists()


@pytest.mark.parametrize("mesh,mutation,key,value", [
    ("closed.stl", setv("support[0].region", {"point": [5.0, 5.0, 5.0]}), "support[0].region.point",
     "5.0"),
    ("huge.stl", lambda doc: None, "geometry.mesh", "200000.0"),
    ("closed.stl", setv("rebar", [{"points": [[0.0, 0.05, 0.05], [0.2, 0.05, 0.05]], "diameter": 0.12}]),
     "rebar[0].diameter", "0.12"),
])
def test_exe_mesh_solid_bounds(meshes, tmp_path, mesh, mutation, key, value):
    """A point region outside the mesh solid's bounds, and a solid out of the length range a box
    may have, are refused as for a box."""
    scene = write_scene(meshes, scene_doc(as_3d_mesh(mesh), mutation), f"scene_{tmp_path.name}.toml")
    out = tmp_path / "out"
    rc, stdout, stderr = run_tdem(["run", scene, "-o", out])
    check_error(rc, stdout, stderr, file=scene, key=key, values=[value])
    assert not out.exists()


def test_exe_sweep_of_a_scene_refused_for_every_seed(tmp_path):
    """A support region that selects no particle is found once a seed's lattice exists: the
    sweep exits 2 with that one line and leaves no sweep folder."""
    scene = write_scene(tmp_path, scene_doc(setv("support[1].region", {"box": [[1.0, 1.0], [2.0, 2.0]]})))
    out = tmp_path / "sweep"
    rc, stdout, stderr = run_tdem(["sweep", scene, "--seeds", "1,2", "-o", out, "--workers", "1"],
                                  timeout=300)
    line = check_error(rc, stdout, stderr, file=scene, key="support[1].region")
    assert "selects no particle" in line
    assert not out.exists()


def test_exe_sweep_with_some_seeds_refused(tmp_path):
    """scenes/plate2d.toml at 20 x 10 cells with a 6 mm support box: seed 1's lattice has no nucleus in it, seeds
    2 and 3 have one. The sweep runs 2 and 3, names seed 1's bad input and exits 2; a later
    sweep of seed 4 alone (refused too) leaves the folder's earlier sweep.csv as it was."""
    text = (ROOT / "scenes" / "plate2d.toml").read_text()
    assert text.count("region = { point = [0.0, 0.0] }") == 1 and text.count("cells = [40, 20]") == 1
    scene = tmp_path / "tiny.toml"
    scene.write_text(text.replace("region = { point = [0.0, 0.0] }",
                                  "region = { box = [[0.0, 0.0], [0.006, 0.006]] }")
                     .replace("cells = [40, 20]", "cells = [20, 10]"))
    out = tmp_path / "sweep"
    rc, stdout, stderr = run_tdem(["sweep", scene, "--seeds", "1-3", "-o", out, "--workers", "1"],
                                  timeout=300)
    assert rc == 2, stderr
    assert error_lines(stderr) == [f"error: seed 1: {scene}: support[1].region: selects no particle, "
                                   "got 'box [0.0, 0.0]..[0.006, 0.006]'"]
    assert [r.split(",")[0] for r in (out / "sweep.csv").read_text().splitlines()[1:]] == ["2", "3"]
    before = (out / "sweep.csv").read_bytes()
    rc, stdout, stderr = run_tdem(["sweep", scene, "--seeds", "4", "-o", out, "--workers", "1"],
                                  timeout=300)
    assert rc == 2 and len(error_lines(stderr)) == 1, stderr
    assert (out / "sweep.csv").read_bytes() == before


def test_exe_overwrite_keeps_the_users_files(tmp_path, tdem_cli):
    """--overwrite removes only the names tdem writes: a user's cracks_mine.png, particles_mine.vtu,
    extra.vtu and snapshot_backup.npz beside tdem's own stay. (`tdem` in this process: the files
    are the point, not the process.)"""
    scene = write_scene(tmp_path, scene_doc(setv("output", {"every": 2})))
    out = tmp_path / "out"
    assert tdem_cli(["run", scene, "-o", out])[0] == 0
    mine = [out / "renders" / "cracks_mine.png", out / "vtu" / "particles_mine.vtu",
            out / "vtu" / "extra.vtu", out / "snapshots" / "snapshot_backup.npz"]
    for f in mine:
        f.parent.mkdir(exist_ok=True)
        f.write_bytes(b"mine")
    stale = out / "snapshots" / "snapshot_0009999.npz"
    stale.write_bytes(b"old")
    rc, stdout, stderr = tdem_cli(["run", scene, "-o", out, "--overwrite"])
    assert rc == 0, stderr
    assert all(f.read_bytes() == b"mine" for f in mine)
    assert not stale.exists() and (out / "snapshots" / "snapshot_0000002.npz").is_file()
    rc, stdout, stderr = tdem_cli(["render", out])
    assert rc == 0, stderr


def test_exe_bare_tdem_leaves_another_scenes_run_alone(tmp_path):
    """`tdem` alone writes out/default/; a run of another scene there, killed before its first
    checkpoint, is refused (exit 2), not replaced."""
    out = tmp_path / "out" / "default"
    out.mkdir(parents=True)
    marker = '{"tdem": "run folder", "scene": "someone-else", "finished": false}\n'
    (out / ".tdem-run.json").write_text(marker)
    (out / "curve.csv").write_text("theirs\n")
    env = {k: v for k, v in os.environ.items() if k not in ("TDEM_DEBUG", "TDEM_LOG")}
    p = subprocess.run(TDEM, capture_output=True, text=True, cwd=tmp_path, env=dict(env, CI="1"),
                       timeout=120)
    check_error(p.returncode, p.stdout, p.stderr, key="-o", dotted=False)
    assert (out / "curve.csv").read_text() == "theirs\n"
    assert (out / ".tdem-run.json").read_text() == marker


def test_exe_render_output_and_busy_folder(tmp_path, tdem_cli):
    """render's -o must be a .png file; without -o a folder whose run is still writing is
    refused (its lock is held). (The run folder and the render that succeeds: `tdem` in this
    process.)"""
    import fcntl
    scene = write_scene(tmp_path, scene_doc(setv("output", {"every": 2, "vtu": False, "render": False})))
    out = tmp_path / "out"
    assert tdem_cli(["run", scene, "-o", out])[0] == 0
    for bad in (tmp_path, tmp_path / "x.jpg"):
        rc, stdout, stderr = run_tdem(["render", out, "-o", bad])
        check_error(rc, stdout, stderr, key="-o", values=[str(bad)], dotted=False)
    assert not (tmp_path / "x.jpg").exists()
    with open(out / ".tdem.lock", "w") as lock:
        lock.write("12345\n")
        lock.flush()
        fcntl.flock(lock, fcntl.LOCK_EX)
        rc, stdout, stderr = run_tdem(["render", out])
        assert "is writing into this folder" in check_error(rc, stdout, stderr, key="OUT", dotted=False)
        rc, stdout, stderr = tdem_cli(["render", out, "-o", tmp_path / "elsewhere.png"])
        assert rc == 0 and (tmp_path / "elsewhere.png").stat().st_size > 1000, stderr


def test_exe_rebar_outside_mesh_solid(meshes, tmp_path):
    doc = scene_doc(as_3d_mesh("closed.stl", rebar=[
        {"points": [[0.0, 0.05, 0.05], [0.3, 0.05, 0.05]], "diameter": 0.01}]))
    scene = write_scene(meshes, doc, f"scene_{tmp_path.name}.toml")
    out = tmp_path / "out"
    rc, stdout, stderr = run_tdem(["run", scene, "-o", out])
    check_error(rc, stdout, stderr, file=scene, key="rebar[0].points", values=["0.3"])
    assert not out.exists()


def test_exe_rebar_from_face_to_face_of_a_mesh_solid(meshes, tmp_path, tdem_cli):
    """A bar from one end face of the mesh solid to the other lies in it, as in the same box
    (the mesh's point test alone calls its end points outside). (`tdem` in this process.)"""
    bar = {"points": [[0.0, 0.05, 0.05], [0.2, 0.05, 0.05]], "diameter": 0.01}
    doc = scene_doc(as_3d_mesh("closed.stl", rebar=[bar]))
    scene = write_scene(meshes, doc, f"scene_{tmp_path.name}.toml")
    rc, stdout, stderr = tdem_cli(["run", scene, "-o", tmp_path / "out"])
    assert rc == 0 and error_lines(stderr) == [], stderr
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["steel_beams"] >= 3


def test_exe_rigid_body_mode(tmp_path):
    """Only x_min ux is fixed (the load holds x_max ux): the y translation is free."""
    scene = write_scene(tmp_path, scene_doc(drop("support[1]")))
    out = _populated_out(tmp_path)
    before = tree_state(out)
    rc, stdout, stderr = run_tdem(["run", scene, "-o", out, "--overwrite"])
    check_error(rc, stdout, stderr, file=scene, key="support", values=["x_min", "ux"])
    assert tree_state(out) == before, "a rejected scene changed the existing OUT folder"


@pytest.mark.parametrize("mutation,key,values", [
    case("region-selects-nothing",
         setv("support[0].region", {"box": [[0.1001, 0.0501], [0.1002, 0.0502]]}),
         "support[0].region", "0.1001"),
    case("load-clashes-with-support", setv("support[0].region", "x_max"), "load[0]", "1e-05"),
])
def test_exe_region_errors(tmp_path, mutation, key, values):
    scene = write_scene(tmp_path, scene_doc(mutation))
    out = tmp_path / "out"
    rc, stdout, stderr = run_tdem(["run", scene, "-o", out])
    check_error(rc, stdout, stderr, file=scene, key=key, values=values)
    assert not out.exists()


def test_exe_resume_without_checkpoint(tmp_path, tdem_cli):
    """A run of this scene killed before its first checkpoint, or before it made its folder,
    resumes from the start: the result is a fresh run's, tdem's stale files go, the user's
    stay."""
    scene = write_scene(tmp_path, BASE)
    out = _populated_out(tmp_path)
    rc, stdout, stderr = run_tdem(["run", scene, "-o", out, "--resume"])
    assert rc == 0 and error_lines(stderr) == [], stderr
    fresh = tmp_path / "fresh"                 # the reference: a plain run, in this process
    run_scene(load_scene(scene), fresh)
    assert (out / "curve.csv").read_bytes() == (fresh / "curve.csv").read_bytes()
    assert not (out / "snapshots" / "snapshot_0000001.npz").exists()
    assert (out / "renders" / "crack.png").read_bytes() == b"old"
    missing = tmp_path / "never"           # killed before it made its folder
    rc, stdout, stderr = tdem_cli(["run", scene, "-o", missing, "--resume"])
    assert rc == 0 and (missing / "curve.csv").read_bytes() == (fresh / "curve.csv").read_bytes()


# ---- sanity: the inputs the error cases start from do run
def test_exe_valid_scene_runs(tmp_path):
    scene = write_scene(tmp_path, BASE)
    out = tmp_path / "out"
    rc, stdout, stderr = run_tdem(["run", scene, "-o", out])
    assert rc == 0, stderr
    assert error_lines(stderr) == [], stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scene"] == BASE["name"] and 1 <= summary["events"] <= 5


def test_exe_valid_mesh_scene_runs(meshes, tmp_path):
    scene = write_scene(meshes, scene_doc(as_3d_mesh("closed.stl")), f"scene_{tmp_path.name}.toml")
    out = tmp_path / "out"
    rc, stdout, stderr = run_tdem(["run", scene, "-o", out])
    assert rc == 0, stderr
    assert json.loads((out / "summary.json").read_text())["dim"] == 3
