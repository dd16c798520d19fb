"""TOML scene -> frozen Scene dataclasses; every error names the file, the key path and the value."""
from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import re
import resource
import stat
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import TdemError, one_line

SEED_MAX = 2**63 - 1          # numpy's seed sequences take any int; checkpoints store an int64

DOF_NAMES = {2: ("ux", "uy", "rz"), 3: ("ux", "uy", "uz", "rx", "ry", "rz")}
FACES = ("x_min", "x_max", "y_min", "y_max", "z_min", "z_max")

MAX_SCENE_BYTES = 8 * 2**20          # a scene file larger than this is refused unread
MAX_KEY_DEPTH = 64                   # levels of a dotted key or table header
MAX_NAME_CHARS = 100
# Plausible ranges of the physical quantities (SI): values outside are typing errors, and the
# solver's float64 arithmetic overflows or underflows far outside them.
MODULUS = (1e5, 1e13)                # Pa: E_b, a bar's E
LENGTH = (1e-4, 1e4)                 # m: box edges, thickness
CELL_ASPECT = (2.0, 10.0)            # grid cells longer than wide beyond: a warning, an error
DIAMETER = (1e-5, 10.0)              # m
STRAIN = (1e-8, 0.1)                 # eps_cr
ROTATION = (1e-8, 1.0)               # rad: theta_cr, theta_cr_interface
YIELD_STRESS = (1e6, 1e10)           # Pa: a bar's f_y
ALPHA = (1e-3, 1e3)
DISPLACEMENT = (1e-12, 1.0)          # m: |imposed displacement| (or 0)
# Memory of a run per grid cell (RSS growth measured on 20-event runs, plus margin:
# docs/reliability.md gives the command) and the interpreter's base.
BYTES_PER_CELL = {2: 12e3, 3: 125e3}
BASE_BYTES = 0.4e9
# In 3D the factor's fill grows faster than the cells: beyond FILL_CELLS the bytes per cell grow
# as (cells / FILL_CELLS)^FILL_EXPONENT, nested dissection's asymptote (nnz(L) ~ N^(4/3)), which
# the measured peak approaches from below (its exponent grows from 1.22 over 8,000-27,000
# particles to 1.33 over 17,576-85,184: docs/performance.md "Memory"), so the estimate stays
# above it as lattices grow.
FILL_CELLS, FILL_EXPONENT = 8000, 1.0 / 3.0
# The address space a run holds beyond the memory it uses (Taichi's 1 GiB memory pool, the
# libraries' mappings, the threads' stacks): VmPeak less VmHWM of 2D plate runs of 32 to 22,500
# cells on 2 cores, 1.9 to 2.05 GB. RLIMIT_AS is compared with the estimate plus this.
VIRTUAL_BYTES = 2.1e9
CGROUP_ROOT = Path("/sys/fs/cgroup")         # cgroup v2 (memory.max) or v1 (memory/...) mount
PROC_CGROUP = Path("/proc/self/cgroup")      # this process's groups
NO_LIMIT = 2.0**60                           # cgroup v1 writes "no limit" as about 2^63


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


OMIT_DEFAULT = {"omit_default": True}   # a field scene.json leaves out while it has its default


@dataclass(frozen=True)
class Geometry:
    box: tuple[float, ...] | None
    mesh: Path | None
    thickness: float
    polygon: tuple[tuple[float, float], ...] | None = field(default=None, metadata=OMIT_DEFAULT)   # 2D outline, counter-clockwise, m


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
    G_F: float | None = None       # J/m^2: saw-tooth softening of the concrete beams (regularized)
    teeth: int = 0                 # its teeth before a beam breaks, each halving the stiffness (0: the fewest that hold G_F)
    # the failure criterion: "strain" (the paper's) or "traction" (tdem.traction) and the facet
    # law's keys (None: their defaults, tdem.facet_law); left out of scene.json while at their
    # defaults (OMIT_DEFAULT), so that a scene without them records what it did before them
    failure: str = field(default="strain", metadata=OMIT_DEFAULT)
    sigma_t: float | None = field(default=None, metadata=OMIT_DEFAULT)    # Pa: tensile cut-off
    cohesion: float | None = field(default=None, metadata=OMIT_DEFAULT)   # Pa
    mu: float | None = field(default=None, metadata=OMIT_DEFAULT)         # friction coefficient
    sigma_c: float | None = field(default=None, metadata=OMIT_DEFAULT)    # Pa: compressive cap
    rings: int | None = field(default=None, metadata=OMIT_DEFAULT)        # averaging rings
    cell: float | None = field(default=None, metadata=OMIT_DEFAULT)   # m: the grid cell size a calibrated table holds for


LINKS = ("replace", "parallel", "composite", "embedded")
BONDS = ("rigid", "slip")
BOND_STRESS = (1e3, 1e9)             # Pa: bond_f_cm, bond_tau_max
SLIP = (1e-9, 1.0)                   # m: bond_s0 ... bond_s3, bond_c_clear, bond_c_min, bond_c_max
BOND_TOL = 0.15                      # default bond_tol: a secant's largest stress error (tdem.bond)
BOND_S0 = 0.01                       # default bond_s0, as a share of s1
BOND_C_CLEAR = 0.6                   # default bond_c_clear, as a share of the diameter


def bar_area(diameter: float) -> float:
    """The cross-section area of a round bar of the given diameter (m^2): pi d^2 / 4."""
    return math.pi * diameter ** 2 / 4


@dataclass(frozen=True)
class Rebar:
    points: np.ndarray = field(repr=False)   # (M, dim) polyline vertices, m
    diameter: float
    E: float
    theta_cr_interface: float
    steel: bool
    key: str
    f_y: float | None = None  # yield stress (Pa): bilinear steel; None: elastic
    E_h: float = 0.0          # hardening modulus after yield (Pa)
    link: str = "replace"     # "replace" (docs/model.md, section 6), "parallel" (concrete link kept) or
    #                           "composite" (kept, less the bar's area, remeshing corrected)
    source: Path | None = None   # the path file the points were read from, if any
    # "rigid" (the paper's) or "slip" (steel nodes, MC2010 bond law: tdem.bond); scene.json
    # records both only for a slipping bar (a rigid bar's record stays the paper's)
    bond: str = field(default="rigid", metadata=OMIT_DEFAULT)
    bond_law: tuple = field(default=(), metadata=OMIT_DEFAULT)   # its (name, value) pairs


