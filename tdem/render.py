"""Offscreen pictures of a run's crack pattern (matplotlib Agg; no display needed).

Pictures are drawn on a ``matplotlib.figure.Figure`` with its own ``FigureCanvasAgg``, so the
pyplot state (and the backend a notebook or a user has chosen) is left alone; only :func:`show`
goes through pyplot. Broken facets are coloured by their crack opening; intact beams are not drawn.
"""
from __future__ import annotations

import itertools
import json
import logging
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection
from matplotlib.colors import LinearSegmentedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from . import io
from .figures import DPI, agg_figure, png_bytes, save_png  # noqa: F401 (re-exported)
from .cracks import openings
from .errors import TdemError
from .model import BeamState
from .plots import plot_curve
from .results import snapshot_files

log = logging.getLogger(__name__)

# plasma without its pale yellow end: every opening stays visible on a white background
CRACK_CMAP = LinearSegmentedColormap.from_list(
    "tdem_cracks", colormaps["plasma"](np.linspace(0.0, 0.85, 256)))
BAR_COLOR, OUTLINE_COLOR = "0.15", "0.35"
FAINT, FAINT_COLOR = 0.15, (0.82, 0.82, 0.82, 1.0)   # member views: openings < 15 % of the largest
OUTLIER = 1.25             # colour scale: clip at the 99th percentile above this ratio
MEMBER_WIDTH = 12.0         # inches: a 3D member (beam, tie) drawn at true scale, elevation + plan


@dataclass(frozen=True)
class CrackView:
    """What one crack picture shows: a snapshot of a finished (or running) run.

    Attributes
    ----------
    beams : (F,) the beams broken before the snapshot (beam_state == 1).
    facets : list of (m, d) arrays, the Voronoi vertices of each broken facet (m = 2 in 2D).
    opening : (F,) crack opening of each broken facet (m).
    lo, hi : (d,) bounding box of the specimen (m).
    bars : list of (M, d) rebar polylines (m).
    """

    scene: str
    dim: int
    event: int
    load_factor: float
    force: float
    lo: np.ndarray
    hi: np.ndarray
    bars: list
    beams: np.ndarray
    facets: list
    opening: np.ndarray


# ----------------------------------------------------------------------------- reading a run
def snapshot_events(out: str | Path) -> list[int]:
    """Events of the snapshots in ``out/snapshots``, ascending."""
    return list(snapshot_files(out))


def _events_text(events: list[int]) -> str:
    if len(events) <= 8:
        return ", ".join(map(str, events))
    return ", ".join(map(str, events[:4])) + ", ..., " + ", ".join(map(str, events[-2:])) + \
        f" ({len(events)} snapshots)"


def pick_event(out: str | Path, event: int | None = None) -> int:
    """``event`` if a snapshot holds it, the last snapshot's event if None; else a TdemError."""
    out = Path(out)
    if not (out / "lattice.npz").is_file():
        raise TdemError(str(out), "", "not a tdem run folder (no lattice.npz)", has_value=False)
    events = snapshot_events(out)
    if not events:
        raise TdemError(str(out), "snapshots", "the run folder holds no snapshot", str(out))
    if event is None:
        return events[-1]
    if event not in events:
        raise TdemError(str(out), "--event",
                        f"no snapshot at this event (snapshots: {_events_text(events)})", event)
    return int(event)


def _scene_name(out: Path) -> str:
    try:
        return str(json.loads((out / "summary.json").read_text())["scene"])
    except (OSError, KeyError, ValueError):
        return out.name


def _force_at(out: Path, event: int) -> float:
    path = out / "curve.csv"
    if not path.is_file():
        return float("nan")
    curve = io.read_curve(path)
    row = curve[curve[:, 0] == event]
    return float(row[0, 3]) if len(row) else float("nan")


def facet_polygons(lat, beams: np.ndarray) -> list[np.ndarray]:
    """Vertex coordinates of the facets of ``beams``: a list of (m, d) arrays (m)."""
    ptr, flat = lat.facet_ptr, lat.facet_vertices
    return [lat.vertices[flat[ptr[b]:ptr[b + 1]]] for b in beams]


