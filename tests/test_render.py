"""Offscreen crack pictures and curves: cracks drawn where the run broke beams, in their colour."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tdem import io
from tdem.cracks import crack_table
from tdem.results import crack_history
from tdem.run import run_scene
from tdem.scene import load_scene
from tdem.errors import TdemError
from tdem.plots import envelope, first_cracks, plot_crack_openings, plot_curve, read_cracks
from tdem.render import (CRACK_CMAP, box_edges, crack_figure, figure_image, load_view, nice_length,
                         opening_norm, opening_scale, render_image, render_run, run_openings,
                         section_segments, show, snapshot_events, stage_events, to_pixels, view_axes)

CONCRETE = """
[concrete]
E_b = 40e9
alpha = 0.85
eps_cr = 1.2e-4
theta_cr = 8.0e-4
"""

PLATE = """name = "rplate"
dim = 2
seed = 1

[geometry]
box = [0.2, 0.1]
thickness = 0.1

[lattice]
cells = [40, 20]
""" + CONCRETE + """
[[rebar]]
points = [[0.0, 0.03], [0.2, 0.03]]
diameter = 0.008

[[support]]
region = "x_min"
fix = ["ux"]

[[support]]
region = { point = [0.0, 0.0] }
fix = ["uy"]

[[load]]
region = "x_max"
displacement = { ux = 1.0e-5 }

[analysis]
max_events = 60

[output]
every = 10
vtu = false
render = false
"""

BOX = """name = "box3d"
dim = 3
seed = 1

[geometry]
box = [0.4, 0.1, 0.1]

[lattice]
cells = [16, 4, 4]
""" + CONCRETE + """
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
max_events = 60

