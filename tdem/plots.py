"""Curves of a finished run (matplotlib, PNG, atomic writes): force-displacement, crack openings."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import TdemError
from .io import read_curve
from .figures import agg_figure, save_png
from .metrics import envelope  # noqa: F401 (the running maximum, re-exported)
from .results import crack_history, read_cracks

CURVE_COLUMNS = {"event": 0, "load_factor": 1, "displacement": 2}
X_LABELS = {"event": "event", "load_factor": "load factor", "displacement": "displacement (m)"}
FORCE_UNITS = ((1e6, "MN"), (1e3, "kN"), (1.0, "N"))
MARKS = {"first_cracking": ("o", "C0", "first cracking"), "first_yield": ("^", "C2", "first yield"),
         "peak": ("*", "C3", "peak"), "stop": ("X", "0.2", "stop")}


def force_unit(force: np.ndarray) -> tuple[float, str]:
    """(scale, unit) so that force / scale reads well: MN from 1 MN, kN from 1 kN, else N."""
    top = float(np.max(np.abs(force))) if len(force) else 0.0
    return next(((s, u) for s, u in FORCE_UNITS if top >= s), (1.0, "N"))


def _curve(out: Path) -> np.ndarray:
    path = out / "curve.csv"
    if not path.is_file():
        raise TdemError(str(out), "", "not a finished run folder (no curve.csv)", has_value=False)
    return read_curve(path)


def carrying_envelope(force: np.ndarray) -> np.ndarray:
    """Row indices of the load-carrying envelope of a saw-tooth curve, ascending: up to the
    peak the events that carry more than every event before them, after it the events that
    carry more than every event after them (the last event included). It rises with the
    running maximum and, once the member fails, falls with the largest force it will still
    carry (a running maximum would stay at the peak)."""
    f = np.asarray(force, float)
    if not len(f):
        return np.zeros(0, dtype=np.int64)
    peak = int(np.argmax(f))
    ahead = np.maximum.accumulate(f[:peak + 1])
    rising = np.flatnonzero(np.r_[True, ahead[1:] > ahead[:-1]])
    tail = f[peak:][::-1]
    behind = np.maximum.accumulate(tail)
    falling = peak + len(tail) - 1 - np.flatnonzero(np.r_[True, behind[1:] > behind[:-1]])
    return np.unique(np.concatenate([rising, falling]))


def saw_tooth(x: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The path of the elastic-prediction curve through its events (both from the origin): up
    the secant to each event (x_k, F_k), then down at x_k to the next secant, F_(k+1) x_k / x_(k+1)
    (x a displacement or a load factor: the force is proportional to it between events)."""
    x, f = np.asarray(x, float), np.asarray(force, float)
    if len(x) < 2:
        return np.concatenate([[0.0], x]), np.concatenate([[0.0], f])
    after = f[1:] * np.divide(x[:-1], x[1:], out=np.zeros(len(x) - 1), where=x[1:] != 0)
    px = np.concatenate([[0.0], np.column_stack([x[:-1], x[:-1]]).ravel(), [x[-1]]])
    py = np.concatenate([[0.0], np.column_stack([f[:-1], after]).ravel(), [f[-1]]])
    return px, py


def curve_scales(out: Path, curve: np.ndarray, x: str = "displacement"):
    """(x factor, x label, y factor, y label, x unit, y unit) of a run's curve picture: a
    uniaxial test (scene.json) as stress (MPa, |force| / loaded face area) against strain (per
    mille, displacement / specimen length along the axis); any other run as force (MN, kN or N
    by force_unit) against the imposed displacement (mm)."""
    from .record import read_scene_record, uniaxial_geometry
    geometry = None
    if x == "displacement" and (out / "lattice.npz").is_file():
        rec = read_scene_record(out)
        if rec is not None and rec["analysis"]["kind"] == "uniaxial":
            from .io import load_domain, load_lattice
            lo, hi, _ = load_domain(out)
            geometry = uniaxial_geometry(rec, load_lattice(out), lo, hi)
    if geometry is not None:
        length, area = geometry
        return (1e3 / length, "strain (\u2030)", 1e-6 / area, "stress (MPa)", "\u2030", "MPa")
    scale, unit = force_unit(curve[:, 3])
    if x == "displacement":
        return 1e3, "imposed displacement (mm)", 1.0 / scale, f"force ({unit})", "mm", unit
    return 1.0, X_LABELS[x], 1.0 / scale, f"force ({unit})", "", unit


def curve_marks(out: Path, curve: np.ndarray) -> dict[str, int | None]:
    """Rows of curve.csv of the first cracking, the first yield and the peak
    (tdem.record.milestones; only the peak without the run's lattice) and the last event."""
    from .record import milestones
    last = {"stop": len(curve) - 1 if len(curve) else None}
    if (out / "lattice.npz").is_file():
        from .io import load_lattice
        return milestones(curve, load_lattice(out)) | last
    return {"first_cracking": None, "first_yield": None,
            "peak": int(np.argmax(curve[:, 3])) if len(curve) else None} | last


def curve_title(out: Path) -> str:
    """"scene: stop reason in words" of a finished run (the folder name without a summary)."""
    import json
    import textwrap
    from .record import read_scene_record, stop_words
    try:
        summary = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return out.name
    text = f"{summary.get('scene', out.name)}: {stop_words(summary, read_scene_record(out))}"
    return "\n".join(textwrap.wrap(text, 70))


