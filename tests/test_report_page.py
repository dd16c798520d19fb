"""tdem report (tdem.report_page): the page of a finished run, its hand values, bad input; the
page and the interactive 3D view opened in a headless browser (chromium), which must draw them
and report no JavaScript error."""
from __future__ import annotations

import base64
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from tdem import references
from tdem.errors import TdemError
from tdem.report_page import main, write_report
from tdem.run import run_scene
from tdem.scene import load_scene

# a small beam in three-point bending with a calibrated concrete (its calibrate header kept)
BEAM = """name = "report-beam"
dim = 2
seed = 1

[geometry]
box = [0.4, 0.1]
thickness = 0.05

[lattice]
cells = [40, 10]

[[rebar]]
points = [[0.0, 0.02], [0.4, 0.02]]
diameter = 0.008
f_y = 500e6

[[support]]
region = { point = [0.02, 0.0] }
fix = ["ux", "uy"]

[[support]]
region = { point = [0.38, 0.0] }
fix = ["uy"]

[[load]]
region = { point = [0.2, 0.1] }
displacement = { uy = -1.0e-4 }

[analysis]
max_events = 60

[output]
every = 20
vtu = false
render = false

# tdem calibrate --dim 2 --cell 0.01 --E 32e9 --nu 0.2 --ft 2.6e6 --fc 39e6 --seeds 3 -o mivelaz_2d.toml
# measured: E 3.2e+10 Pa, nu 0.2, f_t 2.6e+06 Pa, f_c 3.9e+07 Pa, G_F 21.32 J/m^2 (mean of 3 seeds, cell 0.01 m, 36 s)
[concrete]
E_b = 39773562695.866264
alpha = 0.7599653427403685
eps_cr = 9.866825521105612e-05
theta_cr = 0.011160061588942168
nu_b = 0.2
"""

PRISM = """name = "report-prism"
dim = 3
seed = 1

[geometry]
box = [0.4, 0.1, 0.1]

[lattice]
cells = [16, 4, 4]

[concrete]
E_b = 40e9
alpha = 0.85
eps_cr = 1.2e-4
theta_cr = 8.0e-4

[[support]]
region = "x_min"
fix = ["ux"]

[[support]]
region = { point = [0.0, 0.0, 0.0] }
fix = ["ux", "uy", "uz", "rx", "ry", "rz"]

[[load]]
region = "x_max"
displacement = { ux = 1.0e-5 }

[analysis]
max_events = 40

[output]
every = 20
vtu = false
render = true
"""

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (tools/setup.sh "
                                    "installs it: apt-get install chromium)")


def make_run(folder: Path, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "scene.toml").write_text(text)
    out = folder / "out"
    run_scene(load_scene(folder / "scene.toml"), out)
    return out


@pytest.fixture(scope="module")
def beam(tmp_path_factory) -> Path:
    return make_run(tmp_path_factory.mktemp("beam"), BEAM)


@pytest.fixture(scope="module")
def prism(tmp_path_factory) -> Path:
    return make_run(tmp_path_factory.mktemp("prism"), PRISM)


def browser(url: str, *args: str, budget_ms: int = 4000) -> subprocess.CompletedProcess:
    """Headless chromium on ``url`` with its console messages on stderr, its profile and cache
    in a temporary folder (none left in the user's ~/.cache)."""
    with tempfile.TemporaryDirectory() as home:
        cmd = [CHROMIUM, "--headless", "--disable-gpu", "--no-sandbox", "--enable-logging=stderr",
               "--v=0", f"--virtual-time-budget={budget_ms}", f"--user-data-dir={home}/profile",
               *args, url]
        env = dict(os.environ, HOME=home, XDG_CACHE_HOME=f"{home}/cache",
                   XDG_CONFIG_HOME=f"{home}/config")
        return subprocess.run(cmd, capture_output=True, text=True, timeout=60, env=env)


def console_errors(stderr: str) -> list[str]:
    """The page's console messages that are errors (chromium logs them as CONSOLE lines)."""
    return [line for line in stderr.splitlines() if ":CONSOLE" in line and
            re.search(r"Uncaught|Error|error", line)]