[output]
every = 20
vtu = false
render = true
"""

WHITE = np.array([255, 255, 255])


def tdem(*args: str) -> subprocess.CompletedProcess:
    """The command line in a fresh process (taichi is initialised there, not here)."""
    exe = Path(sys.executable).with_name("tdem")
    cmd = [str(exe)] if exe.is_file() else [sys.executable, "-m", "tdem.cli"]
    env = dict(os.environ, CI="1", MPLBACKEND="Agg")
    return subprocess.run(cmd + list(args), capture_output=True, text=True, env=env, timeout=300)


def make_run(folder: Path, text: str) -> Path:
    """`tdem run` of the scene ``text``, in this process (the library call the command makes)."""
    folder.mkdir(parents=True, exist_ok=True)
    scene = folder / "scene.toml"
    scene.write_text(text)
    out = folder / "out"
    run_scene(load_scene(scene), out)
    return out


@pytest.fixture(scope="module")
def run2d(tmp_path_factory) -> Path:
    """A reinforced plate in tension, 60 events, snapshots every 10."""
    return make_run(tmp_path_factory.mktemp("plate"), PLATE)


@pytest.fixture(scope="module")
def run3d(tmp_path_factory) -> Path:
    """A plain prism in tension, 60 events, snapshots every 20; the run renders its pictures."""
    return make_run(tmp_path_factory.mktemp("box"), BOX)


def snapshot(out: Path, event: int) -> dict:
    return io.read_npz(out / "snapshots" / f"snapshot_{event:07d}.npz")


def broken_at(out: Path, event: int) -> np.ndarray:
    """Beams broken before ``event``, from the snapshot's break events (not the renderer's)."""
    be = snapshot(out, event)["broken_event"]
    return np.flatnonzero((be > 0) & (be < event))


def patch(img: np.ndarray, px: np.ndarray, r: int) -> np.ndarray:
    """RGB pixels within r of the pixel (column, row) px: (k, 3) int."""
    c, w = int(round(px[0])), int(round(px[1]))
    return img[w - r:w + r + 1, c - r:c + r + 1, :3].reshape(-1, 3).astype(int)


# ----------------------------------------------------------------------------- 2D
def test_2d_cracks_drawn_where_beams_broke_in_their_colour(run2d):
    fig, ax, view = crack_figure(run2d)
    event = max(snapshot_events(run2d))
    beams = broken_at(run2d, event)
    assert view.event == event and np.array_equal(view.beams, beams) and len(beams) > 10
    lat = io.load_lattice(run2d)
    s = snapshot(run2d, event)
    _, _, opening = crack_table(lat, s["load_factor"] * s["u1"], beams, s["broken_event"], event)
    mids = lat.vertices[lat.facet_vertices.reshape(-1, 2)[beams]].mean(axis=1)
    img = figure_image(fig)
    expected = (CRACK_CMAP(opening_norm(view)(opening * 1e3))[:, :3] * 255).astype(int)
    near_colour = []
    for px, rgb in zip(to_pixels(fig, ax, mids), expected):
        pixels = patch(img, px, 2)
        assert np.abs(pixels - WHITE).max() > 100, "a broken facet left no mark"
        near_colour.append(np.abs(pixels - rgb).max(axis=1).min() < 30)
    assert np.mean(near_colour) > 0.9


def test_2d_background_away_from_cracks_and_bars(run2d):
    fig, ax, view = crack_figure(run2d)
    ends = np.concatenate(view.facets)
    bar = np.column_stack([np.linspace(0, 0.2, 400), np.full(400, 0.03)])
    g = np.stack(np.meshgrid(np.linspace(0.02, 0.18, 81), np.linspace(0.01, 0.09, 41)), -1)
    g = g.reshape(-1, 2)
    marks = np.concatenate([ends, bar])
    dist = np.min(np.linalg.norm(g[:, None] - marks[None], axis=2), axis=1)
    far = g[np.argmax(dist)]
    assert dist.max() > 0.01
    img = figure_image(fig)
    assert np.all(patch(img, to_pixels(fig, ax, far)[0], 4) == 255)


def test_2d_rebar_drawn_dark(run2d):
    fig, ax, _ = crack_figure(run2d)
    img = figure_image(fig)
    pts = np.column_stack([np.linspace(0.01, 0.19, 19), np.full(19, 0.03)])
    dark = [patch(img, px, 0).max() < 90 for px in to_pixels(fig, ax, pts)]
    assert np.mean(dark) > 0.8


def test_render_image_is_rgba_of_the_last_snapshot(run2d):
    img = render_image(run2d)
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 4
    first = render_image(run2d, event=min(snapshot_events(run2d)))
    assert first.shape == img.shape and not np.array_equal(first, img)


def test_event_that_is_not_a_snapshot_is_a_user_error(run2d):
    with pytest.raises(TdemError, match=r"--event: no snapshot at this event .*got 7"):
        render_image(run2d, event=7)


def test_cli_render_event_and_bad_event(run2d, tmp_path, tdem_cli):
    """`tdem render --event` (in this process) prints the picture it wrote; the executable
    refuses an event without a snapshot with exit 2 and one line."""
    k = snapshot_events(run2d)[1]
    rc, stdout, stderr = tdem_cli(["render", str(run2d), "--event", str(k)])
    assert rc == 0, stderr
    png = run2d / "renders" / f"cracks_{k}.png"
    assert stdout.split() == [str(png)] and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    target = tmp_path / "pic.png"
    assert tdem_cli(["render", str(run2d), "--event", str(k), "-o", str(target)])[0] == 0
    assert target.is_file()
    assert tdem_cli(["render", str(run2d), "--event", str(k), "-o", str(target)])[0] == 0
    mine = tmp_path / "mine.png"                       # not tdem's: kept, exit 2, one line
    mine.write_bytes(b"\x89PNG\r\n\x1a\n my own picture")
    rc, _, err = tdem_cli(["render", str(run2d), "--event", str(k), "-o", str(mine)])
    assert rc == 2 and "not a tdem picture" in err and len(err.strip().splitlines()) == 1
    assert mine.read_bytes() == b"\x89PNG\r\n\x1a\n my own picture"
    bad = tdem("render", str(run2d), "--event", str(k + 1))
    assert bad.returncode == 2
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in bad.stderr
    assert "no snapshot at this event" in lines[0]


def test_render_run_writes_final_and_stages_atomically(run2d):
    events = snapshot_events(run2d)
    paths = render_run(run2d)
    names = {p.name for p in paths}
    stages = stage_events(events)
    assert names == {"cracks_final.png", "curve.png"} | {f"cracks_{k}.png" for k in stages}
    renders = run2d / "renders"
    final = (renders / "cracks_final.png").read_bytes()
    assert final == (renders / f"cracks_{events[-1]}.png").read_bytes()
    assert not [p for p in renders.iterdir() if p.name.startswith(".")]


def test_render_run_single_picture(run2d, tmp_path):
    k = snapshot_events(run2d)[0]
    assert render_run(run2d, event=k, png=tmp_path / "one.png") == [tmp_path / "one.png"]
    assert render_run(run2d, png=tmp_path / "last.png") == [tmp_path / "last.png"]


@pytest.mark.parametrize("events, stages", [([10, 20, 30, 40, 50, 52], [20, 30, 52]),
                                            ([20, 40, 60], [20, 40, 60]), ([7], [7]),
                                            ([50, 100], [50, 100])])
def test_stage_events_nearest_to_thirds(events, stages):
    assert stage_events(events) == stages


def _view(opening) -> "CrackView":
    from tdem.render import CrackView
    op = np.asarray(opening, float)
    return CrackView("v", 2, 1, 1.0, 1.0, np.zeros(2), np.ones(2), [], np.arange(len(op)),
                     [np.zeros((2, 2))] * len(op), op)


def test_colour_scale_is_the_largest_opening_unless_a_few_outliers_dwarf_the_rest():
    even = np.linspace(1e-5, 1e-4, 200)                    # mm: 0.01 .. 0.1
    assert opening_norm(_view(even)).vmax == pytest.approx(0.1)
    spiky = np.append(even, [5e-4, 6e-4])                  # two bearing facets at 0.5, 0.6 mm
    norm = opening_norm(_view(spiky))
    assert norm.vmax == pytest.approx(np.percentile(spiky, 99) * 1e3)
    assert norm.vmax < 0.6 and norm(0.6) > 1               # the outliers take the top colour
    assert opening_norm(_view([])).vmax == 1.0 and opening_norm(_view([0.0, 0.0])).vmax == 1.0


@pytest.mark.parametrize("span, length", [(0.2, 0.05), (1.0, 0.2), (3.0, 0.5), (0.4, 0.1)])
def test_scale_bar_length_is_round(span, length):
    assert nice_length(span) == pytest.approx(length)


def test_show_without_display_is_a_user_error(run2d, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    with pytest.raises(TdemError, match="no display"):
        show(run2d)


# ----------------------------------------------------------------------------- 3D
def crack_coloured(rgb: np.ndarray) -> np.ndarray:
    """Which (k, 3) pixels lie on the crack colour map (and are not grey)."""
    table = (CRACK_CMAP(np.linspace(0, 1, 256))[:, :3] * 255).astype(int)
    packed = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
    codes, index = np.unique(packed, return_inverse=True)
    colours = np.column_stack([codes >> 16, (codes >> 8) & 255, codes & 255])
    close = np.abs(colours[:, None, :] - table[None]).max(axis=2).min(axis=1) < 16
    vivid = colours.max(axis=1) - colours.min(axis=1) > 60
    return (close & vivid)[index.ravel()]


def test_3d_render_shows_cracks_in_crack_colours(run3d):
    fig, ax, view = crack_figure(run3d)
    assert view.dim == 3 and len(view.facets) > 10
    img = figure_image(fig)
    x0, y0, x1, y1 = ax.bbox.extents.astype(int)
    h = img.shape[0]
    inside = img[h - y1:h - y0, x0:x1, :3].reshape(-1, 3).astype(int)
    assert crack_coloured(inside).sum() > 500
    centroids = np.array([f.mean(axis=0) for f in view.facets])
    hits = [crack_coloured(patch(img, px, 1)).any() for px in to_pixels(fig, ax, centroids)]
    assert np.mean(hits) > 0.8


@pytest.mark.parametrize("box, axes", [((5.0, 0.5, 0.2), (0, 2, 1)),    # Pera beam: height y up
                                        ((5.0, 1.0, 0.42), (0, 2, 1)),   # tie: its x-y face shows
                                        ((0.2, 3.0, 0.4), (1, 0, 2)),    # a column along y: z up
                                        ((1.0, 1.0, 1.0), (0, 1, 2)),    # a cube: as it is
                                        ((1.0, 0.8, 0.6), (0, 1, 2))])
def test_view_axes_draw_a_member_with_its_height_up(box, axes):
    assert view_axes(np.zeros(3), np.array(box)) == axes


def test_3d_render_of_an_elongated_prism_has_y_up(run3d):
    """BOX is 0.4 x 0.1 x 0.1: drawn as a member, its y axis is the picture's vertical."""
    fig, ax, view = crack_figure(run3d)
    low, high = to_pixels(fig, ax, np.array([[0.2, 0.0, 0.05], [0.2, 0.1, 0.05]]))
    assert high[1] < low[1] - 20 and abs(high[0] - low[0]) < 0.5 * (low[1] - high[1])


