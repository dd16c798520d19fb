"""Curves of a finished run (matplotlib, PNG, atomic writes): force-displacement, crack openings."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import TdemError
from .io import read_curve
from .figures import agg_figure, save_png
from .metrics import envelope
from .results import crack_history, read_cracks

CURVE_COLUMNS = {"event": 0, "load_factor": 1, "displacement": 2}
X_LABELS = {"event": "event", "load_factor": "load factor", "displacement": "displacement (m)"}
FORCE_UNITS = ((1e6, "MN"), (1e3, "kN"), (1.0, "N"))


def force_unit(force: np.ndarray) -> tuple[float, str]:
    """(scale, unit) so that force / scale reads well: N, kN or MN."""
    top = float(np.max(np.abs(force))) if len(force) else 0.0
    return next(((s, u) for s, u in FORCE_UNITS if top >= s), (1.0, "N"))


def _curve(out: Path) -> np.ndarray:
    path = out / "curve.csv"
    if not path.is_file():
        raise TdemError(str(out), "", "not a finished run folder (no curve.csv)", has_value=False)
    return read_curve(path)


def plot_curve(out: str | Path, png: Path | None = None, x: str = "displacement",
               x_scale: float = 1.0, x_label: str | None = None) -> Path:
    """The saw-tooth force curve (every event, thin) and its envelope (thick), as a PNG.

    Parameters
    ----------
    out : run folder.
    png : picture path; default ``OUT/renders/curve.png``.
    x : abscissa column of curve.csv: "displacement" (m), "load_factor" or "event".
    x_scale : factor on the abscissa, e.g. 1 / length to plot a strain.
    x_label : abscissa label; default from ``x`` (and ``x_scale``).

    The curve starts at the origin: the lattice is linear elastic up to the first event.
    """
    out = Path(out)
    if x not in CURVE_COLUMNS:
        raise TdemError(str(out), "x", f"must be one of {', '.join(CURVE_COLUMNS)}", x)
    curve = _curve(out)
    xs = np.concatenate([[0.0], curve[:, CURVE_COLUMNS[x]] * x_scale])
    force = np.concatenate([[0.0], curve[:, 3]])
    scale, unit = force_unit(force)
    fig = agg_figure((6.4, 4.4))
    ax = fig.add_subplot()
    ax.plot(xs, force / scale, lw=0.6, color="0.45", label="every event")
    xe, fe = envelope(xs, force)
    ax.plot(xe, fe / scale, lw=2.0, color="C3", label="envelope")
    default = X_LABELS[x] if x_scale == 1.0 else f"{X_LABELS[x]} \u00d7 {x_scale:g}"
    ax.set(xlabel=x_label or default, ylabel=f"force ({unit})")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    return save_png(fig, Path(png) if png is not None else out / "renders" / "curve.png")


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
