"""Finished virtual tests kept on disk, so that a killed `tdem calibrate` resumes where it stopped.

A calibration is a chain of deterministic virtual tests (a strength prism of one seed, one
concrete, one mode; a fracture-energy box): the same inputs on the same machine give the same
bytes. Each finished test is stored under a digest of its inputs and of everything else its
result depends on: tdem's own sources, the versions of the numerical libraries, the CPU and the
thread settings. A rerun of the same command then reads the tests it had finished and computes
only the rest; a changed source, library or machine misses the cache and computes afresh.

``with caching(directory):`` turns the cache on for the tests run inside it (the command line
does, docs/user-guide.md "Calibrate resumes"); without it every test is computed.
"""
from __future__ import annotations

import ast
import contextlib
import contextvars
import hashlib
import json
import os
import platform
import sys
import tempfile
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

CACHE_ENV = "TDEM_CACHE_DIR"        # the default folder's override
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "TI_CPU_MAX_NUM_THREADS",
              "TDEM_SOLVER_THREADS")
_ACTIVE: contextvars.ContextVar = contextvars.ContextVar("tdem_test_cache", default=None)
COST = "__cost__"                   # a stored test's (wall, CPU) seconds when it was computed


def default_directory() -> Path:
    """$TDEM_CACHE_DIR, else $XDG_CACHE_HOME/tdem/tests, else ~/.cache/tdem/tests."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "tdem" / "tests"


@dataclass
class Reads:
    """What a ``caching`` block read: the tests found, and the wall and CPU seconds they had cost
    when they were computed (so that a resumed fit can state what it cost in all)."""
    tests: int = 0
    seconds: float = 0.0
    cpu_seconds: float = 0.0


@contextlib.contextmanager
def caching(directory: str | Path | None):
    """Virtual tests inside the block are read from and written to ``directory`` (None: off);
    yields the block's Reads."""
    reads = Reads()
    token = _ACTIVE.set(None if directory is None else (Path(directory), reads))
    try:
        yield reads
    finally:
        _ACTIVE.reset(token)


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


# The modules a virtual test runs: the lattice it is built from, the model, the test loops
# (tdem.material, tdem.fracture_test). Their sources and those of every tdem module they import,
# at any depth, are part of the environment; the modules that only drive tests (calibrate,
# traction_fit, the command line, the studies) are not, so that a change to a fit's strategy
# keeps the tests it has finished.
TEST_ROOTS = ("lattice", "model", "material", "fracture_test")


def _module_file(root: Path, parts: list[str]) -> Path | None:
    base = root.joinpath(*parts)
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def _imports(root: Path, path: Path) -> set[Path]:
    """The tdem source files ``path`` imports (relative or as tdem.x, at any depth of the file:
    function-level imports too), each package's __init__ with its modules."""
    package = list(path.relative_to(root).parent.parts)
    out = set()
    for node in ast.walk(ast.parse(path.read_bytes())):
        targets = []
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
            elif node.module and node.module.split(".")[0] == "tdem":
                base = []
            else:
                continue
            mod = (node.module or "").split(".")
            mod = mod[1:] if not node.level and mod[0] == "tdem" else [m for m in mod if m]
            targets.append(base + mod)
            targets += [base + mod + [a.name] for a in node.names]
        elif isinstance(node, ast.Import):
            targets += [a.name.split(".")[1:] for a in node.names if a.name.split(".")[0] == "tdem"]
        for parts in targets:
            for k in range(1, len(parts) + 1):      # a package's __init__ runs before its module
                found = _module_file(root, parts[:k])
                if found is not None:
                    out.add(found)
    return out


def test_sources() -> list[Path]:
    """The source files a virtual test's bytes depend on: TEST_ROOTS and their import closure,
    with the CHOLMOD shim (its C source and the built library)."""
    root = Path(__file__).resolve().parent
    todo = [_module_file(root, [name]) for name in TEST_ROOTS]
    seen: set[Path] = set()
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        todo += sorted(_imports(root, path) - seen)
    shim = [root / name for name in ("_cholmod.c", "_cholmod.so") if (root / name).is_file()]
    return sorted(seen) + shim