def test_report_holds_the_scene_concrete_results_and_pictures(beam):
    path = write_report(beam)
    assert path == beam / "report.html"
    text = path.read_text()
    for needle in ("report-beam", "40 \u00d7 10", "Calibrated by", "--ft 2.6e6", "at the cell size 0.01 m",
                   "E_b", "first cracking", "Stop:", "reached the event limit (60 events)",
                   "flexural load", "Reactions", "support[0]"):
        assert needle in text, needle
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', text)
    assert len(images) >= 2                      # the curve and a crack map at least
    assert all(base64.b64decode(b)[:8] == b"\x89PNG\r\n\x1a\n" for b in images)
    assert not re.search(r'(src|href)="(https?:|//)', text)     # nothing fetched from elsewhere


def test_report_flexural_hand_value_is_the_references(beam):
    """4 A_s f_y (d - a/2) / L for the bar (8 mm at 20 mm), b = 50 mm, L = 0.36 m between the
    supports' particles, f_c the calibration target."""
    from tdem.report_page import hand_values, read_run
    rows = {r[0]: r for r in hand_values(read_run(beam))}
    lat = read_run(beam).lat
    xs = [lat.points[np.argmin(np.sum((lat.points - p) ** 2, axis=1)), 0] for p in ([0.02, 0.0], [0.38, 0.0])]
    want = references.flexural_load(np.pi * 0.008 ** 2 / 4, 500e6, 0.08, 0.05, 39e6, xs[1] - xs[0])
    assert rows["flexural load (bars yield)"][1] == f"{want / 1e3:.4g} kN"
    assert {"stiffness before cracking", "cracking load"} <= set(rows)


