"""Offscreen pictures of a run's crack pattern (matplotlib Agg; no display needed).

Pictures are drawn on a ``matplotlib.figure.Figure`` with its own ``FigureCanvasAgg``, so the
pyplot state (and the backend a notebook or a user has chosen) is left alone; only :func:`show`
goes through pyplot. Broken facets are coloured by their crack opening; intact beams are not drawn.
A 2D run is drawn as its plane; a 3D run as views along its axes (docs/outputs.md): the side
view (every broken facet seen along the depth), a section through the middle of the depth (the
facets cut by that plane, as lines) and the plan, on one colour scale for all of a run's
snapshots, with its supports, loads and bearing plates.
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
FAINT_COLOR = (0.82, 0.82, 0.82, 1.0)   # 3D views: openings below the colour scale
UNDER_CMAP = CRACK_CMAP.with_extremes(under=FAINT_COLOR)
OUTLIER = 1.25             # colour scale: clip at the 99th percentile above this ratio
LOW_PERCENTILE = 25        # 3D colour scale: from this percentile of a run's openings
MICRONS = 1e-4             # m: a 3D colour scale whose top is below this reads in micrometres
MEMBER_WIDTH = 12.0         # inches: a 3D member (beam, tie) drawn at true scale
ROLE_STYLE = {"support": dict(ec="#1b7a3a", hatch="////"), "load": dict(ec="#c0392b", hatch="\\\\"),
              "plate": dict(ec="0.35", fc=(0.6, 0.6, 0.6, 0.45))}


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
    regions: tuple = ()                 # (name, role, lo (d,), hi (d,)): supports, loads, plates
    load_dir: np.ndarray | None = None  # (d,) unit direction of the first load's displacement
    scale: "OpeningScale | None" = None  # 3D: the run's colour scale (None: this view's own)
    spacing: np.ndarray | None = None   # (d,) grid cell size, m


@dataclass(frozen=True)
class OpeningScale:
    """The colour scale of a 3D run's crack views: openings from ``lo`` to ``hi`` (m), read in
    mm or, when ``hi`` is below MICRONS, in micrometres; ``clipped``: wider facets exist (they
    take the top colour), openings below ``lo`` are drawn light grey."""

    lo: float
    hi: float
    clipped: bool = False

    @property
    def unit(self) -> str:
        return "\u00b5m" if self.hi < MICRONS else "mm"

    @property
    def factor(self) -> float:
        return 1e6 if self.hi < MICRONS else 1e3

    def norm(self) -> Normalize:
        return Normalize(self.lo * self.factor, self.hi * self.factor)


def opening_scale(opening: np.ndarray) -> OpeningScale:
    """The scale that fits the openings given (m; a run's, all snapshots pooled): from their
    LOW_PERCENTILE-th percentile to the largest, or to the 99th percentile when a few outliers
    open more than OUTLIER times that (as :func:`opening_norm`)."""
    op = np.asarray(opening, float)
    op = op[op > 0]
    if not len(op):
        return OpeningScale(0.0, 1e-3)
    top = float(op.max())
    p99 = float(np.percentile(op, 99))
    clipped = top > OUTLIER * p99
    hi = p99 if clipped else top
    lo = min(float(np.percentile(op, LOW_PERCENTILE)), 0.5 * hi)
    return OpeningScale(lo, hi, clipped)


def run_openings(out: str | Path) -> np.ndarray:
    """The openings (m) of the broken facets of every snapshot of a run, pooled."""
    lat = io.load_lattice(Path(out))
    pooled = [np.zeros(0)]
    for f in snapshot_files(out).values():
        snap = io.read_npz(f)
        beams = np.flatnonzero(snap["beam_state"] == BeamState.BROKEN)
        pooled.append(openings(lat, float(snap["load_factor"]) * snap["u1"], beams))
    return np.concatenate(pooled)


_SCALES: dict = {}        # run_scale of a run folder, by its snapshot files' names, sizes, times


def run_scale(out: str | Path) -> OpeningScale:
    """The colour scale of all of a run's 3D crack pictures (:func:`opening_scale`), computed
    once per state of the run's snapshot files."""
    stamp = tuple((f.name, f.stat().st_size, f.stat().st_mtime_ns) for f in snapshot_files(out).values())
    key = (str(Path(out).resolve()), stamp)
    if key not in _SCALES:
        _SCALES.clear()
        _SCALES[key] = opening_scale(run_openings(out))
    return _SCALES[key]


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


def load_view(out: str | Path, event: int | None = None,
              scale: OpeningScale | None = None) -> CrackView:
    """The broken facets and their openings at a snapshot (default: the last one), with the
    scene's supports, loads and plates (scene.json) and, in 3D, the run's colour scale
    (``scale``, or :func:`run_scale`)."""
    from .record import load_direction, read_scene_record, region_boxes
    out = Path(out)
    event = pick_event(out, event)
    lat = io.load_lattice(out)
    lo, hi, bars = io.load_domain(out)
    snap = io.read_npz(snapshot_files(out)[event])
    beams = np.flatnonzero(snap["beam_state"] == BeamState.BROKEN)
    factor = float(snap["load_factor"])
    opening = openings(lat, factor * snap["u1"], beams)
    rec = read_scene_record(out)
    regions = tuple((name, role, a, b) for name, role, a, b, _ in region_boxes(rec, lat))
    if lat.dim == 3 and scale is None:
        scale = run_scale(out)
    return CrackView(_scene_name(out), lat.dim, event, factor, _force_at(out, event),
                     np.asarray(lo, float), np.asarray(hi, float), list(bars), beams,
                     facet_polygons(lat, beams), opening, regions, load_direction(rec, lat.dim),
                     scale, np.asarray(lat.spacing, float))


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
        extent = [np.subtract(*panel_limits(view, plane)[::-1]) for plane in view_planes(view)]
        if not is_member(view.lo, view.hi):
            wide = sum(e[0] / e[1] for e in extent)          # the panels' widths at unit height
            drawn = min((15.0 - 2.5) / wide, 6.0)
            return (float(drawn * wide + 2.5), float(drawn + 2.0))
        tall = sum(e[1] for e in extent) / extent[0][0]
        drawn = min(MEMBER_WIDTH - 2.2, 8.0 / tall)
        return (float(drawn + 2.2), float(drawn * tall + 3.2))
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


def is_member(lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether a 3D specimen is elongated (drawn as a member, :func:`view_axes`)."""
    return view_axes(lo, hi) != (0, 1, 2)


def panel_axes(lo: np.ndarray, hi: np.ndarray) -> tuple[int, int, int]:
    """(across, depth, up) specimen axes of the 3D views: a member's :func:`view_axes`; any
    other specimen seen along z, x across and y up."""
    return view_axes(lo, hi) if is_member(lo, hi) else (0, 2, 1)


def section_segments(facets: list, axis: int, at: float) -> tuple[np.ndarray, np.ndarray]:
    """Where the plane ``x[axis] = at`` cuts the (convex) facet polygons: (S, 2, 3) segments
    and the (S,) index of the facet of each."""
    segs, which = [], []
    for k, poly in enumerate(facets):
        side = poly[:, axis] - at
        nxt = np.roll(np.arange(len(poly)), -1)
        cross = np.flatnonzero((side > 0) != (side[nxt] > 0))
        if len(cross) < 2:
            continue
        a, b = poly[cross], poly[nxt[cross]]
        t = side[cross] / (side[cross] - side[nxt[cross]])
        pts = a + t[:, None] * (b - a)
        segs.append(pts[:2])
        which.append(k)
    if not segs:
        return np.zeros((0, 2, 3)), np.zeros(0, dtype=np.int64)
    return np.array(segs), np.array(which)


def _view_scale(view: CrackView) -> OpeningScale:
    return view.scale if view.scale is not None else opening_scale(view.opening)


def _colours(view: CrackView, scale: OpeningScale, which: np.ndarray) -> np.ndarray:
    """RGBA of the facets ``which`` on ``scale`` (grey below it)."""
    return UNDER_CMAP(scale.norm()(view.opening[which] * scale.factor))


def _load_arrow(view: CrackView, lo2: np.ndarray, hi2: np.ndarray, plane: list[int]):
    """(tail, tip) of the arrow along the load's direction at a load region (lo2, hi2 in
    ``plane``), outside the specimen: onto the region where the load pushes into it, away from
    it where the load pulls; None where the load runs across the plane."""
    if view.load_dir is None:
        return None
    d = np.asarray(view.load_dir, float)[plane]
    if np.linalg.norm(d) < 0.3:
        return None
    d = d / np.linalg.norm(d)
    dlo, dhi = view.lo[plane], view.hi[plane]
    c, half = (lo2 + hi2) / 2, (hi2 - lo2) / 2 * np.abs(d)
    along = float(np.abs(d) @ (dhi - dlo))
    length = min(0.15 * float(np.max(dhi - dlo)), 0.35 * along)

    def room(p, direction):          # how far the specimen reaches beyond p along direction
        far = np.where(direction > 0, dhi - p, p - dlo)
        return float(np.min(np.where(np.abs(direction) > 1e-9, far / np.maximum(np.abs(direction), 1e-9), np.inf)))

    e_plus, e_minus = c + d * np.linalg.norm(half), c - d * np.linalg.norm(half)
    if room(e_plus, d) <= room(e_minus, -d):
        return e_plus, e_plus + d * length                  # pulls: away from the face
    return e_minus - d * length, e_minus                    # pushes: onto the region


def _region_boxes(view: CrackView, plane: list[int]):
    """(role, lo, hi, arrow or None) of the view's regions in ``plane``, clipped to the specimen."""
    dlo, dhi = view.lo[plane], view.hi[plane]
    out = []
    for _, role, lo, hi in view.regions:
        lo2 = np.clip(np.asarray(lo, float)[plane], dlo, dhi)
        hi2 = np.clip(np.asarray(hi, float)[plane], dlo, dhi)
        if np.prod(hi2 - lo2) > 0.8 * np.prod(dhi - dlo):
            continue                        # a face seen face-on: it would cover the view
        out.append((role, lo2, hi2, _load_arrow(view, lo2, hi2, plane) if role == "load" else None))
    return out


def panel_limits(view: CrackView, plane: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of a 3D view in ``plane``: the specimen and the load arrows, padded."""
    reach = [view.lo[plane], view.hi[plane]]
    reach += [p for *_, arrow in _region_boxes(view, plane) if arrow is not None for p in arrow]
    a, b = np.min(reach, axis=0), np.max(reach, axis=0)
    pad = 0.03 * (b - a)
    return a - pad, b + pad


def _regions(ax: Axes, view: CrackView, plane: list[int], legend: bool) -> None:
    """Supports, loads and plates of the view in ``plane``: boxes around their particles,
    clipped to the specimen (supports and loads hatched, plates grey), and an arrow along the
    load."""
    seen = set()
    for role, lo2, hi2, arrow in _region_boxes(view, plane):
        style = dict(ROLE_STYLE[role])
        fc = style.pop("fc", "none")
        label = role if legend and role not in seen else None
        seen.add(role)
        ax.add_patch(Rectangle(lo2, *(hi2 - lo2), fc=fc, lw=0.9, zorder=2.5, label=label, **style))
        if arrow is not None:
            ax.annotate("", xy=arrow[1], xytext=arrow[0], zorder=6,
                        arrowprops=dict(arrowstyle="-|>", color=ROLE_STYLE["load"]["ec"], lw=1.6,
                                        shrinkA=0, shrinkB=0))


def _panel(ax: Axes, view: CrackView, plane: list[int], title_: str, section: tuple | None,
           scale: OpeningScale, legend: bool = False) -> None:
    """One 3D view on ``ax``: the outline, bars, regions and the broken facets seen along the
    third axis (``section`` None: every facet, projected, widest on top) or cut by the plane
    ``section = (axis, at)`` (as segments)."""
    from matplotlib.collections import PolyCollection
    lo, hi = view.lo[plane], view.hi[plane]
    ax.add_patch(Rectangle(lo, *(hi - lo), fill=False, ec=OUTLINE_COLOR, lw=1.0, zorder=1))
    near = float(np.max(view.spacing)) if view.spacing is not None else np.inf
    for bar in view.bars:
        if section is not None and np.min(np.abs(bar[:, section[0]] - section[1])) > near:
            continue
        ax.plot(bar[:, plane[0]], bar[:, plane[1]], color=BAR_COLOR, lw=1.6, solid_capstyle="butt",
                zorder=2)
    _regions(ax, view, plane, legend)
    if section is None and len(view.opening):
        order = np.argsort(view.opening)
        colours = _colours(view, scale, order)
        ax.add_collection(PolyCollection([view.facets[k][:, plane] for k in order],
                                         facecolors=colours, edgecolors=colours, linewidths=0.6,
                                         zorder=3))
    elif section is not None and len(view.opening):
        segs, which = section_segments(view.facets, *section)
        order = np.argsort(view.opening[which])
        ax.add_collection(LineCollection(segs[order][:, :, plane], colors=_colours(view, scale, which[order]),
                                         lw=2.0, capstyle="round", zorder=3))
    a, b = panel_limits(view, plane)
    ax.set_xlim(a[0], b[0])
    ax.set_ylim(a[1], b[1])
    ax.set_aspect("equal", adjustable="box")
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    ax.tick_params(labelsize=7)
    ax.set_xlabel(f"{'xyz'[plane[0]]} (m)", fontsize=8)
    ax.set_ylabel(f"{'xyz'[plane[1]]} (m)", fontsize=8)
    ax.set_title(title_, fontsize=9, loc="left")
    ax.tdem_plane = tuple(plane)


def view_planes(view: CrackView) -> list[list[int]]:
    """The (horizontal, vertical) specimen axes of the three 3D views: side view, section, plan
    (a member) or end view (any other specimen)."""
    across, depth, up = panel_axes(view.lo, view.hi)
    third = [across, depth] if is_member(view.lo, view.hi) else [depth, up]
    return [[across, up], [across, up], third]


def draw_views(fig: Figure, view: CrackView) -> Axes:
    """A 3D run's crack picture: the side view along the depth axis, the section through the
    middle of the depth and the plan (stacked for a member, side by side otherwise), the run's
    colour scale (openings below it light grey), supports, loads and plates. Returns the side
    view's axes (``tdem_plane`` tells :func:`to_pixels` which specimen axes it shows)."""
    member = is_member(view.lo, view.hi)
    planes = view_planes(view)
    across, depth, up = panel_axes(view.lo, view.hi)
    mid = float(view.lo[depth] + view.hi[depth]) / 2
    names = "xyz"
    extent = [np.subtract(*panel_limits(view, plane)[::-1]) for plane in planes]
    if member:
        axes = fig.subplots(3, 1, sharex=True, height_ratios=[e[1] for e in extent])
    else:
        axes = fig.subplots(1, 3, width_ratios=[e[0] / e[1] for e in extent])
    scale = _view_scale(view)
    titles = (f"side view along {names[depth]} (every broken facet)",
              f"section {names[depth]} = {mid:.3g} m (the facets this plane cuts)",
              f"{'plan' if member else 'end view'} along {names[up] if member else names[across]}")
    for k, (ax, plane, name) in enumerate(zip(axes, planes, titles)):
        _panel(ax, view, plane, name, (depth, mid) if k == 1 else None, scale, legend=k == 0)
    if view.regions:
        axes[0 if member else 2].legend(*axes[0].get_legend_handles_labels(), loc="upper left",
                                        bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    if member:
        for ax in axes[:2]:
            ax.tick_params(labelbottom=False)
            ax.set_xlabel("")
    sm = ScalarMappable(norm=scale.norm(), cmap=UNDER_CMAP)
    below = bool(np.any(view.opening < scale.lo)) and scale.lo > 0
    extend = {(True, True): "both", (True, False): "min", (False, True): "max"}.get(
        (below, scale.clipped), "neither")
    low = f"{scale.lo * scale.factor:.3g} {scale.unit}"
    fig.colorbar(sm, ax=list(axes), location="bottom", shrink=0.6, aspect=45, pad=0.02,
                 extend=extend, label=f"crack opening ({scale.unit}), one scale for all snapshots"
                 f"; grey: below {low}")
    fig.suptitle(title(view), fontsize=10)
    return axes[0]


def draw(fig: Figure, view: CrackView) -> Axes:
    """The crack picture of ``view`` on ``fig`` (2D: the plane; 3D: :func:`draw_views`);
    returns its main axes."""
    if view.dim == 2:
        return draw_2d(fig, view)
    return draw_views(fig, view)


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
    nearest to 1/3, 2/3 and the end of the run, and ``curve.png`` (tdem.plots.plot_curve). With an
    ``event``: that snapshot only, to ``cracks_<event>.png``. ``png`` sets the path of the single
    picture (the event's, or the final one). Files are written atomically.
    """
    out = Path(out)
    renders = out / "renders"
    last = pick_event(out, event)
    scale = run_scale(out) if io.load_lattice(out).dim == 3 else None
    if event is not None or png is not None:
        fig, _ = view_figure(load_view(out, last, scale))
        return [save_png(fig, Path(png) if png is not None else renders / f"cracks_{last}.png")]
    paths = []
    for k in stage_events(snapshot_events(out)):
        data = png_bytes(view_figure(load_view(out, k, scale))[0])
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