def test_run_with_render_true_writes_pictures(run3d):
    """A 3D run's renders: the stage pictures, the curve and the interactive view."""
    names = {p.name for p in (run3d / "renders").iterdir()}
    stages = {f"cracks_{k}.png" for k in stage_events(snapshot_events(run3d))}
    assert names == {"cracks_final.png", "curve.png", "cracks_3d.html"} | stages


def test_3d_views_side_section_plan_on_one_scale(run3d):
    """Three views (side, mid-depth section, plan), one colour scale for every snapshot: from
    the 25th percentile of the run's openings to the largest, in micrometres below 0.1 mm."""
    events = snapshot_events(run3d)
    views = [load_view(run3d, k) for k in events]
    assert len({v.scale for v in views}) == 1
    pooled = run_openings(run3d)
    scale = views[0].scale
    assert scale == opening_scale(pooled)
    assert scale.lo == pytest.approx(np.percentile(pooled[pooled > 0], 25))
    assert scale.hi == pytest.approx(pooled.max()) and not scale.clipped
    assert scale.unit == ("\u00b5m" if scale.hi < 1e-4 else "mm")
    fig, ax, _ = crack_figure(run3d)
    titles = [a.get_title(loc="left") for a in fig.axes if a.get_title(loc="left")]
    assert [t.split()[0] for t in titles] == ["side", "section", "plan"]
    assert titles[1].startswith("section z = 0.05 m")