def load_view(out: str | Path, event: int | None = None) -> CrackView:
    """The broken facets and their openings at a snapshot (default: the last one)."""
    out = Path(out)
    event = pick_event(out, event)
    lat = io.load_lattice(out)
    lo, hi, bars = io.load_domain(out)
    snap = io.read_npz(snapshot_files(out)[event])
    beams = np.flatnonzero(snap["beam_state"] == BeamState.BROKEN)
    factor = float(snap["load_factor"])
    opening = openings(lat, factor * snap["u1"], beams)
    return CrackView(_scene_name(out), lat.dim, event, factor, _force_at(out, event),
                     np.asarray(lo, float), np.asarray(hi, float), list(bars), beams,
                     facet_polygons(lat, beams), opening)


# ----------------------------------------------------------------------------- drawing
def force_text(force: float) -> str:
    """A force with a readable unit: '30.97 kN'."""
    if not np.isfinite(force):
        return "n/a"
    for scale, unit in ((1e6, "MN"), (1e3, "kN")):
        if abs(force) >= scale:
            return f"{force / scale:.4g} {unit}"
    return f"{force:.4g} N"


def title(view: CrackView) -> str:
    return (f"{view.scene}: event {view.event}, load factor {view.load_factor:.4g}, "
            f"force {force_text(view.force)}")


def opening_norm(view: CrackView) -> Normalize:
    """Colour scale of the openings (mm): 0 .. the largest opening, or .. the 99th percentile
    when a few outliers (a bearing corner, a free edge) open more than 1.25 times that; wider
    facets then take the top colour and the colour bar shows an arrow."""
    if not len(view.opening):
        return Normalize(0.0, 1.0)
    top = float(view.opening.max()) * 1e3
    p99 = float(np.percentile(view.opening, 99)) * 1e3
    if p99 > 0 and top > OUTLIER * p99:
        top = p99
    return Normalize(0.0, top if top > 0 else 1.0)


def figure_size(view: CrackView) -> tuple[float, float]:
    """Inches: 8 wide for a wide specimen, 7 tall for a tall one, room for title and colour bar."""
    if view.dim == 3:
        axes = view_axes(view.lo, view.hi)
        if axes == (0, 1, 2):
            return (8.0, 5.6)
        size = (view.hi - view.lo)[list(axes)]
        drawn = MEMBER_WIDTH - 0.8
        return (MEMBER_WIDTH, float(drawn * (size[2] + size[1]) / size[0] + 2.2))
    w, h = view.hi - view.lo
    if w >= h:
        return (8.0, float(np.clip(8.0 * h / w * 0.85 + 1.3, 2.8, 9.0)))
    return (float(np.clip(7.0 * w / h + 2.0, 3.5, 9.0)), 7.0)


def nice_length(span: float) -> float:
    """The largest round length (1, 2 or 5 x 10^k) not over a quarter of ``span``."""
    k = np.floor(np.log10(span / 4.0))
    return float(max(m * 10.0 ** k for m in (1, 2, 5) if m * 10.0 ** k <= span / 4.0))


def length_text(length: float) -> str:
    return f"{length:g} m" if length >= 1.0 else f"{length * 1e3:g} mm"


def _colorbar(fig: Figure, ax: Axes, norm: Normalize, horizontal: bool, pad: float = 0.05,
              clipped: bool = False) -> None:
    sm = ScalarMappable(norm=norm, cmap=CRACK_CMAP)
    fig.colorbar(sm, ax=ax, label="crack opening (mm)", shrink=0.7 if horizontal else 0.8,
                 location="bottom" if horizontal else "right", aspect=40 if horizontal else 25,
                 pad=pad, extend="max" if clipped else "neither")


def _clipped(view: CrackView, norm: Normalize) -> bool:
    return bool(len(view.opening)) and float(view.opening.max()) * 1e3 > norm.vmax * (1 + 1e-12)