@lru_cache(maxsize=1)
def environment() -> str:
    """The digest of what a test's bytes depend on besides its inputs: tdem's sources that run
    it (test_sources), Python's and the numerical libraries' versions, the CPU, the core count
    and the thread settings."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for path in test_sources():
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    from importlib import metadata
    for name in ("numpy", "scipy", "taichi", "scikit-sparse"):
        try:
            version = metadata.version(name)
        except metadata.PackageNotFoundError:
            version = "-"
        h.update(f"{name}={version}\0".encode())
    h.update(f"{sys.version}\0{platform.machine()}\0{_cpu()}\0{os.cpu_count()}\0".encode())
    h.update("".join(f"{k}={os.environ.get(k, '')}\0" for k in THREAD_ENV).encode())
    return h.hexdigest()


def _key_text(value) -> str:
    """Inputs as canonical JSON: floats by repr (exact), arrays by dtype, shape and bytes."""
    def plain(v):
        if isinstance(v, dict):
            return {str(k): plain(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        if isinstance(v, np.ndarray):
            return {"ndarray": [str(v.dtype), list(v.shape), hashlib.sha256(
                np.ascontiguousarray(v).tobytes()).hexdigest()]}
        if isinstance(v, (float, np.floating)):
            return {"float": repr(float(v))}
        if isinstance(v, np.integer):
            return int(v)
        return v
    return json.dumps(plain(value), sort_keys=True)


def _arch() -> str:
    """The Taichi backend the kernels run on ("-" before Taichi starts)."""
    ti = sys.modules.get("taichi")
    try:
        return str(ti.lang.impl.current_cfg().arch) if ti is not None else "-"
    except AttributeError:
        return "-"


def digest(kind: str, key) -> str:
    """The file name of a test: its kind and the digest of its inputs, the environment and the
    Taichi backend."""
    text = f"{kind}\0{_key_text(key)}\0{environment()}\0{_arch()}"
    return f"{kind}-{hashlib.sha256(text.encode()).hexdigest()[:32]}"


def _save(path: Path, result: dict) -> None:
    """A dict of scalars, strings, small dicts and numpy arrays, written atomically (npz)."""
    arrays = {k: v for k, v in result.items() if isinstance(v, np.ndarray)}
    rest = {k: v for k, v in result.items() if k not in arrays}
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".part-", suffix=".npz")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays, __rest__=np.array(json.dumps(rest, default=_scalar)))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _scalar(v):
    if isinstance(v, np.generic):
        return v.item()
    raise TypeError(f"a {type(v).__name__} cannot be cached")


def _load(path: Path) -> dict | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            out = json.loads(str(z["__rest__"]))
            out.update({k: z[k] for k in z.files if k != "__rest__"})
        return out
    except (OSError, ValueError, KeyError, json.JSONDecodeError):
        return None                 # unreadable (a foreign or damaged file): computed again


def cached(kind: str, key, compute) -> dict:
    """``compute()`` (a dict), or its stored result when the cache is on and holds it.

    ``key``: the test's inputs (plain values, dataclass dicts, arrays). A result that cannot be
    stored (a full disk, a read-only folder) is returned all the same; the next run computes it
    again."""
    active = _ACTIVE.get()
    if active is None:
        return compute()
    directory, reads = active
    path = directory / f"{digest(kind, key)}.npz"
    if path.is_file():
        hit = _load(path)
        if hit is not None:
            wall, cpu = hit.pop(COST, (0.0, 0.0))
            reads.tests, reads.seconds, reads.cpu_seconds = (reads.tests + 1, reads.seconds + wall,
                                                             reads.cpu_seconds + cpu)
            return hit
    t, cpu = time.perf_counter(), time.process_time()
    result = compute()
    cost = [time.perf_counter() - t, time.process_time() - cpu]
    with contextlib.suppress(OSError):
        _save(path, result | {COST: cost})
    return result