def test_3d_views_draw_supports_and_loads(run3d):
    """BOX is held on its x_min layer and pulled on its x_max layer: hatched boxes in the
    support and load colours at the two ends of the side view, and a load arrow beyond x_max."""
    from matplotlib.colors import to_rgb
    fig, ax, view = crack_figure(run3d)
    assert {r[1] for r in view.regions} == {"support", "load"} and view.load_dir.tolist() == [1, 0, 0]
    img = figure_image(fig)[:, :, :3].astype(int)

    def near(colour, x):
        rgb = (np.array(to_rgb(colour)) * 255).astype(int)
        cols = [to_pixels(fig, ax, np.array([[x, y, 0.05]]))[0] for y in (0.02, 0.05, 0.08)]
        return any((np.abs(patch(img, px, 6) - rgb).max(axis=1) < 40).any() for px in cols)

    assert near("#1b7a3a", 0.01) and near("#c0392b", 0.39) and not near("#1b7a3a", 0.39)
    assert near("#c0392b", 0.43)                       # the arrow, outside the specimen


def test_section_cuts_a_facet_along_a_segment():
    square = np.array([[0.5, 0, 0], [0.5, 1, 0], [0.5, 1, 1], [0.5, 0, 1]], float)
    segs, which = section_segments([square, square + [0, 0, 2]], 2, 0.5)
    assert which.tolist() == [0]
    np.testing.assert_allclose(sorted(segs[0].tolist()), [[0.5, 0, 0.5], [0.5, 1, 0.5]])