def plot_curve(out: str | Path, png: Path | None = None, x: str = "displacement",
               x_scale: float | None = None, x_label: str | None = None) -> Path:
    """:func:`curve_figure` written as a PNG (atomically); default ``OUT/renders/curve.png``."""
    out = Path(out)
    fig = curve_figure(out, x, x_scale, x_label)
    return save_png(fig, Path(png) if png is not None else out / "renders" / "curve.png")


def curve_figure(out: str | Path, x: str = "displacement", x_scale: float | None = None,
                 x_label: str | None = None):
    """The curve of a run as a Figure: the saw-tooth path through every event (thin), the
    load-carrying envelope (thick, :func:`carrying_envelope`), marks at the first cracking, the
    first yield and the peak (with their values in the legend), the stop reason in the title.

    Parameters
    ----------
    out : run folder.
    x : abscissa column of curve.csv: "displacement", "load_factor" or "event".
    x_scale : factor on the abscissa column (and x_label its label) instead of the default
        (:func:`curve_scales`: mm, or per mille strain for a uniaxial test); the ordinate is
        then the force.

    The curve starts at the origin: the lattice is linear elastic up to the first event.
    """
    out = Path(out)
    if x not in CURVE_COLUMNS:
        raise TdemError(str(out), "x", f"must be one of {', '.join(CURVE_COLUMNS)}", x)
    curve = _curve(out)
    fx, xl, fy, yl, xu, yu = curve_scales(out, curve, x if x_scale is None else "load_factor")
    if x_scale is not None:
        fx, xl, xu = x_scale, x_label or f"{X_LABELS[x]} \u00d7 {x_scale:g}", ""
        fy, yu = 1.0 / force_unit(curve[:, 3])[0], force_unit(curve[:, 3])[1]
        yl = f"force ({yu})"
    xs, ys = curve[:, CURVE_COLUMNS[x]] * fx, np.abs(curve[:, 3]) * fy
    fig = agg_figure((7.0, 4.8))
    ax = fig.add_subplot()
    px, py = saw_tooth(xs, ys) if x != "event" else (np.r_[0.0, xs], np.r_[0.0, ys])
    ax.plot(px, py, lw=0.5, color="0.55", label="every event (saw-tooth)")
    env = carrying_envelope(ys)
    ax.plot(np.r_[0.0, xs[env]], np.r_[0.0, ys[env]], lw=1.8, color="C3",
            label="envelope (load-carrying)")
    for key, row in curve_marks(out, curve).items():
        if row is None:
            continue
        marker, colour, name = MARKS[key]
        ax.plot(xs[row], ys[row], marker, ms=12 if marker == "*" else 8, color=colour, mec="k",
                mew=0.6, zorder=5, label=f"{name}: {ys[row]:.4g} {yu} at {xs[row]:.3g} {xu}".rstrip())
    ax.set(xlabel=x_label or xl, ylabel=yl, xlim=(0, None), ylim=(0, None))
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(curve_title(out), fontsize=9)
    return fig


def first_cracks(out: str | Path, count: int) -> list[int]:
    """Ids of the ``count`` largest cracks (most facets) of the final snapshot, ordered by id.

    Ties in size go to the older crack (smaller id). A crack's id is the event of its first break.
    """
    rows = read_cracks(out)
    if not len(rows):
        return []
    final = rows[rows[:, 0] == rows[:, 0].max()]
    order = np.lexsort((final[:, 1], -final[:, 2]))      # facets descending, then id
    return sorted(int(c) for c in final[order[:count], 1])


def _check_ids(out: Path, crack_ids: list[int]) -> None:
    known = set(read_cracks(out)[:, 1].astype(int).tolist())
    for c in crack_ids:
        if c not in known:
            raise TdemError(str(out), "crack", "no crack with this id in cracks.csv", c)


def plot_crack_openings(out: str | Path, crack_ids, png: Path | None = None,
                        labels: list[str] | None = None) -> Path:
    """Largest (solid) and mean (dashed) opening (mm) of the given cracks against the force.

    Parameters
    ----------
    crack_ids : crack ids as in cracks.csv (the event of each crack's first break).
    png : picture path; default ``OUT/renders/crack_openings.png``.
    labels : legend names, one per crack; default "crack <id>".

    One point per snapshot (tdem.results.crack_history); 0 before the crack exists.
    """
    out = Path(out)
    ids = [int(c) for c in crack_ids]
    _check_ids(out, ids)
    labels = list(labels) if labels is not None else [f"crack {c}" for c in ids]
    if len(labels) != len(ids):
        raise TdemError(str(out), "labels", f"need one label per crack ({len(ids)})", len(labels))
    scale, unit = force_unit(_curve(out)[:, 3])
    fig = agg_figure((6.4, 4.4))
    ax = fig.add_subplot()
    for k, (c, label) in enumerate(zip(ids, labels)):
        h = crack_history(out, crack=c)
        f = h["force"] / scale
        ax.plot(f, h["opening_max"] * 1e3, "o-", ms=3, lw=1.4, color=f"C{k}", label=f"{label}, max")
        ax.plot(f, h["opening_mean"] * 1e3, "--", lw=1.0, color=f"C{k}", label=f"{label}, mean")
    ax.set(xlabel=f"force ({unit})", ylabel="crack opening (mm)", ylim=(0, None))
    ax.grid(alpha=0.3)
    if ids:
        ax.legend(loc="best", fontsize=8)
    return save_png(fig, Path(png) if png is not None else out / "renders" / "crack_openings.png")