@dataclass(frozen=True)
class Plate:
    """A bearing plate: every beam with both ends in the region is elastic steel, never broken."""

    region: Region
    E: float
    key: str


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
    axis: int = 0                  # uniaxial: the loaded axis (0, 1, 2 for x, y, z)
    mode: str = "tension"          # uniaxial: "tension" or "compression"
    platens: str = "frictionless"  # uniaxial: "frictionless", "fixed" or "friction"
    friction: float | None = field(default=None, metadata=OMIT_DEFAULT)  # uniaxial, platens = "friction": the Coulomb coefficient
    contact: str = "none"          # "axial": closed cracks carry compression (laws/contact.py)


@dataclass(frozen=True)
class Output:
    every: int
    vtu: bool
    render: bool
    service_force: float | None = None   # N: crack widths and the code checks at this force
    f_ct: float | None = None            # Pa: the concrete's tensile strength for the code checks
    E_c: float | None = None             # Pa: the concrete's modulus for the code checks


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
    digest: str                    # sha256 of the scene's content (but its seed) and of its files
    plates: tuple[Plate, ...] = ()

    @property
    def input_files(self) -> tuple[Path, ...]:
        """Every file besides the scene that the run reads (mesh, bar paths)."""
        files = [self.geometry.mesh] + [b.source for b in self.rebars]
        return tuple(f for f in files if f is not None)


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
        value = raw = self.table[name]            # errors show the value as the file wrote it
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if kind is int and isinstance(value, bool) or not isinstance(value, kind):
            self.fail(name, f"must be {_kind_name(kind)}", raw)
        if kind is float and not math.isfinite(value):
            self.fail(name, "must be finite", raw)
        if check is not None and not check(value):
            self.fail(name, message, raw)
        return value

    def positive(self, name, default=...):
        return self.get(name, float, default, lambda v: v > 0, "must be > 0")

    def quantity(self, name, bounds: tuple[float, float], unit: str, default=...):
        """A float within the plausible ``bounds`` (inclusive) of its kind."""
        lo, hi = bounds
        value = self.get(name, float, default, lambda v: v > 0, "must be > 0")
        if value is not None and not lo <= value <= hi:
            self.fail(name, f"must be in [{lo:g}, {hi:g}] {unit}".rstrip(), self.table.get(name, value))
        return value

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


def load_scene(path: str | Path, allow_external: bool = False) -> Scene:
    """Read and validate a scene file.

    Raises
    ------
    TdemError
        On a missing file, bad TOML, or any missing, mistyped, out-of-range or unknown key;
        on a referenced file outside the scene's folder unless ``allow_external``.
    """
    path = Path(path)
    raw = _read_scene_bytes(path)
    try:
        text = raw.decode("utf-8")
        _check_key_depth(str(path), text)
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise TdemError(str(path), "", f"not valid TOML ({exc})", has_value=False) from None
    except RecursionError:
        raise TdemError(str(path), "", "not valid TOML (nested too deeply)", has_value=False) from None
    scene = parse_scene(data, path, allow_external=allow_external)
    return replace(scene, digest=inputs_digest(data, scene.input_files))


_KEY_PART = re.compile(r"""^[ \t]*(?:\[\[?([\w.\-"' \t]+)\]|([\w.\-"' \t]+)=)""", re.M)
_QUOTED = re.compile(r""""[^"\n]*"|'[^'\n]*'""")


def _check_key_depth(file: str, text: str) -> None:
    """Refuse a table header or dotted key more than MAX_KEY_DEPTH levels deep before tomllib
    reads it (its time and memory grow with the square of the depth: a 200 kB file of one
    100,000-level key took 24 GB)."""
    for m in _KEY_PART.finditer(text):
        key = _QUOTED.sub("", m.group(1) or m.group(2))
        if key.count(".") >= MAX_KEY_DEPTH:
            raise TdemError(file, "", f"a key nested more than {MAX_KEY_DEPTH} levels deep",
                            has_value=False)


def _read_scene_bytes(path: Path) -> bytes:
    """The scene file's bytes: a regular file of at most MAX_SCENE_BYTES."""
    file = str(path)
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):   # a folder, a FIFO, a device: not read
            raise TdemError(file, "", "not a regular file", has_value=False)
        with open(path, "rb") as fh:
            raw = fh.read(MAX_SCENE_BYTES + 1)
    except OSError as exc:
        raise TdemError(file, "", f"cannot read scene file ({exc.strerror})", has_value=False) from None
    if len(raw) > MAX_SCENE_BYTES:
        raise TdemError(file, "", f"scene file larger than {MAX_SCENE_BYTES} bytes", has_value=False)
    return raw


def inputs_digest(data: dict, files: tuple[Path, ...]) -> str:
    """sha256 over the scene's content but its seed (canonical JSON: comments and layout do not
    count; the seed is checked on its own, so that a scene run with another seed, as a sweep
    does, is bound to the same digest as the file with that seed) and, for each file the scene
    reads, that file's sha256."""
    content = {k: v for k, v in data.items() if k != "seed"}
    h = hashlib.sha256(json.dumps(content, sort_keys=True, default=str).encode())
    for f in files:
        h.update(b"\0" + hashlib.sha256(Path(f).read_bytes()).hexdigest().encode())
    return h.hexdigest()


def _overflows(v) -> bool:
    """An integer too large for a float64 (TOML integers have no bound)."""
    if isinstance(v, bool) or not isinstance(v, int):
        return False
    try:
        float(v)
    except OverflowError:
        return True
    return False