def test_opening_scale_hand_examples():
    even = np.linspace(1e-6, 4e-5, 100)
    s = opening_scale(even)
    assert s.lo == pytest.approx(np.percentile(even, 25)) and s.hi == pytest.approx(4e-5)
    assert s.unit == "\u00b5m" and s.factor == 1e6 and not s.clipped
    spiky = np.append(np.linspace(1e-5, 2e-4, 300), [5e-3])
    s = opening_scale(spiky)
    assert s.clipped and s.hi == pytest.approx(np.percentile(spiky, 99)) and s.unit == "mm"


def test_interactive_view_steps_through_the_snapshots(run3d, run2d):
    """cracks_3d.html: plotly's JavaScript embedded (no network), one frame per snapshot; a 2D
    run has none."""
    from tdem.interactive import crack_html
    text = (run3d / "renders" / "cracks_3d.html").read_text()
    assert "<script src=\"http" not in text and len(text) > 1_000_000
    compact = text.replace(" ", "")
    assert all(f'"name":"{k}"' in compact for k in snapshot_events(run3d))
    with pytest.raises(TdemError, match="3D runs"):
        crack_html(run2d)


def test_box_edges():
    edges = box_edges(np.zeros(3), np.array([0.4, 0.1, 0.2]))
    lengths = np.linalg.norm(edges[:, 1] - edges[:, 0], axis=1)
    assert edges.shape == (12, 2, 3) and lengths.sum() == pytest.approx(4 * 0.7)


# ----------------------------------------------------------------------------- curves
def test_envelope_hand_example():
    x = np.array([0.0, 1.0, 2.0, 1.5, 3.0, 2.5])
    f = np.array([0.0, 10.0, 5.0, 12.0, 8.0, 13.0])
    xe, fe = envelope(x, f)
    np.testing.assert_array_equal(xe, [0, 1, 2, 2, 3, 3])
    np.testing.assert_array_equal(fe, [0, 10, 10, 12, 12, 13])
    assert np.all(np.diff(xe) >= 0) and np.all(np.diff(fe) >= 0)


def test_plot_curve_writes_png(run2d, tmp_path):
    """Force (kN from 1 kN, MN from 1 MN) against the imposed displacement in mm; the title
    gives the stop reason in words."""
    from tdem.plots import curve_figure
    path = plot_curve(run2d)
    assert path == run2d / "renders" / "curve.png" and path.read_bytes()[:4] == b"\x89PNG"
    ax = curve_figure(run2d).axes[0]
    unit = "kN" if io.read_curve(run2d / "curve.csv")[:, 3].max() >= 1e3 else "N"
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("imposed displacement (mm)", f"force ({unit})")
    assert ax.get_title() == "rplate: reached the event limit (60 events)"
    strain = plot_curve(run2d, tmp_path / "strain.png", x_scale=1 / 0.2, x_label="strain")
    assert strain.is_file()
    with pytest.raises(TdemError, match="must be one of"):
        plot_curve(run2d, x="time")


def test_first_cracks_hand_example(tmp_path):
    rows = ["10,1,2", "10,4,1", "20,1,3", "20,4,5", "20,9,5", "20,12,1", "20,15,4"]
    zeros = ",0" * 9
    (tmp_path / "cracks.csv").write_text(
        "event,crack,facets,area,opening_mean,opening_max,cx,cy,cz,nx,ny,nz\n" +
        "".join(r + zeros + "\n" for r in rows))
    assert first_cracks(tmp_path, 2) == [4, 9]
    assert first_cracks(tmp_path, 3) == [4, 9, 15]
    assert first_cracks(tmp_path, 10) == [1, 4, 9, 12, 15]