def _scale_bar(ax: Axes, lo: np.ndarray, hi: np.ndarray) -> None:
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar
    span = float(np.max(hi - lo))
    length = nice_length(float(hi[0] - lo[0]))
    bar = AnchoredSizeBar(ax.transData, length, length_text(length), loc="upper left",
                          bbox_to_anchor=(lo[0], lo[1] - 0.015 * span),
                          bbox_transform=ax.transData, borderpad=0, pad=0, frameon=False,
                          size_vertical=0.004 * span, sep=3)
    ax.add_artist(bar)


def draw_2d(fig: Figure, view: CrackView) -> Axes:
    """Outline, rebars, broken facets coloured by opening, scale bar, colour bar, title."""
    ax = fig.add_subplot()
    lo, hi = view.lo, view.hi
    span = float(np.max(hi - lo))
    ax.add_patch(Rectangle(lo, *(hi - lo), fill=False, ec=OUTLINE_COLOR, lw=1.0, zorder=1))
    for bar in view.bars:
        ax.plot(bar[:, 0], bar[:, 1], color=BAR_COLOR, lw=2.5, solid_capstyle="butt", zorder=2)
    norm = opening_norm(view)
    order = np.argsort(view.opening)              # widest cracks on top
    segs = [view.facets[k] for k in order]
    lines = LineCollection(segs, colors=CRACK_CMAP(norm(view.opening[order] * 1e3)), lw=1.8,
                           capstyle="round", zorder=3)
    ax.add_collection(lines)
    ax.set_xlim(lo[0] - 0.02 * span, hi[0] + 0.02 * span)
    ax.set_ylim(lo[1] - 0.09 * span, hi[1] + 0.02 * span)
    ax.set_aspect("equal", adjustable="box")
    ax.set_axis_off()
    _scale_bar(ax, lo, hi)
    _colorbar(fig, ax, norm, horizontal=(hi[0] - lo[0]) > 2.5 * (hi[1] - lo[1]),
              clipped=_clipped(view, norm))
    ax.set_title(title(view), fontsize=10)
    return ax