def _refuse_huge_integers(file: str, data: dict) -> None:
    """Refuse any integer a float64 cannot hold, naming its key as the other errors do
    (``rebar[0].points``, ``load[1].displacement.ux``) and its value as written: no key takes
    such a value, and converting it would fail deep inside the reader."""
    def walk(key: str, value, shown):
        if isinstance(value, dict):
            for k, v in value.items():
                walk(f"{key}.{k}" if key else str(k), v, v)
        elif isinstance(value, list):
            for i, v in enumerate(value):
                if isinstance(v, dict):          # an array of tables: rebar[0].diameter
                    for k, x in v.items():
                        walk(f"{key}[{i}].{k}", x, x)
                else:
                    walk(key, v, shown)
        elif _overflows(value):
            raise TdemError(file, key, "must be a number a float64 can hold (|x| < 1.8e308)", shown)
    walk("", data, data)


def _plain_name(v: str) -> bool:
    """A scene name is a plain file name: printable, no separator, not hidden, not . or .."""
    return 0 < len(v) <= MAX_NAME_CHARS and v.isprintable() and v == v.strip() and \
        not v.startswith(".") and "/" not in v and "\\" not in v


def parse_scene(data: dict, path: Path, digest: str = "", allow_external: bool = False) -> Scene:
    """Validate a parsed TOML document; ``path`` locates relative files and names errors.

    ``allow_external``: files named by the scene (mesh, bar paths) may lie outside its folder.
    """
    file = str(path)
    _refuse_huge_integers(file, data)
    top = _Reader(file, data, "")
    name = top.get("name", str, check=_plain_name,
                   message=f"must be a plain file name (1 to {MAX_NAME_CHARS} printable "
                   "characters, no '/' or '\\', not starting with '.')")
    dim = top.get("dim", int, check=lambda v: v in (2, 3), message="must be 2 or 3")
    seed = top.get("seed", int, 0, lambda v: 0 <= v <= SEED_MAX, f"must be in [0, {SEED_MAX}]")
    analysis = _analysis(top.table_of("analysis", {}))
    geometry = _geometry(top.table_of("geometry"), dim, path, allow_external)
    lattice = _lattice(top.table_of("lattice"), dim)
    concrete = _concrete(top.table_of("concrete"))
    rebars = tuple(_rebar(_Reader(file, r, f"rebar[{i}]."), dim, concrete, path, allow_external)
                   for i, r in enumerate(_array_of_tables(top, "rebar")))
    fracture = analysis.kind == "fracture"
    if analysis.kind == "uniaxial":
        _check_uniaxial(top, analysis, dim)
    supports = tuple(_support(_Reader(file, s, f"support[{i}]."), dim)
                     for i, s in enumerate(_array_of_tables(top, "support")))
    loads = tuple(_load(_Reader(file, s, f"load[{i}]."), dim)
                  for i, s in enumerate(_array_of_tables(top, "load")))
    if fracture and not supports:
        top.fail("support", "kind = \"fracture\" needs at least one [[support]]", has_value=False)
    if fracture and not loads:
        top.fail("load", "kind = \"fracture\" needs at least one [[load]]", has_value=False)
    plates = tuple(_plate(_Reader(file, s, f"plate[{i}]."), dim)
                   for i, s in enumerate(_array_of_tables(top, "plate")))
    output = _output(top.table_of("output", {}))
    top.finish()
    if analysis.kind == "homogenize":
        _check_homogenize(file, geometry, lattice)
    if analysis.kind == "uniaxial":
        _check_uniaxial_cells(file, analysis, lattice)
    _check_inside(file, geometry, rebars, (*supports, *plates), loads, dim)
    if geometry.mesh is None:           # a mesh's box is known once it is read (build_lattice)
        span = (np.asarray(geometry.box, float) if geometry.polygon is None else
                np.ptp(np.asarray(geometry.polygon), axis=0))
        check_cell_aspect(span / np.asarray(lattice.cells), lattice.cells, file, warn=False)
    return Scene(name, dim, seed, path, geometry, lattice, concrete, rebars, supports, loads,
                 analysis, output, digest, plates)


def _check_homogenize(file: str, geometry: Geometry, lattice: LatticeSpec) -> None:
    """Virtual tension tests need a box with two distinct grid layers on every axis."""
    if geometry.mesh is not None:
        raise TdemError(file, "geometry.mesh", 'kind = "homogenize" needs a box geometry',
                        str(geometry.mesh))
    if geometry.polygon is not None:
        raise TdemError(file, "geometry.polygon", 'kind = "homogenize" needs a box geometry',
                        [list(p) for p in geometry.polygon])
    if min(lattice.cells) < 2:
        raise TdemError(file, "lattice.cells", 'kind = "homogenize" needs at least 2 cells on '
                        "every axis", list(lattice.cells))


def _array_of_tables(top: _Reader, name: str) -> list:
    items = top.get(name, list, [])
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise TdemError(top.file, f"{name}[{i}]", "must be a table ([[" + name + "]])", item)
    return items


def input_file(r: _Reader, name: str, scene_path: Path, allow_external: bool) -> Path:
    """The file named by key ``name``, relative to the scene's folder; it must lie inside that
    folder (after resolving links) unless ``allow_external``, and exist."""
    rel = r.get(name, str)
    if rel == "" or "\0" in rel:
        r.fail(name, "must be a file name", rel)
    base = scene_path.parent.resolve()
    try:
        file = (base / rel).resolve()
    except (OSError, RuntimeError) as exc:        # a loop of symbolic links, a name too long
        r.fail(name, f"cannot resolve the path ({one_line(exc)})", rel)
    if not allow_external and not file.is_relative_to(base):
        r.fail(name, "must name a file inside the scene's folder (tdem run "
               "--allow-external-files lifts this)", rel)
    if file.is_dir():
        r.fail(name, "is a folder, not a file", rel)
    if not file.is_file():
        r.fail(name, "file does not exist" if not file.exists() else "not a regular file", rel)
    return file