def test_plot_crack_openings(run2d):
    ids = first_cracks(run2d, 2)
    assert len(ids) == 2 and ids == sorted(ids)
    path = plot_crack_openings(run2d, ids, labels=["main", "second"])
    assert path == run2d / "renders" / "crack_openings.png" and path.is_file()
    rows = read_cracks(run2d)
    last = rows[rows[:, 0] == rows[:, 0].max()]
    h = crack_history(run2d, crack=ids[0])
    assert h["opening_max"][-1] == pytest.approx(last[last[:, 1] == ids[0], 5][0])
    with pytest.raises(TdemError, match="no crack with this id"):
        plot_crack_openings(run2d, [123456])


def test_carrying_envelope_rises_then_falls():
    """Up to the peak the records, after it the events no later event exceeds."""
    from tdem.plots import carrying_envelope
    f = np.array([1.0, 3.0, 2.0, 5.0, 4.0, 2.0, 3.0, 1.0])
    env = carrying_envelope(f)
    assert env.tolist() == [0, 1, 3, 4, 6, 7]
    assert f[env].tolist() == [1, 3, 5, 4, 3, 1]          # falls after the peak, ends at the stop
    assert carrying_envelope(np.zeros(0)).tolist() == []


def test_saw_tooth_path_drops_at_each_event():
    """Up the secant to (1, 10), down at x = 1 to the next secant (8 / 2 x 1 = 4), up to (2, 8)."""
    from tdem.plots import saw_tooth
    x, y = saw_tooth(np.array([1.0, 2.0]), np.array([10.0, 8.0]))
    assert x.tolist() == [0, 1, 1, 2] and y.tolist() == [0, 10, 4, 8]


def test_milestones_are_the_first_concrete_and_steel_events():
    from types import SimpleNamespace
    from tdem.record import milestones
    lat = SimpleNamespace(beam_count=3, beam_kind=np.array([0, 1, 2], np.int8))
    curve = np.array([[1, 1, 1, 5, 2], [2, 1, 1, 7, 0], [3, 1, 1, 9, 1], [4, 1, 1, 6, 0]], float)
    assert milestones(curve, lat) == {"first_cracking": 1, "first_yield": 2, "peak": 2}


UNIAXIAL = """name = "uni2d"
dim = 2
seed = 4

[geometry]
box = [0.2, 0.1]
thickness = 0.1

[lattice]
cells = [20, 10]

[analysis]
kind = "uniaxial"
axis = "x"
mode = "tension"
max_events = 30

[output]
every = 10
vtu = false
render = true
""" + CONCRETE


def test_uniaxial_curve_is_stress_against_strain(tmp_path):
    """A strength test's curve: MPa (|force| / loaded face area) against per mille (displacement
    / distance between the held and driven layers); its peak mark is summary.json's
    peak_stress, and the run wrote the picture."""
    import json
    from tdem.plots import curve_figure, curve_scales
    out = make_run(tmp_path, UNIAXIAL)
    lat = io.load_lattice(out)
    first, last = (np.flatnonzero(lat.cell_index[:, 0] == k) for k in (0, 19))
    length = lat.points[last, 0].mean() - lat.points[first, 0].mean()
    curve = io.read_curve(out / "curve.csv")
    fx, xl, fy, yl, xu, yu = curve_scales(out, curve)
    assert fx == pytest.approx(1e3 / length) and fy == pytest.approx(1e-6 / (0.1 * 0.1))
    assert (xl, yl, yu) == ("strain (\u2030)", "stress (MPa)", "MPa")
    summary = json.loads((out / "summary.json").read_text())
    assert curve[:, 3].max() * fy == pytest.approx(summary["peak_stress"] / 1e6)
    ax = curve_figure(out).axes[0]
    peak = [t.get_text() for t in ax.get_legend().get_texts() if t.get_text().startswith("peak")]
    assert peak == [f"peak: {summary['peak_stress'] / 1e6:.4g} MPa at {1e3 * summary['strain_at_peak']:.3g} \u2030"]
    assert (out / "renders" / "curve.png").is_file()