def box_edges(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The 12 edges of the box lo..hi: (12, 2, 3)."""
    corners = np.array(list(itertools.product(*zip(lo, hi))))
    pairs = [(a, b) for a, b in itertools.combinations(range(8), 2)
             if np.count_nonzero(corners[a] != corners[b]) == 1]
    return corners[np.array(pairs)]


def view_axes(lo: np.ndarray, hi: np.ndarray) -> tuple[int, int, int]:
    """Which specimen axes are drawn as (across, into the picture, up) in a 3D render.

    An elongated specimen (its longest side at least twice the next) is drawn as a member: the
    longest axis across, the middle one up, the shortest into the picture (the Pera beam's height
    y up, the tie's width y up, so that its x-y face shows). Otherwise x, y, z as they are.
    """
    size = np.asarray(hi, float) - np.asarray(lo, float)
    order = np.argsort(-size, kind="stable")           # longest, middle, shortest
    if size[order[0]] < 2.0 * size[order[1]]:
        return (0, 1, 2)
    return (int(order[0]), int(order[2]), int(order[1]))


def draw_3d(fig: Figure, view: CrackView, elev: float = 22.0, azim: float = -62.0) -> Axes:
    """A compact 3D specimen in perspective: broken facets as polygons coloured by opening, box
    edges, rebars, colour bar, title (members go to :func:`draw_member`)."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection
    ax = fig.add_subplot(projection="3d")
    lo, hi = view.lo, view.hi
    ax.add_collection3d(Line3DCollection(box_edges(lo, hi), colors=OUTLINE_COLOR, lw=0.8))
    for bar in view.bars:
        ax.plot(bar[:, 0], bar[:, 1], bar[:, 2], color=BAR_COLOR, lw=2.5)
    norm = opening_norm(view)
    if view.facets:
        colors = CRACK_CMAP(norm(view.opening * 1e3))
        ax.add_collection3d(Poly3DCollection(view.facets, facecolors=colors, edgecolors=colors,
                                             linewidths=0.3))
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(lo[2], hi[2]))
    ax.set_xlabel("x (m)", labelpad=10)
    ax.set_ylabel("y (m)", labelpad=10)
    ax.set_zlabel("z (m)")
    ax.set_box_aspect(tuple(hi - lo), zoom=0.95)
    ax.view_init(elev=elev, azim=azim)
    ax.tick_params(labelsize=7)
    _colorbar(fig, ax, norm, horizontal=False, pad=0.12,   # clear of the z label
              clipped=_clipped(view, norm))
    ax.set_title(title(view), fontsize=10)
    return ax


def draw_member(fig: Figure, view: CrackView) -> Axes:
    """A 3D member at true scale: its elevation (longest axis across, middle axis up: the side a
    structural engineer draws) above its plan (shortest axis up), broken facets projected and
    coloured by opening (widest on top; light grey below FAINT of the colour scale, so that the
    macro-cracks stand out of the diffuse breaks seen through the depth), outlines, bars, scale bar, colour bar. Returns the
    elevation axes (``tdem_plane`` tells :func:`to_pixels` which specimen axes it shows)."""
    from matplotlib.collections import PolyCollection
    across, depth, up = view_axes(view.lo, view.hi)
    size = view.hi - view.lo
    elev, plan = fig.subplots(2, 1, sharex=True, height_ratios=[size[up], size[depth]])
    norm = opening_norm(view)
    order = np.argsort(view.opening)
    for ax, vert, name in ((elev, up, "elevation"), (plan, depth, "plan")):
        plane = [across, vert]
        lo, hi = view.lo[plane], view.hi[plane]
        ax.add_patch(Rectangle(lo, *(hi - lo), fill=False, ec=OUTLINE_COLOR, lw=1.0, zorder=1))
        for bar in view.bars:
            ax.plot(bar[:, across], bar[:, vert], color=BAR_COLOR, lw=1.6, solid_capstyle="butt",
                    zorder=2)
        if len(order):
            colors = CRACK_CMAP(norm(view.opening[order] * 1e3))
            colors[view.opening[order] * 1e3 < FAINT * norm.vmax] = FAINT_COLOR
            ax.add_collection(PolyCollection([view.facets[k][:, plane] for k in order],
                                             facecolors=colors, edgecolors=colors, linewidths=0.6,
                                             zorder=3))
        pad = 0.01 * size[across]
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - 0.04 * (hi[1] - lo[1]), hi[1] + 0.04 * (hi[1] - lo[1]))
        ax.set_aspect("equal", adjustable="box")
        ax.set_yticks([])
        for side in ("top", "right", "left", "bottom"):
            ax.spines[side].set_visible(False)
        ax.set_ylabel(f"{name}\n{'xyz'[vert]} up", fontsize=8, rotation=0, ha="right", va="center")
        ax.tdem_plane = tuple(plane)
    plan.set_xlabel(f"{'xyz'[across]} (m)", fontsize=8)
    elev.tick_params(labelbottom=False, bottom=False)
    plan.tick_params(labelsize=7)
    _scale_bar(elev, view.lo[[across, up]], view.hi[[across, up]])
    _colorbar(fig, [elev, plan], norm, horizontal=True, pad=0.02, clipped=_clipped(view, norm))
    elev.set_title(title(view), fontsize=10)
    return elev


def draw(fig: Figure, view: CrackView) -> Axes:
    """The crack picture of ``view`` on ``fig`` (2D, a 3D member, or a compact 3D specimen in
    perspective); returns its main axes."""
    if view.dim == 2:
        return draw_2d(fig, view)
    if view_axes(view.lo, view.hi) != (0, 1, 2):
        return draw_member(fig, view)
    return draw_3d(fig, view)


def view_figure(view: CrackView) -> tuple[Figure, Axes]:
    """The offscreen figure of ``view`` and its main axes, not yet rendered."""
    fig = agg_figure(figure_size(view))
    return fig, draw(fig, view)