def _geometry(r: _Reader, dim: int, path: Path, allow_external: bool = False) -> Geometry:
    box = mesh = polygon = None
    if "polygon" in r.table:
        if "box" in r.table or "mesh" in r.table:
            r.fail("polygon", "give one of box, mesh and polygon", r.table["polygon"])
        polygon = _polygon(r, dim)
    elif "mesh" in r.table:
        if dim != 3:
            r.fail("mesh", "a mesh solid needs dim = 3", r.table["mesh"])
        if "box" in r.table:
            r.fail("mesh", "give either box or mesh, not both", r.table["mesh"])
        mesh = input_file(r, "mesh", path, allow_external)
    else:
        lo, hi = LENGTH
        box = r.vector("box", dim, lambda v: all(lo <= x <= hi for x in v),
                       f"lengths must be in [{lo:g}, {hi:g}] m")
    thickness = r.quantity("thickness", LENGTH, "m", 1.0)
    if dim == 3 and "thickness" in r.table:
        r.fail("thickness", "thickness is for dim = 2 only", thickness)
    r.finish()
    return Geometry(box, mesh, thickness, polygon)


MAX_POLYGON_VERTICES = 20_000


def _polygon(r: _Reader, dim: int) -> tuple[tuple[float, float], ...]:
    """A 2D outline: 3 to MAX_POLYGON_VERTICES points [x, y], closed (a last point repeating
    the first is dropped), counter-clockwise (positive signed area), not self-intersecting,
    consecutive points distinct, bounding box edges within LENGTH."""
    from .outline import polygon_area, polygon_self_intersection
    raw = r.get("polygon", list)
    if dim != 2:
        r.fail("polygon", "an outline needs dim = 2 (a 3D solid is a mesh)", raw)
    ok = all(isinstance(p, list) and len(p) == 2 and all(map(_number, p)) for p in raw)
    pts = np.asarray(raw, dtype=np.float64) if ok and raw else np.zeros((0, 2))
    if not ok or not np.all(np.isfinite(pts)):
        r.fail("polygon", "must be a list of points [x, y] (numbers, m)", raw)
    if len(pts) > 1 and np.array_equal(pts[0], pts[-1]):
        pts = pts[:-1]
    if not 3 <= len(pts) <= MAX_POLYGON_VERTICES:
        r.fail("polygon", f"must have 3 to {MAX_POLYGON_VERTICES} distinct vertices", raw)
    edges = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    if np.any(edges <= 1e-12 * float(np.max(np.ptp(pts, axis=0)))):
        r.fail("polygon", "consecutive vertices must differ", raw)
    lo, hi = LENGTH
    span = np.ptp(pts, axis=0)
    if not np.all((lo <= span) & (span <= hi)):
        r.fail("polygon", f"its bounding box edges must be in [{lo:g}, {hi:g}] m", span.tolist())
    crossing = polygon_self_intersection(pts)
    if crossing is not None:
        i, j = crossing
        r.fail("polygon", f"must not intersect itself (edges {i} and {j} meet)", raw)
    if polygon_area(pts) <= 0:
        r.fail("polygon", "must run counter-clockwise (positive signed area)", raw)
    return tuple((float(x), float(y)) for x, y in pts)


def _lattice(r: _Reader, dim: int) -> LatticeSpec:
    cells = r.get("cells", list)
    if len(cells) != dim or not all(isinstance(c, int) and not isinstance(c, bool) and c >= 1
                                    for c in cells):
        r.fail("cells", f"must be a list of {dim} integers >= 1", cells)
    short = memory_shortfall(memory_estimate(dim, math.prod(cells)))
    if short:
        r.fail("cells", f"a run needs {short}", cells)
    randomness = r.get("randomness", float, 1.0, lambda v: 0 <= v <= 1, "must be in [0, 1]")
    r.finish()
    return LatticeSpec(tuple(cells), randomness)


def check_cell_aspect(h: np.ndarray, cells: tuple, file: str | Path, warn: bool = True) -> float:
    """The grid cells' longest side over their shortest (h: the cell sizes, m, of the solid's
    bounding box over ``cells``): a TdemError beyond CELL_ASPECT[1], and with ``warn`` a warning
    (logger tdem.lattice) beyond CELL_ASPECT[0]. The parser checks a box's and an outline's
    cells, build_lattice every solid's (a mesh's too) and warns. The lattice's elasticity and
    strength, and every calibration of them, are for cells of about equal sides; far from that
    its Voronoi facets degenerate (slivers and missing neighbours: at 2e7:1 no facet is left)."""
    aspect = float(np.max(h) / np.min(h))
    sides = " x ".join(f"{x:.3g}" for x in h)
    if aspect > CELL_ASPECT[1]:
        raise TdemError(file, "lattice.cells", f"gives cells of {sides} m, {aspect:.3g}:1; they "
                        f"must be at most {CELL_ASPECT[1]:g}:1 (choose cells in proportion to "
                        "the solid's sides)", list(cells))
    if warn and aspect > CELL_ASPECT[0]:
        logging.getLogger("tdem.lattice").warning(
            "%s: lattice.cells: cells of %s m, %.3g:1: the lattice and its calibrations are for "
            "cells of about equal sides; choose cells in proportion to the solid's sides", file,
            sides, aspect)
    return aspect


def memory_estimate(dim: int, cells: int) -> float:
    """Bytes a run of ``cells`` grid cells in ``dim`` D needs (BYTES_PER_CELL, BASE_BYTES; in 3D
    the fill's growth beyond FILL_CELLS)."""
    per = BYTES_PER_CELL[dim]
    if dim == 3 and cells > FILL_CELLS:
        per *= (float(cells) / FILL_CELLS) ** FILL_EXPONENT
    return BASE_BYTES + per * float(cells)


