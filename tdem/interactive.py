"""The crack facets of a 3D run as an interactive view: one self-contained HTML file (plotly, its
JavaScript embedded, works offline) that the reader turns, zooms and steps through the snapshots.

Each snapshot is a frame: the broken facets on the colour scale of the run's pictures
(tdem.render.run_scale), the facets below it light grey and translucent; the specimen's edges,
its bars, supports, loads and plates stay. A slider and play buttons step through the frames.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from . import io
from .errors import TdemError
from .model import BeamState

log = logging.getLogger(__name__)

HTML_NAME = "cracks_3d.html"
MAX_FRAMES = 40            # snapshots in the view: evenly picked (the last one always) beyond this
TRIANGLE_BUDGET = 1_500_000   # triangles over all frames: fewer frames for a run with many facets
ROLE_COLOURS = {"support": "#1b7a3a", "load": "#c0392b", "plate": "#7f7f7f"}


def frame_events(events: list[int], limit: int = MAX_FRAMES) -> list[int]:
    """At most ``limit`` of the snapshot events, evenly spread, first and last kept."""
    if len(events) <= limit:
        return list(events)
    picks = np.unique(np.round(np.linspace(0, len(events) - 1, limit)).astype(int))
    return [events[k] for k in picks]


def triangles(lat, beams: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The facets of ``beams`` as triangle fans: (vertices (V, 3), triangles (T, 3) into them,
    (T,) the index into ``beams`` of each triangle's facet)."""
    ptr, flat = lat.facet_ptr, lat.facet_vertices
    counts = (ptr[beams + 1] - ptr[beams]).astype(np.int64)
    used = np.concatenate([flat[ptr[b]:ptr[b + 1]] for b in beams]) if len(beams) else np.zeros(0, np.int64)
    keep, local = np.unique(used, return_inverse=True)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    tri, owner = [], []
    for m in np.unique(counts):
        sel = np.flatnonzero(counts == m)
        for k in range(1, m - 1):
            tri.append(np.column_stack([local[start[sel]], local[start[sel] + k], local[start[sel] + k + 1]]))
            owner.append(sel)
    if not tri:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    return lat.vertices[keep], np.concatenate(tri), np.concatenate(owner)


def _colorscale(samples: int = 11) -> list:
    from .render import CRACK_CMAP
    rgb = (CRACK_CMAP(np.linspace(0, 1, samples))[:, :3] * 255).round().astype(int)
    return [[float(t), f"rgb({r},{g},{b})"] for t, (r, g, b) in zip(np.linspace(0, 1, samples), rgb)]


def _facet_traces(lat, snap: dict, scale) -> list:
    """[grey below the scale, coloured] Mesh3d traces of one snapshot's broken facets."""
    import plotly.graph_objects as go
    from .cracks import openings
    beams = np.flatnonzero(snap["beam_state"] == BeamState.BROKEN)
    opening = openings(lat, float(snap["load_factor"]) * snap["u1"], beams) * scale.factor
    traces = []
    for grey in (True, False):
        sel = beams[(opening < scale.lo * scale.factor) == grey]
        op = opening[(opening < scale.lo * scale.factor) == grey]
        v, t, owner = triangles(lat, sel)
        v, t = v.astype(np.float32), t.astype(np.int32)          # half the bytes of the page
        common = dict(x=v[:, 0], y=v[:, 1], z=v[:, 2], i=t[:, 0], j=t[:, 1], k=t[:, 2],
                      flatshading=True, showscale=not grey, showlegend=False)
        if grey:
            traces.append(go.Mesh3d(**common, color="rgb(190,190,190)", opacity=0.35,
                                    name="below the scale", hoverinfo="skip"))
        else:
            traces.append(go.Mesh3d(**common, intensity=op[owner].astype(np.float32), intensitymode="cell",
                                    colorscale=_colorscale(), cmin=scale.lo * scale.factor,
                                    cmax=scale.hi * scale.factor, name="crack opening",
                                    colorbar=dict(title=dict(text=f"opening ({scale.unit})")),
                                    hovertemplate=f"opening %{{intensity:.3g}} {scale.unit}<extra></extra>"))
    return traces


def _box_lines(lo: np.ndarray, hi: np.ndarray, colour: str, name: str, width: float, legend: bool):
    """The 12 edges of a box as one Scatter3d line trace (edges separated by gaps)."""
    import plotly.graph_objects as go
    from .render import box_edges
    edges = box_edges(np.asarray(lo, float), np.asarray(hi, float))
    pts = np.concatenate([np.vstack([e, np.full((1, 3), np.nan)]) for e in edges])
    return go.Scatter3d(x=pts[:, 0], y=pts[:, 1], z=pts[:, 2], mode="lines", name=name,
                        line=dict(color=colour, width=width), hoverinfo="name", showlegend=legend)


