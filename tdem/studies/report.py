"""Reports: what a measurement ran on, Markdown templates rendered with Jinja2, and the marked
sections of the docs that the tools rewrite."""
from __future__ import annotations

import json
import os
import platform
import subprocess
import time
from pathlib import Path

import jinja2
import numpy as np

from .. import io


def _lscpu() -> dict:
    """The fields of ``lscpu`` (empty where it is missing)."""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return {}
    pairs = (line.split(":", 1) for line in out.splitlines() if ":" in line)
    return {k.strip(): v.strip() for k, v in pairs}


def _memory_gib() -> float | None:
    """Total memory from /proc/meminfo, GiB (one decimal), or None."""
    try:
        kib = Path("/proc/meminfo").read_text().split("\n")[0].split()[1]
        return round(int(kib) / 2**20, 1)
    except (OSError, IndexError, ValueError):
        return None


def versions() -> dict:
    """Versions of Python and of the numerical packages tdem stands on."""
    import numpy
    import scipy
    out = {"python": platform.python_version(), "numpy": numpy.__version__, "scipy": scipy.__version__}
    for mod in ("taichi", "sksparse"):
        try:
            ver = __import__(mod).__version__
        except (ImportError, AttributeError):
            continue
        out[mod] = ".".join(map(str, ver)) if isinstance(ver, tuple) else str(ver)
    return out


def git_state(root: Path) -> tuple[str, str]:
    """The short commit of ``root`` and the uncommitted changes under its tdem/ ("?" if no git)."""
    def git(*args):
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True,
                              check=False).stdout.strip()
    try:
        return git("rev-parse", "--short", "HEAD"), git("status", "--short", "tdem").replace("\n", "; ")
    except OSError:
        return "?", ""


def cpu_id(fields: dict) -> str:
    """"family F model M stepping S, SIMD" from ``lscpu``'s fields: which generation a CPU whose
    model name is only its brand ("AMD EPYC") is, and its widest vector extension (an AVX-512
    and an AVX2 machine run other code paths, with other timings and other last bits); "" where
    lscpu gives none of them."""
    gen = " ".join(f"{name} {fields[key]}" for key, name in
                   (("CPU family", "family"), ("Model", "model"), ("Stepping", "stepping"))
                   if fields.get(key))
    flags = set(fields.get("Flags", "").split())
    simd = next((x for x in ("avx512f", "avx2", "sse4_2") if x in flags), "")
    return ", ".join(x for x in (gen, simd.replace("avx512f", "avx512")) if x)


def machine(root: Path | None = None) -> dict:
    """What the numbers were measured on: CPU model, generation and count, memory, load,
    versions, thread settings, kernel release, date, and (with ``root``) the git commit of that
    checkout."""
    f = _lscpu()
    info = {"model": f.get("Model name", platform.processor() or "unknown"), "cpu_id": cpu_id(f),
            "cpus": int(f.get("CPU(s)", os.cpu_count() or 0)),
            "threads_per_core": f.get("Thread(s) per core", "?"), "memory_gib": _memory_gib(),
            "loadavg_start": list(os.getloadavg()), "versions": versions(),
            "release": platform.release(), "date": time.strftime("%Y-%m-%d %H:%M"),
            "threads_env": {k: os.environ[k] for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")
                            if k in os.environ}}
    if root is not None:
        info["commit"], info["tdem_dirty"] = git_state(root)
    return info


def cpu_line(info: dict) -> str:
    """"model, N logical cores, Linux release, Python version" of a :func:`machine` dict."""
    return (f"{_model(info)}, {info['cpus']} logical cores, Linux {info['release']}, "
            f"Python {info['versions']['python']}")


def _model(info: dict) -> str:
    """The CPU's model name, with its generation and SIMD in brackets where known."""
    return f"{info['model']} ({info['cpu_id']})" if info.get("cpu_id") else info["model"]


