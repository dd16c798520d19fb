"""The layout of the code: the tdem import graph (lazy imports included) has no
cycle and never goes from a lower pipeline stage to a higher one; the studies (tdem/studies) are a
floor above the engine, and no engine module imports them; tests import the library, never a
tool; tools do not import the tests' helpers; functions stay small."""
from __future__ import annotations

import ast
import re
import statistics
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# scene -> lattice -> model -> events -> results (run.py writes the outputs: results) -> cli
STAGES = {
    "errors": 0, "scene": 0, "backend": 0, "outline": 0, "references": 0, "testcache": 0,
    "geometry": 1, "lattice": 1,
    "beams": 2, "model": 2, "assembly": 2, "facet_law": 2, "bond": 2,
    "kernels": 3, "solver": 3, "cracks": 3, "homogenize": 3, "calibrate": 3,
    # the laws of the event loop (tdem/laws): below the loop that asks them
    "laws.base": 3, "laws.__init__": 3, "laws.strain": 3, "laws.sawtooth": 3, "laws.steel": 3, "laws.contact": 3,
    "laws.friction": 3, "laws.bond": 3,
    "traction": 3, "laws.traction": 3,
    "prediction": 3,
    "io": 3, "outdir": 3, "material": 3, "platens": 3, "writer": 3, "fracture_test": 3,
    "run": 4, "checkpoint": 4, "results": 4, "metrics": 4, "figures": 4,
    "plots": 4, "render": 4, "forces": 4, "record": 4, "interactive": 4, "report_page": 4,
    "traction_fit": 4,
    "crack_cover": 4,
    "sweep": 5, "cli": 5, "__init__": 5,
}
# the studies: above every engine stage (they drive the engine; it never imports them)
STUDIES = {
    "__init__": 6, "variants": 6, "report": 6, "structural": 6, "structural_figures": 6,
    "members": 6, "peer": 6, "bond_tie": 6, "deflection": 6,
    "batch": 7, "knobs": 7, "knob_figures": 7, "tables": 7,
}
STAGES.update({f"studies.{name}": stage for name, stage in STUDIES.items()})


SUBPACKAGES = ("studies", "laws")


def _module_key(parts: list[str]) -> str | None:
    """'x' for tdem.x, 'studies.x' for tdem.studies.x, 'studies' for the package itself (and
    'laws.x', 'laws.__init__' for tdem.laws)."""
    if len(parts) < 2 or parts[0] != "tdem":
        return None
    if parts[1] == "studies":
        return "studies." + parts[2] if len(parts) > 2 else "studies"
    if parts[1] == "laws":
        return "laws." + parts[2] if len(parts) > 2 else "laws.__init__"
    return parts[1]


def _targets(node: ast.ImportFrom, package: list[str]) -> list[list[str]]:
    """The dotted module paths an ImportFrom reaches (a name of a package counts as a module,
    unless it is a name the package itself defines: the laws' base class, their codes)."""
    base = package[:len(package) - node.level + 1] if node.level else []
    full = base + (node.module.split(".") if node.module else [])
    if full in (["tdem"], ["tdem", "studies"], ["tdem", "laws"]):
        subs = {p.stem for p in (ROOT / Path(*full)).glob("*.py")}
        names = [a.name for a in node.names]
        return [full + [n] if n in subs else full for n in names]
    return [full]


def tdem_imports(path: Path) -> set[str]:
    """tdem modules a file imports, at any depth (function-level imports too), as STAGES keys."""
    package = ["tdem", path.parent.name] if path.parent.name in SUBPACKAGES else ["tdem"]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            found = _targets(node, package)
        elif isinstance(node, ast.Import):
            found = [a.name.split(".") for a in node.names]
        else:
            continue
        out.update(k for k in map(_module_key, found) if k)
    return out


def _key(path: Path) -> str:
    return f"{path.parent.name}.{path.stem}" if path.parent.name in SUBPACKAGES else path.stem


def modules() -> list[Path]:
    return sorted((ROOT / "tdem").glob("*.py")) + [p for sub in SUBPACKAGES
                                                   for p in sorted((ROOT / "tdem" / sub).glob("*.py"))]


def graph() -> dict[str, set[str]]:
    return {_key(p): tdem_imports(p) & set(STAGES) for p in modules()}


def test_every_module_has_a_stage():
    assert set(graph()) == set(STAGES)


def test_the_engine_never_imports_the_studies():
    """No module of tdem/ outside tdem/studies imports tdem.studies or one of its modules."""
    bad = {p.name: sorted(k for k in tdem_imports(p) if k.startswith("studies"))
           for p in sorted((ROOT / "tdem").glob("*.py"))}
    assert {name: deps for name, deps in bad.items() if deps} == {}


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
    tools = {p.stem for p in (ROOT / "tools").rglob("*.py")} | {"tools"}
    for p in (ROOT / "tests").glob("*.py"):
        assert not (_imported_names(p) & tools), p.name
    for p in (ROOT / "tools").rglob("*.py"):
        assert not (_imported_names(p) & {"helpers", "conftest", "tests"}), p.name


def test_tools_are_grouped_and_edit_no_import_path():
    """Tools live in tools/bench (benchmarks), tools/validate (validation runs) or tools/dev
    (the behaviour guard, fault injection, figures), beside the set-up scripts; none edits
    sys.path (they import the installed package, and their own folder's modules)."""
    assert sorted(p.name for p in (ROOT / "tools").glob("*.py")) == []
    for p in (ROOT / "tools").rglob("*.py"):
        assert p.parent.name in ("bench", "validate", "dev"), p
        assert "sys.path" not in p.read_text(), p


def function_lengths(folder: Path) -> list[int]:
    """Lines of every function and method (def line to last line, docstring included)."""
    out = []
    for p in folder.rglob("*.py"):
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
    |\bprevious\s+(?:version|session|stop|path)\b
    |\b(?:at|from|since)\s+commit\s+[0-9a-f]{7,40}\b
    |\bhelp[e]rs?\s+(?:agent|branch)s?\b|\bwork[t]rees?\b""", re.I | re.X)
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


def test_the_event_loop_names_no_law():
    """The event loop asks the registered laws; no law's name, op code or state is spelled in
    its code (docstrings and comments aside)."""
    tree = ast.parse((ROOT / "tdem" / "prediction.py").read_text())
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)} | \
        {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)} | \
        {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)
         and len(n.value) < 40}
    words = ("yield", "tooth", "soften", "sawtooth", "steel", "contact", "spring_dof")
    assert sorted(n for n in names if any(w in n.lower() for w in words)) == []