def crack_figure(out: str | Path, event: int | None = None) -> tuple[Figure, Axes, CrackView]:
    """The rendered offscreen figure of a snapshot (so that :func:`to_pixels` applies), its
    axes and what it shows."""
    view = load_view(out, event)
    fig, ax = view_figure(view)
    fig.canvas.draw()
    return fig, ax, view


def to_pixels(fig: Figure, ax: Axes, points: np.ndarray) -> np.ndarray:
    """(n, d) points (m) -> (n, 2) pixel (column, row) in the image of a drawn figure."""
    points = np.atleast_2d(np.asarray(points, float))
    if points.shape[1] == 3 and hasattr(ax, "tdem_plane"):      # a member's elevation
        points = points[:, list(ax.tdem_plane)]
    elif points.shape[1] == 3:
        from mpl_toolkits.mplot3d import proj3d
        x, y, _ = proj3d.proj_transform(*points.T, ax.get_proj())
        points = np.column_stack([x, y])
    disp = ax.transData.transform(points)
    return np.column_stack([disp[:, 0], fig.bbox.height - disp[:, 1]])


def figure_image(fig: Figure) -> np.ndarray:
    """(H, W, 4) uint8 RGBA of a figure, rendered on its Agg canvas."""
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba()).copy()


# ----------------------------------------------------------------------------- public entry points
def render_image(out: str | Path, event: int | None = None) -> np.ndarray:
    """The crack pattern at a snapshot as an (H, W, 4) uint8 RGBA image (for notebooks).

    Parameters
    ----------
    out : run folder written by ``tdem run``.
    event : snapshot event; default the last snapshot. Any other event raises TdemError.
    """
    fig, _ = view_figure(load_view(out, event))
    return figure_image(fig)


def stage_events(events: list[int]) -> list[int]:
    """The snapshots nearest to 1/3, 2/3 and the end of the run (ascending, no duplicates)."""
    ev = np.asarray(events)
    picks = {int(ev[np.argmin(np.abs(ev - ev[-1] * f))]) for f in (1 / 3, 2 / 3, 1.0)}
    return sorted(picks)


def render_run(out: str | Path, event: int | None = None, png: Path | None = None) -> list[Path]:
    """Write crack pictures of a run; returns the written paths.

    With no ``event``: ``OUT/renders/cracks_final.png``, ``cracks_<event>.png`` for the snapshots
    nearest to 1/3, 2/3 and the end of the run, and ``curve.png`` (force-displacement). With an
    ``event``: that snapshot only, to ``cracks_<event>.png``. ``png`` sets the path of the single
    picture (the event's, or the final one). Files are written atomically.
    """
    out = Path(out)
    renders = out / "renders"
    last = pick_event(out, event)
    if event is not None or png is not None:
        fig, _ = view_figure(load_view(out, last))
        return [save_png(fig, Path(png) if png is not None else renders / f"cracks_{last}.png")]
    paths = []
    for k in stage_events(snapshot_events(out)):
        data = png_bytes(view_figure(load_view(out, k))[0])
        names = ["cracks_final.png", f"cracks_{k}.png"] if k == last else [f"cracks_{k}.png"]
        for name in names:
            io.atomic_write(renders / name, data)
            paths.append(renders / name)
    if (out / "curve.csv").is_file() and len(io.read_curve(out / "curve.csv")):   # homogenize: no curve
        paths.append(plot_curve(out))
    log.info("wrote %d pictures to %s", len(paths), renders)
    return paths


def has_display() -> bool:
    """Whether an interactive window can open (X11/Wayland display, or macOS/Windows)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or \
        sys.platform in ("darwin", "win32")


def show(out: str | Path, event: int | None = None) -> None:
    """Open the crack picture of a snapshot in an interactive matplotlib window."""
    if not has_display():
        raise TdemError(str(out), "", "no display to open a window on (DISPLAY is not set); "
                        "use render_image or render_run for offscreen pictures", has_value=False)
    import matplotlib.pyplot as plt
    view = load_view(out, event)
    fig = plt.figure(figsize=figure_size(view), layout="constrained")
    draw(fig, view)
    plt.show()
