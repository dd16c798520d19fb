"""TOML scene -> frozen Scene dataclasses; every error names the file, the key path and the value."""
from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import TdemError

DOF_NAMES = {2: ("ux", "uy", "rz"), 3: ("ux", "uy", "uz", "rx", "ry", "rz")}
FACES = ("x_min", "x_max", "y_min", "y_max", "z_min", "z_max")


@dataclass(frozen=True)
class Region:
    """A named set of particles: a face layer, a box, or the particle nearest to a point."""

    kind: str                      # "face" | "box" | "point"
    face: str = ""                 # x_min ... z_max
    lo: tuple[float, ...] = ()
    hi: tuple[float, ...] = ()
    point: tuple[float, ...] = ()
    key: str = ""                  # scene key path, for messages

    def describe(self) -> str:
        if self.kind == "face":
            return self.face
        if self.kind == "box":
            return f"box {list(self.lo)}..{list(self.hi)}"
        return f"point {list(self.point)}"


@dataclass(frozen=True)
class Geometry:
    box: tuple[float, ...] | None
    mesh: Path | None
    thickness: float


@dataclass(frozen=True)
class LatticeSpec:
    cells: tuple[int, ...]
    randomness: float


@dataclass(frozen=True)
class Concrete:
    E_b: float
    alpha: float
    eps_cr: float
    theta_cr: float
    nu_b: float


LINKS = ("replace", "parallel")


@dataclass(frozen=True)
class Rebar:
    points: np.ndarray = field(repr=False)   # (M, dim) polyline vertices, m
    diameter: float
    E: float
    theta_cr_interface: float
    steel: bool
    key: str
    link: str = "replace"     # "replace" (MODEL.md section 6) or "parallel" (concrete link kept)


@dataclass(frozen=True)
class Support:
    region: Region
    fix: tuple[str, ...]


@dataclass(frozen=True)
class Load:
    region: Region
    displacement: tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class Analysis:
    kind: str
    max_events: int
    stop_force_drop: float | None
    stop_displacement: float | None
    criterion: str
    residual_tol: float
    refactor_every: int
    batch_tolerance: float


@dataclass(frozen=True)
class Output:
    every: int
    vtu: bool
    render: bool


@dataclass(frozen=True)
class Scene:
    name: str
    dim: int
    seed: int
    path: Path
    geometry: Geometry
    lattice: LatticeSpec
    concrete: Concrete
    rebars: tuple[Rebar, ...]
    supports: tuple[Support, ...]
    loads: tuple[Load, ...]
    analysis: Analysis
    output: Output
    digest: str                    # sha256 of the scene's bytes: checkpoints are bound to it


class _Reader:
    """Typed access to one TOML table that remembers which keys were read."""

    def __init__(self, file: str, table: dict, prefix: str):
        self.file, self.table, self.prefix, self.used = file, table, prefix, set()

    def key(self, name: str) -> str:
        return f"{self.prefix}{name}"

    def fail(self, name: str, message: str, value: object = None, has_value: bool = True):
        raise TdemError(self.file, self.key(name), message, value, has_value)

    def get(self, name, kind, default=..., check=None, message=""):
        self.used.add(name)
        if name not in self.table:
            if default is ...:
                self.fail(name, "missing required key", has_value=False)
            return default
        value = self.table[name]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if kind is int and isinstance(value, bool) or not isinstance(value, kind):
            self.fail(name, f"must be {_kind_name(kind)}", value)
        if kind is float and not math.isfinite(value):
            self.fail(name, "must be finite", value)
        if check is not None and not check(value):
            self.fail(name, message, value)
        return value

    def positive(self, name, default=...):
        return self.get(name, float, default, lambda v: v > 0, "must be > 0")

    def table_of(self, name, default=...) -> "_Reader":
        value = self.get(name, dict, default)
        return _Reader(self.file, value if value is not None else {}, self.key(name) + ".")

    def vector(self, name, dim, check=None, message=""):
        value = self.get(name, list)
        if len(value) != dim or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                        for v in value):
            self.fail(name, f"must be a list of {dim} numbers", value)
        out = tuple(float(v) for v in value)
        if not all(math.isfinite(v) for v in out) or (check is not None and not check(out)):
            self.fail(name, message or "must be finite", value)
        return out

    def finish(self):
        for name in self.table:
            if name not in self.used:
                raise TdemError(self.file, self.key(name), "unknown key", self.table[name])