def test_report_of_a_folder_that_is_no_finished_run_is_refused(tmp_path, beam, capsys):
    with pytest.raises(TdemError, match="not a finished tdem run folder"):
        write_report(tmp_path / "missing")
    (tmp_path / "afile").write_text("x\n")
    with pytest.raises(TdemError, match=r"not a finished tdem run folder \(a file\)"):
        write_report(tmp_path / "afile")
    (tmp_path / "empty").mkdir()
    assert main([str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "not a finished tdem run folder" in err[0]
    target = tmp_path / "page.html"
    assert main([str(beam), "-o", str(target)]) == 0
    assert capsys.readouterr().out.strip() == str(target) and target.is_file()
    assert main([str(beam), "-o", str(tmp_path)]) == 2
    assert main([str(beam), "-o", str(target)]) == 0              # its own page: replaced
    for name in ("summary.json", "curve.csv"):                      # a run's file: refused
        before = (beam / name).read_bytes()
        assert main([str(beam), "-o", str(beam / name)]) == 2
        assert (beam / name).read_bytes() == before
    (tmp_path / "mine.html").write_text("<html>my notes</html>\n")
    assert main([str(beam), "-o", str(tmp_path / "mine.html")]) == 2
    assert (tmp_path / "mine.html").read_text() == "<html>my notes</html>\n"


@pytest.mark.parametrize("name, text, says", [
    ("summary.json", "[1, 2]", "summary.json: damaged run file (not a JSON object)"),
    ("scene.json", '{"concrete": 5, "rebars": "x"}', "damaged run files (AttributeError"),
    ("cracks.csv", "foo,bar\n1,2\n", "damaged run files (ValueError"),
    ("curve.csv", "abc", "its header is not"),
    ("curve.csv", "event,load_factor,displacement,force,beam\n1,nan,0.1,2.0,3\n",
     "rows of 5 finite values"),
    ("reactions.csv", "garbage,here\n1,2,3\n", "reactions.csv: its header is not"),
    ("reactions.csv", "event,load_factor,region,role,particles,Fx,Fy,Fz,Mx,My,Mz\n1,0.5,s,support\n",
     "line 2 is not a row of 11 columns"),
    ("reactions.csv", "event,load_factor,region,role,particles,Fx,Fy,Fz,Mx,My,Mz\n"
     "1,0.5,s,support,3,inf,0,0,0,0,0\n", "line 2 holds a value that is not finite")])
def test_report_of_a_run_with_damaged_files_is_refused(tmp_path, beam, capsys, name, text, says):
    """A finished run folder whose files were edited into other shapes: exit 2, one line
    naming the damage, no page written."""
    import shutil
    run = tmp_path / "run"
    shutil.copytree(beam, run)
    (run / name).write_text(text)
    (run / "report.html").unlink(missing_ok=True)
    assert main([str(run)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and says in err[0], err
    assert not (run / "report.html").exists()


@needs_chromium
def test_report_opens_in_a_browser(beam, tmp_path):
    """The page renders (a screenshot with drawn pixels) and logs no JavaScript error."""
    import matplotlib.image as mpimg
    page = write_report(beam, tmp_path / "report.html")
    shot = tmp_path / "report.png"
    res = browser(page.as_uri(), f"--screenshot={shot}", "--window-size=1200,1600", budget_ms=2000)
    assert res.returncode == 0, res.stderr[-2000:]
    assert console_errors(res.stderr) == []
    img = mpimg.imread(shot)
    assert img.shape[:2] == (1600, 1200) and (img[:, :, :3] < 0.5).mean() > 0.01   # text and tables


@needs_chromium
def test_interactive_view_draws_in_a_browser(prism):
    """renders/cracks_3d.html offline: after load the DOM holds plotly's plot (its WebGL
    container and its SVG layers) and the console no error."""
    page = prism / "renders" / "cracks_3d.html"
    res = browser(page.as_uri(), "--dump-dom", budget_ms=5000)
    assert res.returncode == 0, res.stderr[-2000:]
    assert console_errors(res.stderr) == []
    assert 'class="plot-container' in res.stdout and 'class="gl-container"' in res.stdout
    assert 'class="main-svg"' in res.stdout and "slider" in res.stdout


def test_report_maps_the_cracks_near_the_service_force(beam, tmp_path):
    """With output.service_force in scene.json, a crack map at the snapshot before the peak
    whose force is nearest it comes first."""
    import json
    from tdem.io import read_curve
    copy = tmp_path / "run"
    shutil.copytree(beam, copy)
    rec = json.loads((copy / "scene.json").read_text())
    curve = read_curve(copy / "curve.csv")
    target = float(curve[curve[:, 0] == 20, 3][0])            # the force of the first snapshot
    rec["output"]["service_force"] = target
    (copy / "scene.json").write_text(json.dumps(rec))
    titles = re.findall(r"<h3>([^<]*)</h3>", write_report(copy).read_text())
    assert titles[0].startswith("Cracks near the service load") and "snapshot at event 20," in titles[0]


def test_report_of_a_homogenization_writes_nothing_on_stderr(tmp_path, capfd):
    """A homogenize run has header-only curve.csv and cracks.csv: its report is written, and
    nothing (no numpy warning about the empty files) reaches stderr."""
    import warnings
    text = (Path(__file__).resolve().parents[1] / "scenes" / "table1_reference.toml").read_text()
    text = text.replace("cells = [128, 128]", "cells = [12, 12]")
    assert "cells = [12, 12]" in text
    out = make_run(tmp_path, text)
    capfd.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main([str(out), "-o", str(tmp_path / "page.html")]) == 0
    assert capfd.readouterr().err == "" and (tmp_path / "page.html").is_file()


def test_an_interrupted_report_names_nothing_to_resume(beam, tdem_cli, monkeypatch):
    """Ctrl-C during `tdem report`: exit 130 and one line, with no --resume hint (a report has
    nothing to resume; `tdem run`'s hint is tests/test_reliability.py's)."""
    from tdem import report_page

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr(report_page, "write_report", interrupted)
    rc, out, err = tdem_cli(["report", str(beam)])
    assert rc == 130 and out == "" and err.strip().splitlines() == ["error: interrupted"], err