def _static_traces(out: Path, lat, lo, hi, bars) -> list:
    """The specimen's edges, bars, supports, loads and plates."""
    import plotly.graph_objects as go
    from .record import read_scene_record, region_boxes
    traces = [_box_lines(lo, hi, "rgb(90,90,90)", "specimen", 2, False)]
    for k, bar in enumerate(bars):
        traces.append(go.Scatter3d(x=bar[:, 0], y=bar[:, 1], z=bar[:, 2], mode="lines",
                                   line=dict(color="rgb(40,40,40)", width=5), name="bars",
                                   legendgroup="bars", showlegend=k == 0, hoverinfo="name"))
    seen = set()
    for name, role, a, b, _ in region_boxes(read_scene_record(out), lat):
        a, b = np.clip(a, lo, hi), np.clip(b, lo, hi)
        traces.append(_box_lines(a, b, ROLE_COLOURS[role], role, 4, role not in seen))
        seen.add(role)
    return traces


def camera_eye(size: np.ndarray) -> np.ndarray:
    """The first camera position: in front of the x-y face, a little above and to the right,
    farther back for a compact specimen than for a slender one (the scene scaled to its longest
    side; its second side sets how much room it takes)."""
    second = float(np.sort(np.asarray(size, float))[-2] / np.max(size))
    return np.array([0.25, 0.4, 0.9]) * (1.0 + 1.2 * second)


def crack_html(out: str | Path) -> str:
    """The HTML text of the interactive view of a finished 3D run (TdemError otherwise)."""
    import plotly.graph_objects as go
    from .render import _force_at, _scene_name, force_text, pick_event, run_scale, snapshot_events
    from .results import snapshot_files
    out = Path(out)
    pick_event(out)                                     # a run folder with snapshots
    lat = io.load_lattice(out)
    if lat.dim != 3:
        raise TdemError(str(out), "", "the interactive view is for 3D runs (a 2D run's crack "
                        "maps are its renders/cracks_*.png)", has_value=False)
    lo, hi, bars = io.load_domain(out)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    scale = run_scale(out)
    files = snapshot_files(out)
    last = io.read_npz(files[max(files)])["beam_state"] == BeamState.BROKEN
    ptr = lat.facet_ptr
    per_frame = int(np.sum(np.maximum(ptr[1:] - ptr[:-1] - 2, 0)[last])) or 1
    events = frame_events(snapshot_events(out), int(np.clip(TRIANGLE_BUDGET // per_frame, 2, MAX_FRAMES)))
    static = _static_traces(out, lat, lo, hi, bars)
    name = _scene_name(out)

    def heading(ev: int) -> str:
        return f"{name}: event {ev}, force {force_text(_force_at(out, ev))}"

    frames = [go.Frame(data=_facet_traces(lat, io.read_npz(files[ev]), scale), name=str(ev),
                       traces=[0, 1], layout=dict(title=dict(text=heading(ev))))
              for ev in events]
    fig = go.Figure(data=list(frames[-1].data) + static, frames=frames)
    steps = [dict(method="animate", label=str(ev),
                  args=[[str(ev)], dict(mode="immediate", frame=dict(duration=0, redraw=True),
                                        transition=dict(duration=0))]) for ev in events]
    play = dict(frame=dict(duration=700, redraw=True), fromcurrent=True, transition=dict(duration=0))
    fig.update_layout(
        title=dict(text=heading(events[-1])),
        scene=dict(aspectmode="manual", aspectratio=dict(zip("xyz", (hi - lo) / float(np.max(hi - lo)))),
                   xaxis_title="x (m)", yaxis_title="y (m)", zaxis_title="z (m)",
                   camera=dict(up=dict(x=0, y=1, z=0), eye=dict(zip("xyz", camera_eye(hi - lo))))),
        sliders=[dict(active=len(events) - 1, steps=steps, currentvalue=dict(prefix="event "),
                      pad=dict(t=30))],
        updatemenus=[dict(type="buttons", direction="left", x=0.0, y=0.0, xanchor="left", yanchor="top",
                          buttons=[dict(label="play", method="animate", args=[None, play]),
                                   dict(label="pause", method="animate",
                                        args=[[None], dict(mode="immediate", frame=dict(duration=0))])])],
        legend=dict(x=0.0, y=1.0), margin=dict(l=0, r=0, t=50, b=0), height=720)
    return fig.to_html(include_plotlyjs=True, full_html=True, auto_play=False,
                       config=dict(displaylogo=False))


def write_crack_html(out: str | Path, dest: str | Path | None = None) -> Path:
    """Write the interactive view of a 3D run (atomically); default ``OUT/renders/cracks_3d.html``."""
    out = Path(out)
    path = Path(dest) if dest is not None else out / "renders" / HTML_NAME
    io.atomic_write(path, crack_html(out))
    return path


def write_run_view(out: str | Path) -> list[Path]:
    """What a 3D run writes at its end: [``OUT/renders/cracks_3d.html``], or [] (with a
    warning) where plotly is not installed."""
    try:
        import plotly  # noqa: F401
    except ImportError as exc:
        log.warning("no interactive view (%s): install plotly (requirements.txt)", exc)
        return []
    return [write_crack_html(out)]