def _kind_name(kind) -> str:
    names = {float: "a number", int: "an integer", str: "a string", bool: "true or false",
             list: "a list", dict: "a table"}
    if isinstance(kind, tuple):
        return " or ".join(names[k] for k in kind)
    return names.get(kind, str(kind))


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file.

    Raises
    ------
    TdemError
        On a missing file, bad TOML, or any missing, mistyped, out-of-range or unknown key.
    """
    path = Path(path)
    file = str(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise TdemError(file, "", f"cannot read scene file ({exc.strerror})", has_value=False) from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise TdemError(file, "", f"not valid TOML ({exc})", has_value=False) from None
    return parse_scene(data, path, hashlib.sha256(raw).hexdigest())


def parse_scene(data: dict, path: Path, digest: str = "") -> Scene:
    """Validate a parsed TOML document; ``path`` locates relative files and names errors."""
    file = str(path)
    top = _Reader(file, data, "")
    name = top.get("name", str, check=lambda v: v.strip() != "" and "/" not in v,
                   message="must be a non-empty name without '/'")
    dim = top.get("dim", int, check=lambda v: v in (2, 3), message="must be 2 or 3")
    seed = top.get("seed", int, 0, lambda v: v >= 0, "must be >= 0")
    analysis = _analysis(top.table_of("analysis", {}))
    geometry = _geometry(top.table_of("geometry"), dim, path)
    lattice = _lattice(top.table_of("lattice"), dim)
    concrete = _concrete(top.table_of("concrete"))
    rebars = tuple(_rebar(_Reader(file, r, f"rebar[{i}]."), dim, concrete, path)
                   for i, r in enumerate(_array_of_tables(top, "rebar")))
    fracture = analysis.kind == "fracture"
    supports = tuple(_support(_Reader(file, s, f"support[{i}]."), dim)
                     for i, s in enumerate(_array_of_tables(top, "support")))
    loads = tuple(_load(_Reader(file, s, f"load[{i}]."), dim)
                  for i, s in enumerate(_array_of_tables(top, "load")))
    if fracture and not supports:
        top.fail("support", "kind = \"fracture\" needs at least one [[support]]", has_value=False)
    if fracture and not loads:
        top.fail("load", "kind = \"fracture\" needs at least one [[load]]", has_value=False)
    output = _output(top.table_of("output", {}))
    top.finish()
    _check_inside(file, geometry, rebars, supports, loads, dim)
    return Scene(name, dim, seed, path, geometry, lattice, concrete, rebars, supports, loads,
                 analysis, output, digest)


def _array_of_tables(top: _Reader, name: str) -> list:
    items = top.get(name, list, [])
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise TdemError(top.file, f"{name}[{i}]", "must be a table ([[" + name + "]])", item)
    return items


def _geometry(r: _Reader, dim: int, path: Path) -> Geometry:
    box = mesh = None
    if "mesh" in r.table:
        if dim != 3:
            r.fail("mesh", "a mesh solid needs dim = 3", r.table["mesh"])
        if "box" in r.table:
            r.fail("mesh", "give either box or mesh, not both", r.table["mesh"])
        rel = r.get("mesh", str)
        mesh = (path.parent / rel).resolve()
        if not mesh.is_file():
            r.fail("mesh", "file does not exist", rel)
    else:
        box = r.vector("box", dim, lambda v: all(x > 0 for x in v), "lengths must be > 0")
    thickness = r.positive("thickness", 1.0)
    if dim == 3 and "thickness" in r.table:
        r.fail("thickness", "thickness is for dim = 2 only", thickness)
    r.finish()
    return Geometry(box, mesh, thickness)


def _lattice(r: _Reader, dim: int) -> LatticeSpec:
    cells = r.get("cells", list)
    if len(cells) != dim or not all(isinstance(c, int) and not isinstance(c, bool) and c >= 1
                                    for c in cells):
        r.fail("cells", f"must be a list of {dim} integers >= 1", cells)
    if math.prod(cells) > 5_000_000:
        r.fail("cells", "more than 5,000,000 cells", cells)
    randomness = r.get("randomness", float, 1.0, lambda v: 0 <= v <= 1, "must be in [0, 1]")
    r.finish()
    return LatticeSpec(tuple(cells), randomness)


def _concrete(r: _Reader) -> Concrete:
    c = Concrete(r.positive("E_b"), r.positive("alpha"), r.positive("eps_cr"),
                 r.positive("theta_cr"),
                 r.get("nu_b", float, 0.2, lambda v: -1 < v < 0.5, "must be in (-1, 0.5)"))
    r.finish()
    return c


def _rebar(r: _Reader, dim: int, concrete: Concrete, path: Path) -> Rebar:
    if "path" in r.table and "points" in r.table:
        r.fail("path", "give either points or path, not both", r.table["path"])
    if "path" in r.table:
        points = _load_path(r, path)
        if points.ndim != 2 or points.shape[1] != dim or len(points) < 2:
            r.fail("path", f"must be a polyline of {dim}D points", r.table["path"])
    else:
        raw = r.get("points", list)
        try:
            points = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError):
            points = np.zeros((0,))
        if points.ndim != 2 or points.shape[0] < 2 or points.shape[1] != dim or \
                not np.all(np.isfinite(points)) or any(isinstance(v, bool) for p in raw for v in p):
            r.fail("points", f"must be a list of 2 or more points of {dim} numbers", raw)
    if np.any(np.linalg.norm(np.diff(points, axis=0), axis=1) <= 0):
        r.fail("points", "consecutive points must differ", points.tolist())
    bar = Rebar(points, r.positive("diameter"), r.positive("E", 200e9),
                r.positive("theta_cr_interface", concrete.theta_cr),
                r.get("steel", bool, True), r.prefix.rstrip("."),
                r.get("link", str, "replace", lambda v: v in LINKS,
                      "must be " + " or ".join(f'"{v}"' for v in LINKS)))
    if bar.link == "parallel" and not bar.steel:
        r.fail("link", 'a "parallel" link needs steel = true', bar.link)
    r.finish()
    return bar


def _load_path(r: _Reader, scene_path: Path) -> np.ndarray:
    import trimesh
    rel = r.get("path", str)
    file = (scene_path.parent / rel).resolve()
    if not file.is_file():
        r.fail("path", "file does not exist", rel)
    try:
        loaded = trimesh.load(str(file))
        vertices = np.asarray(loaded.vertices, dtype=np.float64)
        entities = loaded.entities
    except Exception:  # noqa: BLE001 - any loader failure is a bad file
        r.fail("path", "not a path trimesh can load", rel)
    if len(entities) != 1:
        r.fail("path", "must hold exactly one polyline", rel)
    points = np.asarray(entities[0].discrete(vertices), dtype=np.float64)
    return points


def _region(r: _Reader, dim: int, name: str = "region") -> Region:
    value = r.get(name, (str, dict))
    key = r.key(name)
    if isinstance(value, str):
        faces = FACES[: 2 * dim]
        if value not in faces:
            r.fail(name, f"must be one of {', '.join(faces)}, a box or a point", value)
        return Region("face", face=value, key=key)
    sub = _Reader(r.file, value, key + ".")
    if set(value) == {"box"}:
        box = sub.get("box", list)
        if len(box) != 2:
            sub.fail("box", "must be [[lo...], [hi...]]", box)
        lo_hi = _Reader(r.file, {"lo": box[0], "hi": box[1]}, key + ".box.")
        lo = lo_hi.vector("lo", dim)
        hi = lo_hi.vector("hi", dim)
        if any(a > b for a, b in zip(lo, hi)):
            sub.fail("box", "lo must not exceed hi", box)
        return Region("box", lo=lo, hi=hi, key=key)
    if set(value) == {"point"}:
        return Region("point", point=sub.vector("point", dim), key=key)
    r.fail(name, "must be a face name, { box = [[lo], [hi]] } or { point = [...] }", value)


def _support(r: _Reader, dim: int) -> Support:
    region = _region(r, dim)
    fix = r.get("fix", list)
    names = DOF_NAMES[dim]
    if not fix or not all(isinstance(f, str) and f in names for f in fix) or len(set(fix)) != len(fix):
        r.fail("fix", f"must be a non-empty list of distinct dofs from {', '.join(names)}", fix)
    r.finish()
    return Support(region, tuple(fix))


def _load(r: _Reader, dim: int) -> Load:
    region = _region(r, dim)
    disp = r.get("displacement", dict)
    names = DOF_NAMES[dim]
    items = []
    for k, v in disp.items():
        if k not in names:
            r.fail(f"displacement.{k}", f"unknown dof (use {', '.join(names)})", v)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            r.fail(f"displacement.{k}", "must be a number", v)
        if abs(v) > 1.0:
            r.fail(f"displacement.{k}", "must be a small displacement (|value| <= 1)", v)
        items.append((k, float(v)))
    if not items or all(v == 0 for _, v in items):
        r.fail("displacement", "must impose at least one non-zero dof", disp)
    r.finish()
    return Load(region, tuple(items))


def _analysis(r: _Reader) -> Analysis:
    kind = r.get("kind", str, "fracture", lambda v: v in ("fracture", "homogenize"),
                 'must be "fracture" or "homogenize"')
    a = Analysis(
        kind=kind,
        max_events=r.get("max_events", int, 1000, lambda v: v >= 1, "must be >= 1"),
        stop_force_drop=r.get("stop_force_drop", float, None, lambda v: 0 < v < 1, "must be in (0, 1)"),
        stop_displacement=r.get("stop_displacement", float, None, lambda v: v > 0, "must be > 0"),
        criterion=r.get("criterion", str, "exact", lambda v: v in ("exact", "inverse-P"),
                        'must be "exact" or "inverse-P"'),
        residual_tol=r.get("residual_tol", float, 1e-10, lambda v: 0 < v < 1, "must be in (0, 1)"),
        refactor_every=r.get("refactor_every", int, 0, lambda v: v >= 0, "must be >= 0"),
        batch_tolerance=r.get("batch_tolerance", float, 0.0, lambda v: 0 <= v < 1, "must be in [0, 1)"),
    )
    r.finish()
    return a


def _output(r: _Reader) -> Output:
    o = Output(r.get("every", int, 50, lambda v: v >= 1, "must be >= 1"),
               r.get("vtu", bool, True), r.get("render", bool, True))
    r.finish()
    return o


def _check_inside(file, geometry: Geometry, rebars, supports, loads, dim):
    """Box scenes: rebars and region boxes/points must lie in (or touch) the solid."""
    if geometry.box is None:
        return
    box = np.asarray(geometry.box)
    tol = 1e-9 * box.max()
    for bar in rebars:
        if np.any(bar.points < -tol) or np.any(bar.points > box + tol):
            raise TdemError(file, bar.key + ".points", "rebar leaves the solid [0, box]",
                            bar.points.tolist())
    for item in (*supports, *loads):
        reg = item.region
        if reg.kind == "point" and (np.any(np.asarray(reg.point) < -tol) or
                                    np.any(np.asarray(reg.point) > box + tol)):
            raise TdemError(file, reg.key + ".point", "point lies outside the solid", list(reg.point))
