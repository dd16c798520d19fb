"""Matplotlib figures outside pyplot: an Agg canvas per figure, PNG bytes, atomic PNG files."""
from __future__ import annotations

from io import BytesIO
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from . import io

DPI = 150


def agg_figure(figsize: tuple[float, float], dpi: int = DPI) -> Figure:
    """A Figure with its own Agg canvas (constrained layout), outside pyplot."""
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def png_bytes(fig: Figure) -> bytes:
    """The figure as PNG bytes."""
    buf = BytesIO()
    fig.savefig(buf, format="png", dpi=fig.dpi)
    return buf.getvalue()


def save_png(fig: Figure, path: Path) -> Path:
    """Write the figure to ``path`` atomically (temporary file, then os.replace)."""
    io.atomic_write(Path(path), png_bytes(fig))
    return Path(path)