def machine_line(info: dict) -> str:
    """"Machine: model, cores, memory, load; versions; thread settings." of a :func:`machine` dict."""
    v = info["versions"]
    load = ", ".join(f"{x:.1f}" for x in info["loadavg_start"])
    env = ", ".join(f"{k}={x}" for k, x in info["threads_env"].items()) or "thread counts at defaults"
    return (f"Machine: {_model(info)}, {info['cpus']} cores, {info.get('memory_gib')} GiB, shared "
            f"with other jobs (load average at start {load}); Python {v['python']}, numpy "
            f"{v['numpy']}, scipy {v['scipy']}, taichi {v.get('taichi', '?')}, scikit-sparse "
            f"{v.get('sksparse', '?')}; {env}.")


def pct(a: float, b: float) -> str:
    """The relative difference a / b - 1 as a signed percentage with one decimal ("+1.2 %")."""
    return f"{(a / b - 1) * 100:+.1f} %"


def _fmt(value, spec: str) -> str:
    """Jinja filter ``f``: ``{{ x|f(".3f") }}`` is ``format(x, ".3f")``."""
    return format(value, spec)


def environment(folder: Path) -> jinja2.Environment:
    """The Jinja2 environment of the report templates in ``folder``: strict (an undefined name
    is an error), block tags take their line with them; filters ``f`` (format) and ``mean``,
    global ``pct``."""
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(folder)), trim_blocks=True,
                             lstrip_blocks=True, keep_trailing_newline=True,
                             undefined=jinja2.StrictUndefined, autoescape=False)
    env.filters["f"] = _fmt
    env.filters["mean"] = lambda values: float(np.mean(values))
    env.globals["pct"] = pct
    return env


def render(template: str | Path, **values) -> str:
    """Render the Markdown template file ``template`` with ``values``."""
    template = Path(template)
    return environment(template.parent).get_template(template.name).render(**values)


def replace_section(path: Path, text: str, tag: str) -> None:
    """Rewrite the part of ``path`` between ``<!-- tag:begin -->`` and ``<!-- tag:end -->``
    (the markers are added at the end of the file if missing); the rest stays as it is."""
    path = Path(path)
    begin, end = f"<!-- {tag}:begin -->", f"<!-- {tag}:end -->"
    old = path.read_text() if path.is_file() else ""
    if begin not in old or end not in old:
        old = old.rstrip("\n") + ("\n\n" if old.strip() else "") + f"{begin}\n{end}\n"
    head, rest = old.split(begin, 1)
    _, tail = rest.split(end, 1)
    io.atomic_write(path, (head + begin + "\n" + text.strip("\n") + "\n" + end + tail).encode())


def replace_titled_section(path: Path, title: str, body: str) -> None:
    """Rewrite the section ``## title`` of ``path`` (up to the next ``# `` or ``## `` header or
    ``<!-- `` marker line), or add it at the end; the rest stays as it is."""
    path = Path(path)
    lines = (path.read_text() if path.is_file() else "").splitlines(keepends=True)
    block = [f"## {title}\n", "\n", *(body.strip() + "\n").splitlines(keepends=True), "\n"]
    k = next((i for i, line in enumerate(lines) if line.rstrip("\n") == f"## {title}"), None)
    if k is None:
        lines += (["\n"] if lines and lines[-1].strip() else []) + block
    else:
        end = next((j for j in range(k + 1, len(lines)) if lines[j].startswith(("# ", "## ", "<!-- "))), len(lines))
        lines[k:end] = block
    io.atomic_write(path, ("".join(lines).rstrip("\n") + "\n").encode())


class JsonCache:
    """Results of slow runs kept in a JSON file by key: ``get(key, fn)`` computes ``fn()`` once,
    writes the file at once, and returns the stored value ever after."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.data = json.loads(self.path.read_text()) if self.path.is_file() else {}

    def get(self, key: str, fn):
        if key not in self.data:
            self.data[key] = fn()
            self.path.parent.mkdir(parents=True, exist_ok=True)
            io.atomic_write(self.path, json.dumps(self.data, indent=1).encode())
        return self.data[key]


def table_tag(path: str | Path) -> str:
    """A short digest of a TOML table's values (its comment lines left out): a study keeps a run
    in its cache under it, so a table fitted again is run again."""
    import hashlib
    lines = Path(path).read_text().splitlines()
    body = "\n".join(line for line in lines if not line.lstrip().startswith("#"))
    return hashlib.sha256(body.encode()).hexdigest()[:10]