def memory_shortfall(need: float) -> str | None:
    """Why ``need`` bytes (an estimate such as ``memory_estimate``) do not fit this process: the
    estimate, the limit and which limit it is, as the end of a message (``a run needs ...``);
    None when they fit. The limits: the smallest of MemAvailable and each cgroup's memory limit
    less its use (``memory_limit``), and RLIMIT_AS for the estimate plus VIRTUAL_BYTES."""
    have, what = memory_limit()
    if need > have:
        return f"about {need / 1e9:.3g} GB of memory, {have / 1e9:.3g} GB are available ({what})"
    soft = resource.getrlimit(resource.RLIMIT_AS)[0]
    if soft != resource.RLIM_INFINITY and need + VIRTUAL_BYTES > soft:
        return (f"about {(need + VIRTUAL_BYTES) / 1e9:.3g} GB of address space, "
                f"{soft / 1e9:.3g} GB are allowed (RLIMIT_AS, ulimit -v)")
    return None


def available_memory() -> float:
    """Bytes of memory available to a new process: ``memory_limit``'s."""
    return memory_limit()[0]


def memory_limit() -> tuple[float, str]:
    """(bytes, which limit) of the memory this process may still use: the smallest of
    MemAvailable (/proc/meminfo) and, for each cgroup memory limit on the process (v2
    memory.max, v1 memory.limit_in_bytes; at the mount's root and in the process's own group),
    the limit less the group's use that is not reclaimable page cache."""
    limits = [(_mem_available(), "MemAvailable")] + _cgroup_headroom()
    return min(limits, key=lambda x: x[0])


def _mem_available() -> float:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        pass
    return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


# (folder under CGROUP_ROOT, limit, use, reclaimable entry of memory.stat) of cgroup v2 and v1
_CGROUP_FILES = (
    ("", "memory.max", "memory.current", "inactive_file"),
    ("memory", "memory.limit_in_bytes", "memory.usage_in_bytes", "total_inactive_file"))


def _cgroup_headroom() -> list[tuple[float, str]]:
    """(limit less use, the limit's file) of every memory cgroup limit found; 'max' (v2) and
    about 2^63 (v1) mean none."""
    out, seen = [], set()
    for folder in _cgroup_folders():
        for sub, limit_name, use_name, cache_name in _CGROUP_FILES:
            path = CGROUP_ROOT / sub / folder / limit_name
            limit = _read_number(path)
            if limit is None or limit >= NO_LIMIT or path in seen:
                continue
            seen.add(path)
            use = (_read_number(path.parent / use_name) or 0.0) - _stat_entry(
                path.parent / "memory.stat", cache_name)
            out.append((limit - max(use, 0.0), f"the cgroup memory limit, {path}"))
    return out


def _cgroup_folders() -> list[str]:
    """"" (the mount's root) and this process's group paths from /proc/self/cgroup (v2's
    ``0::/path``, v1's ``N:memory:/path``), relative."""
    folders = [""]
    try:
        lines = PROC_CGROUP.read_text().splitlines()
    except OSError:
        return folders
    for line in lines:
        parts = line.split(":", 2)
        if len(parts) == 3 and (parts[1] == "" or "memory" in parts[1].split(",")):
            rel = parts[2].strip().lstrip("/")
            if rel and ".." not in rel.split("/"):
                folders.append(rel)
    return folders


def _read_number(path: Path) -> float | None:
    try:
        text = path.read_text().strip()
    except (OSError, UnicodeDecodeError):
        return None
    return float(text) if text.isdigit() else None


def _stat_entry(path: Path, name: str) -> float:
    try:
        for line in path.read_text().splitlines():
            key, _, value = line.partition(" ")
            if key == name and value.strip().isdigit():
                return float(value)
    except (OSError, UnicodeDecodeError):
        pass
    return 0.0


def load_concrete(path: str | Path) -> Concrete:
    """The [concrete] table of a TOML file (one written by `tdem calibrate -o`), checked as in a
    scene."""
    path = Path(path)
    return _concrete(_Reader(str(path), tomllib.loads(path.read_text()), "").table_of("concrete"))


def _concrete(r: _Reader) -> Concrete:
    c = Concrete(r.quantity("E_b", MODULUS, "Pa"), r.quantity("alpha", ALPHA, ""),
                 r.quantity("eps_cr", STRAIN, ""), r.quantity("theta_cr", ROTATION, "rad"),
                 r.get("nu_b", float, 0.2, lambda v: -1 < v < 0.5, "must be in (-1, 0.5)"),
                 r.get("G_F", float, None, lambda v: 1.0 <= v <= 1e4, "must be in [1, 1e4] J/m^2"),
                 r.get("teeth", int, 0, lambda v: 1 <= v <= 20, "must be in [1, 20]"))
    if "teeth" in r.table and c.G_F is None:
        r.fail("teeth", "needs G_F (the saw-tooth softening it shapes)", r.table["teeth"])
    c = _failure(r, c)
    c = _calibrated_cell(r, c)
    r.finish()
    return c


CELL_FACTOR = 1.5        # a scene's cells this far from its table's `cell` get a warning


def _calibrated_cell(r: _Reader, c: Concrete) -> Concrete:
    """``cell``: the cell size a calibrated table holds for."""
    return replace(c, cell=r.quantity("cell", LENGTH, "m", None))


def _failure(r: _Reader, c: Concrete) -> Concrete:
    """The failure criterion's keys of [concrete] (tdem.traction; docs/user-guide.md)."""
    failure = r.get("failure", str, "strain", lambda v: v in ("strain", "traction"),
                    'must be "strain" or "traction"')
    law = dict(sigma_t=r.get("sigma_t", float, None, lambda v: 1e3 <= v <= 1e9, "must be in [1e3, 1e9] Pa"),
               cohesion=r.get("cohesion", float, None, lambda v: 1e3 <= v <= 1e10, "must be in [1e3, 1e10] Pa"),
               mu=r.get("mu", float, None, lambda v: 0.0 <= v <= 2.0, "must be in [0, 2]"),
               sigma_c=r.get("sigma_c", float, None, lambda v: 1e3 <= v <= 1e10, "must be in [1e3, 1e10] Pa"),
               rings=r.get("rings", int, None, lambda v: 0 <= v <= 3, "must be in [0, 3]"))
    if failure == "strain":
        for name in law:
            if name in r.table:
                r.fail(name, 'needs failure = "traction" (a key of the facet law)', r.table[name])
        return c
    return replace(c, failure=failure, **law)


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _points(r: _Reader, dim: int) -> np.ndarray:
    """A bar's ``points``: a list of 2 or more lists of ``dim`` numbers (no strings, no bools)."""
    raw = r.get("points", list)
    ok = len(raw) >= 2 and all(isinstance(p, list) and len(p) == dim and all(map(_number, p))
                               for p in raw)
    points = np.asarray(raw, dtype=np.float64) if ok else np.zeros((0,))
    if not ok or not np.all(np.isfinite(points)):
        r.fail("points", f"must be a list of 2 or more points of {dim} numbers", raw)
    return points


