"""The layout of the code: the tdem import graph (lazy imports included) has no
cycle and never goes from a lower pipeline stage to a higher one; tests import the library, never
a tool; tools do not import the tests' helpers; functions stay small."""
from __future__ import annotations

import ast
import re
import statistics
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# scene -> lattice -> model -> events -> results (run.py writes the outputs: results) -> cli
STAGES = {
    "errors": 0, "scene": 0, "backend": 0,
    "geometry": 1, "lattice": 1,
    "beams": 2, "model": 2, "assembly": 2,
    "kernels": 3, "solver": 3, "prediction": 3, "contact": 3, "cracks": 3, "homogenize": 3, "calibrate": 3,
    "io": 3, "outdir": 3, "material": 3,
    "run": 4, "results": 4, "metrics": 4, "references": 4, "variants": 4, "figures": 4,
    "plots": 4, "render": 4, "report": 4, "structural": 4, "structural_figures": 4, "members": 4,
    "peer": 4, "forces": 4, "record": 4, "interactive": 4, "report_page": 4,
    "sweep": 5, "batch": 5, "knobs": 5, "knob_figures": 5, "tables": 5, "cli": 5, "__init__": 5,
}


def tdem_imports(path: Path) -> set[str]:
    """tdem modules a file imports, at any depth (function-level imports too)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level == 1:                            # from .x import y / from . import x
                out.update([mod.split(".")[0]] if mod else [a.name for a in node.names])
            elif mod == "tdem":
                out.update(a.name for a in node.names)
            elif mod.startswith("tdem."):
                out.add(mod.split(".")[1])
        elif isinstance(node, ast.Import):
            out.update(a.name.split(".")[1] for a in node.names if a.name.startswith("tdem."))
    return out


def graph() -> dict[str, set[str]]:
    return {p.stem: tdem_imports(p) & set(STAGES) for p in sorted((ROOT / "tdem").glob("*.py"))}


def test_every_module_has_a_stage():
    assert set(graph()) == set(STAGES)


def test_no_import_from_a_lower_stage_to_a_higher_one():
    bad = [(a, b) for a, deps in graph().items() for b in deps if STAGES[b] > STAGES[a]]
    assert bad == []


def test_no_import_cycle():
    g = graph()
    state: dict[str, int] = {}

    def visit(node, path):
        state[node] = 1
        for nxt in sorted(g[node]):
            if state.get(nxt) == 1:
                raise AssertionError(f"import cycle: {' -> '.join(path + [nxt])}")
            if nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = 2

    for node in sorted(g):
        if node not in state:
            visit(node, [node])


def _imported_names(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module.split(".")[0])
        elif isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
    return names


def test_tests_import_no_tool_and_tools_no_test_helper():
    tools = {p.stem for p in (ROOT / "tools").glob("*.py")}
    for p in (ROOT / "tests").glob("*.py"):
        assert not (_imported_names(p) & tools), p.name
    for p in (ROOT / "tools").glob("*.py"):
        assert not (_imported_names(p) & {"helpers", "conftest", "tests"}), p.name


def function_lengths(folder: Path) -> list[int]:
    """Lines of every function and method (def line to last line, docstring included)."""
    out = []
    for p in folder.glob("*.py"):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                out.append(node.end_lineno - node.lineno + 1)
    return out


def test_median_function_length():
    """The library's median function is at most 10 lines."""
    assert statistics.median(function_lengths(ROOT / "tdem")) <= 10


# Words that tell how the code was made rather than what it is: issue numbers, the numbered
# stops of a piece of work, code review, what came before a change.
HISTORY = re.compile(r"""\bissues?\s+\#?[0-9]+
    |\b(?:this|previous|next|first|second|third|fourth|fifth|sixth|seventh|eighth|ninth
       |tenth|eleventh|twelfth)\s+stop(?:'s)?\b
    |\breviewers?\b
    |\bbefore\s+this\s+(?:issue|stop|change)\b
    |\bcam[p]aigns?\b
    |\bthe\s+(?:\w+\s+)?issue's\b
    |\bprevious\s+(?:version|session|stop|path)\b""", re.I | re.X)
TEXT_SUFFIXES = {".md", ".py", ".toml", ".c", ".sh", ".txt", ".cfg", ".json"}
PENDING: set[str] = set()      # files left out of the history scan (none)


def documented_files() -> list[Path]:
    """README.md and the text files of docs/, scenes/, tdem/, tools/ and tests/."""
    files = [ROOT / "README.md"]
    for folder in ("docs", "scenes", "tdem", "tools", "tests"):
        files += [p for p in sorted((ROOT / folder).rglob("*"))
                  if p.is_file() and p.suffix in TEXT_SUFFIXES and "__pycache__" not in p.parts]
    return files


def test_no_file_tells_how_the_code_was_made():
    """Docs, comments and messages describe the software as it is, not its development."""
    hits = []
    for p in documented_files():
        rel = p.relative_to(ROOT).as_posix()
        if rel in PENDING:
            continue
        for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
            if HISTORY.search(line):
                hits.append(f"{rel}:{n}: {line.strip()}")
    assert hits == []
