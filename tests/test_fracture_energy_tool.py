"""tools/validate/fracture_energy.py: a 3D run writes its own sections of docs/validation.md
(never the 2D ones), and a --GF fit out of reach is reported as the command's error line."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from tdem.errors import TdemError
from tdem.studies.report import replace_titled_section

TOOL = Path(__file__).resolve().parents[1] / "tools" / "validate" / "fracture_energy.py"


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("fracture_energy_tool", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_2d_titles_are_the_documented_ones_and_3d_has_its_own(tool):
    assert tool.section_title(2) == "Fracture energy identified"
    assert tool.section_title(2, True) == "Fracture energy identified: the facet-traction criterion"
    assert tool.section_title(3) == "Fracture energy identified in 3D"
    assert tool.section_title(3, True) == "Fracture energy identified in 3D: the facet-traction criterion"


def test_a_3d_section_leaves_the_2d_sections_as_they_are(tool, tmp_path):
    doc = tmp_path / "validation.md"
    for facet in (False, True):
        replace_titled_section(doc, tool.section_title(2, facet), f"2D body {facet}")
    before = doc.read_text()
    for facet in (False, True):
        replace_titled_section(doc, tool.section_title(3, facet), f"3D body {facet}")
    text = doc.read_text()
    assert text.startswith(before.rstrip("\n"))
    assert text.count("2D body") == 2 and text.count("3D body") == 2


def test_a_fit_out_of_reach_gives_the_error_line_with_its_progress_and_times(tool):
    def run(progress):
        progress("fracture test 1: G_F 9.98 J/m^2")
        raise TdemError("command line", "--GF", "out of reach", 140.5)
    r = tool.timed(run)
    assert r["error"] == "error: command line: --GF: out of reach, got 140.5"
    assert r["progress"] == ["fracture test 1: G_F 9.98 J/m^2"]
    assert r["seconds"] >= 0 and r["cpu_seconds"] >= 0
    ok = tool.timed(lambda progress: {"G_F": 1.0})
    assert ok["G_F"] == 1.0 and "error" not in ok