def _rebar(r: _Reader, dim: int, concrete: Concrete, path: Path,
           allow_external: bool = False) -> Rebar:
    if "path" in r.table and "points" in r.table:
        r.fail("path", "give either points or path, not both", r.table["path"])
    source = None
    if "path" in r.table:
        source = input_file(r, "path", path, allow_external)
        points = _load_path(r, source, dim)
    else:
        points = _points(r, dim)
    if np.any(np.linalg.norm(np.diff(points, axis=0), axis=1) <= 0):
        r.fail("points", "consecutive points must differ", points.tolist())
    bar = Rebar(points, r.quantity("diameter", DIAMETER, "m"), r.quantity("E", MODULUS, "Pa", 200e9),
                r.quantity("theta_cr_interface", ROTATION, "rad", concrete.theta_cr),
                r.get("steel", bool, True), r.prefix.rstrip("."),
                r.quantity("f_y", YIELD_STRESS, "Pa", None),
                r.get("E_h", float, 0.0, lambda v: v >= 0, "must be >= 0"),
                r.get("link", str, "replace", lambda v: v in LINKS,
                      "must be " + " or ".join(f'"{v}"' for v in LINKS)), source,
                r.get("bond", str, "rigid", lambda v: v in BONDS, 'must be "rigid" or "slip"'))
    if bar.bond == "slip":
        bar = replace(bar, bond_law=_bond_law(r, bar))
    else:
        extra = sorted(k for k in r.table if k.startswith("bond_"))
        if extra:
            r.fail(extra[0], 'needs bond = "slip"', r.table[extra[0]])
    if bar.E_h >= bar.E:
        r.fail("E_h", "must be below the bar's E", bar.E_h)
    if bar.f_y is None and "E_h" in r.table:
        r.fail("E_h", "needs f_y", bar.E_h)
    if bar.link == "embedded" and "theta_cr_interface" in r.table:
        r.fail("theta_cr_interface", 'an embedded bar (link = "embedded") has no interface beams: '
               'its bond links join it to the concrete', r.table["theta_cr_interface"])
    if bar.link != "replace" and not bar.steel:
        r.fail("link", f'a "{bar.link}" link needs steel = true', bar.link)
    if bar.f_y is not None and not bar.steel:
        r.fail("f_y", "a bar without steel (steel = false) cannot yield", bar.f_y)
    r.finish()
    return bar


def _bond_law(r: _Reader, bar: Rebar) -> tuple:
    """The (name, value) pairs of a bar's bond law (tdem.bond.BondLaw): Model Code 2010's
    parameters from bond_f_cm and the bar (tdem.references.mc2010_bond_parameters), each
    overridable (docs/user-guide.md, [[rebar]])."""
    from .references import mc2010_bond_parameters
    if not bar.steel:
        r.fail("bond", 'bond = "slip" needs steel = true', "slip")
    if bar.link == "replace":
        r.fail("bond", 'bond = "slip" needs link = "parallel", "composite" or "embedded" (the '
               'concrete link between the bar particles stays; the steel joins the steel nodes)', "slip")
    phi = bar.diameter
    failure = r.get("bond_failure", str, "pull-out", lambda v: v in ("pull-out", "splitting"),
                    'must be "pull-out" or "splitting"')
    condition = r.get("bond_condition", str, "good", lambda v: v in ("good", "other"),
                      'must be "good" or "other"')
    confinement = r.get("bond_confinement", str, "unconfined", lambda v: v in ("unconfined", "stirrups"),
                        'must be "unconfined" or "stirrups"')
    f_cm = r.quantity("bond_f_cm", BOND_STRESS, "Pa")
    c_clear = r.quantity("bond_c_clear", SLIP, "m", BOND_C_CLEAR * phi)
    need = failure == "splitting"
    c_min = r.quantity("bond_c_min", SLIP, "m", ... if need else None)
    c_max = r.quantity("bond_c_max", SLIP, "m", ... if need else None)
    k_tr = r.get("bond_k_tr", float, 0.0, lambda v: 0 <= v <= 1, "must be in [0, 1]")
    for name in ("bond_c_min", "bond_c_max", "bond_k_tr", "bond_confinement"):
        if not need and name in r.table:
            r.fail(name, 'needs bond_failure = "splitting"', r.table[name])
    if need and c_max < c_min:
        r.fail("bond_c_max", f"must be >= bond_c_min ({c_min:g} m)", c_max)
    law = mc2010_bond_parameters(f_cm, phi, failure, condition, confinement, c_clear, c_min, c_max, k_tr)
    law["tau_max"] = r.quantity("bond_tau_max", BOND_STRESS, "Pa", law["tau_max"])
    for name in ("s1", "s2", "s3"):
        law[name] = r.quantity("bond_" + name, SLIP, "m", law[name])
    law["alpha"] = r.get("bond_alpha", float, law["alpha"], lambda v: 0 < v <= 1, "must be in (0, 1]")
    law["tau_f"] = r.get("bond_tau_f", float, law["tau_f"], lambda v: v >= 0, "must be >= 0")
    law["s0"] = r.quantity("bond_s0", SLIP, "m", BOND_S0 * law["s1"])
    law["tol"] = r.get("bond_tol", float, BOND_TOL, lambda v: 0.001 <= v <= 0.5, "must be in [0.001, 0.5]")
    if law["tau_f"] > law["tau_max"]:
        r.fail("bond_tau_f", f"must be <= bond_tau_max ({law['tau_max']:g} Pa)", law["tau_f"])
    for lo, hi in (("s0", "s1"), ("s1", "s2"), ("s2", "s3")):
        if law[hi] < law[lo] or (lo == "s0" and law[hi] == law[lo]):
            r.fail("bond_" + hi, f"must be {'>' if lo == 's0' else '>='} bond_{lo} ({law[lo]:g} m)", law[hi])
    if law["s3"] == law["s2"] and law["tau_f"] != law["tau_max"]:
        r.fail("bond_s3", f"must be > bond_s2 ({law['s2']:g} m) unless bond_tau_f = bond_tau_max", law["s3"])
    return tuple(sorted((k, float(v)) for k, v in law.items()))


def _load_path(r: _Reader, file: Path, dim: int) -> np.ndarray:
    """The polyline of a path file (trimesh); DXF files hold 2D paths only (trimesh drops z,
    so a DXF with a non-zero z is refused rather than flattened)."""
    import trimesh
    rel = r.table["path"]
    if file.suffix.lower() == ".dxf" and _dxf_has_z(file):
        r.fail("path", "a DXF path with non-zero z coordinates (tdem reads DXF paths as 2D)", rel)
    try:
        loaded = trimesh.load(str(file))
        vertices = np.asarray(loaded.vertices, dtype=np.float64)
        entities = loaded.entities
    except Exception:  # noqa: BLE001 - any loader failure is a bad file
        r.fail("path", "not a path trimesh can load", rel)
    if len(entities) != 1:
        r.fail("path", "must hold exactly one polyline", rel)
    points = np.asarray(entities[0].discrete(vertices), dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != dim or len(points) < 2 or \
            not np.all(np.isfinite(points)):
        r.fail("path", f"must be a polyline of {dim}D points", rel)
    return points


def _dxf_has_z(file: Path) -> bool:
    """Whether a DXF file's ENTITIES section gives a non-zero z (group codes 30-38: point z
    coordinates and the elevation)."""
    lines = file.read_text(errors="replace").splitlines()
    pairs = [(c.strip(), v.strip()) for c, v in zip(lines[0::2], lines[1::2])]
    inside = False
    for code, value in pairs:
        if code == "2" and value == "ENTITIES":
            inside = True
        elif code == "0" and value == "ENDSEC":
            inside = False
        elif inside and code in Z_CODES:
            try:
                if float(value) != 0.0:
                    return True
            except ValueError:
                return True
    return False


Z_CODES = {str(c) for c in range(30, 39)}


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


def _plate(r: _Reader, dim: int) -> Plate:
    region = _region(r, dim)
    if region.kind == "point":
        r.fail("region", "a plate needs a face or a box (a point selects one particle, no beam)",
               r.table["region"])
    plate = Plate(region, r.quantity("E", MODULUS, "Pa", 200e9), r.prefix.rstrip("."))
    r.finish()
    return plate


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
        lo, hi = DISPLACEMENT
        if v != 0 and not lo <= abs(v) <= hi:
            r.fail(f"displacement.{k}", f"must be 0 or of magnitude in [{lo:g}, {hi:g}] m", v)
        items.append((k, float(v)))
    if not items or all(v == 0 for _, v in items):
        r.fail("displacement", "must impose at least one non-zero dof", disp)
    r.finish()
    return Load(region, tuple(items))


KINDS = ("fracture", "homogenize", "uniaxial")
# the solver knobs of [analysis] a scene may leave out, and their values then (tdem.prediction.KNOBS)
SOLVER_DEFAULTS = {"criterion": "exact", "residual_tol": 1e-10, "refactor_every": 0, "batch_tolerance": 0.0}


def _analysis(r: _Reader) -> Analysis:
    kind = r.get("kind", str, "fracture", lambda v: v in KINDS,
                 "must be " + ", ".join(f'"{k}"' for k in KINDS))
    a = Analysis(
        kind=kind,
        max_events=r.get("max_events", int, 1000, lambda v: v >= 1, "must be >= 1"),
        stop_force_drop=r.get("stop_force_drop", float, None, lambda v: 0 < v < 1, "must be in (0, 1)"),
        stop_displacement=r.get("stop_displacement", float, None, lambda v: 0 < v <= LENGTH[1],
                                f"must be in (0, {LENGTH[1]:g}] m"),
        criterion=r.get("criterion", str, SOLVER_DEFAULTS["criterion"], lambda v: v in ("exact", "inverse-P"),
                        'must be "exact" or "inverse-P"'),
        residual_tol=r.get("residual_tol", float, SOLVER_DEFAULTS["residual_tol"], lambda v: 0 < v <= 1e-6,
                           "must be in (0, 1e-6]"),
        refactor_every=r.get("refactor_every", int, SOLVER_DEFAULTS["refactor_every"], lambda v: v >= 0,
                              "must be >= 0"),
        batch_tolerance=r.get("batch_tolerance", float, SOLVER_DEFAULTS["batch_tolerance"],
                              lambda v: 0 <= v < 1, "must be in [0, 1)"),
        contact=r.get("contact", str, "none", lambda v: v in ("none", "axial") and
                      (v == "none" or kind != "homogenize"),
                      'must be "none" or "axial" (and "none" for kind = "homogenize")'),
        **_uniaxial_keys(r, kind),
    )
    if a.platens == "friction" and a.contact != "none":
        r.fail("contact", 'platens = "friction" runs with contact = "none"', a.contact)
    r.finish()
    return a


def _uniaxial_keys(r: _Reader, kind: str) -> dict:
    """axis, mode, platens and friction: keys of kind = "uniaxial" only."""
    if kind != "uniaxial":
        for name in ("axis", "mode", "platens", "friction"):
            if name in r.table:
                r.fail(name, 'is a key of kind = "uniaxial" only', r.table[name])
        return {}
    axis = r.get("axis", str, "x", lambda v: v in ("x", "y", "z"), 'must be "x", "y" or "z"')
    out = {"axis": "xyz".index(axis),
           "mode": r.get("mode", str, "tension", lambda v: v in ("tension", "compression"),
                         'must be "tension" or "compression"'),
           "platens": r.get("platens", str, "frictionless", lambda v: v in PLATENS,
                            "must be " + ", ".join(f'"{v}"' for v in PLATENS))}
    out["friction"] = _friction(r, out["platens"], out["mode"])
    return out


PLATENS = ("frictionless", "fixed", "friction")
FRICTION = (0.0, 5.0)                # the Coulomb coefficient of platens = "friction": (0, 5]


def _friction(r: _Reader, platens: str, mode: str) -> float | None:
    """``friction``: required with platens = "friction" (compression only), refused otherwise."""
    if platens != "friction":
        if "friction" in r.table:
            r.fail("friction", 'needs platens = "friction"', r.table["friction"])
        return None
    if mode != "compression":
        r.fail("platens", 'platens with friction are for mode = "compression" (a tension test '
               "glues its platens)", platens)
    if "friction" not in r.table:
        r.fail("friction", 'platens = "friction" needs the friction coefficient', has_value=False)
    lo, hi = FRICTION
    return r.get("friction", float, None, lambda v: lo < v <= hi, f"must be in ({lo:g}, {hi:g}]")


def _check_uniaxial(top: _Reader, analysis: Analysis, dim: int) -> None:
    """A uniaxial test implies its supports and loads, and needs a box along its axis."""
    for name in ("support", "load"):
        if top.table.get(name):
            top.fail(name, 'kind = "uniaxial" implies its supports and loads; remove [[' + name + "]]",
                     has_value=False)
    if analysis.axis >= dim:
        raise TdemError(top.file, "analysis.axis", f"must be an axis of a {dim}D box", "xyz"[analysis.axis])
    for name in ("mesh", "polygon"):
        if "geometry" in top.table and name in top.table["geometry"]:
            raise TdemError(top.file, f"geometry.{name}", 'kind = "uniaxial" needs a box',
                            top.table["geometry"][name])


def _check_uniaxial_cells(file: str, analysis: Analysis, lattice: LatticeSpec) -> None:
    """A strength test needs a free grid layer between its two platens and two grid layers
    across every lateral axis (its nu compares the lateral layers)."""
    cells = list(lattice.cells)
    if cells[analysis.axis] < 3:
        raise TdemError(file, "lattice.cells", f'kind = "uniaxial" needs at least 3 cells along its '
                        f'axis ({"xyz"[analysis.axis]})', cells)
    if min(c for i, c in enumerate(cells) if i != analysis.axis) < 2:
        raise TdemError(file, "lattice.cells", 'kind = "uniaxial" needs at least 2 cells across '
                        "every lateral axis", cells)


FORCE = (1e-3, 1e12)                 # N: a service force
TENSILE_STRENGTH = (1e3, 1e9)        # Pa: f_ct for the code checks (as calibrate's --ft)


def _output(r: _Reader) -> Output:
    o = Output(r.get("every", int, 50, lambda v: v >= 1, "must be >= 1"),
               r.get("vtu", bool, True), r.get("render", bool, True),
               r.quantity("service_force", FORCE, "N", None),
               r.quantity("f_ct", TENSILE_STRENGTH, "Pa", None),
               r.quantity("E_c", MODULUS, "Pa", None))
    for name in ("f_ct", "E_c"):
        if name in r.table and o.service_force is None:
            r.fail(name, "needs service_force (the force of the code checks it enters)",
                   r.table[name])
    r.finish()
    return o


def with_service_force(scene: Scene, force: float, file: str = "command line",
                       key: str = "--service-force") -> Scene:
    """The scene with output.service_force = force (checked as the scene key is); its digest
    then covers the force, so that a run resumes only with the force it started with."""
    lo, hi = FORCE
    if not (math.isfinite(force) and lo <= force <= hi):
        raise TdemError(file, key, f"must be a force in [{lo:g}, {hi:g}] N", force)
    digest = hashlib.sha256(f"{scene.digest}\0service_force={force!r}".encode()).hexdigest()
    return replace(scene, output=replace(scene.output, service_force=float(force)), digest=digest)


def bar_points_key(bar: Rebar, file: str) -> tuple[str, object]:
    """(key, value) an error about a bar's polyline names: ``points`` and the points, or, for a
    bar read from a path file, ``path`` and the file as the scene names it (relative to the
    scene's folder)."""
    if bar.source is None:
        return bar.key + ".points", bar.points.tolist()
    return bar.key + ".path", os.path.relpath(bar.source, Path(file).parent)


def _check_inside(file, geometry: Geometry, rebars, supports, loads, dim):
    """Box scenes: rebars and region boxes/points must lie in (or touch) the solid."""
    if geometry.box is None:
        return
    box = np.asarray(geometry.box)
    tol = 1e-9 * box.max()
    for bar in rebars:
        if np.any(bar.points < -tol) or np.any(bar.points > box + tol):
            key, value = bar_points_key(bar, file)
            raise TdemError(file, key, "rebar leaves the solid [0, box]", value)
        if bar.diameter >= box.min():
            raise TdemError(file, bar.key + ".diameter", f"must be smaller than the box's "
                            f"smallest side ({box.min():g} m)", bar.diameter)
    check_points_inside(file, (*supports, *loads), np.zeros(dim), box)


def check_points_inside(file, items, lo: np.ndarray, hi: np.ndarray) -> None:
    """Point regions of ``items`` (supports, loads, plates) must lie in the solid's bounds
    [lo, hi] (a mesh solid's bounding box), to a relative 1e-9."""
    tol = 1e-9 * float(np.max(hi - lo))
    for item in items:
        reg = item.region
        if reg.kind == "point" and (np.any(np.asarray(reg.point) < lo - tol) or
                                    np.any(np.asarray(reg.point) > hi + tol)):
            raise TdemError(file, reg.key + ".point", "point lies outside the solid", list(reg.point))
