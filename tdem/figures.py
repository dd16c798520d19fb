"""Matplotlib figures outside pyplot: an Agg canvas per figure, PNG bytes, atomic PNG files."""
from __future__ import annotations

from io import BytesIO
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from . import io

DPI = 150
SOFTWARE = "tdem (matplotlib)"     # a PNG's Software text: the pictures tdem may replace


def is_own_png(path: Path) -> bool:
    """Whether ``path`` is a PNG file tdem wrote (its Software text, in the first chunks)."""
    head = io.file_head(path, 4096)
    return head.startswith(b"\x89PNG\r\n\x1a\n") and b"Software\x00" + SOFTWARE.encode() in head


def agg_figure(figsize: tuple[float, float], dpi: int = DPI) -> Figure:
    """A Figure with its own Agg canvas (constrained layout), outside pyplot."""
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def png_bytes(fig: Figure) -> bytes:
    """The figure as PNG bytes."""
    buf = BytesIO()
    fig.savefig(buf, format="png", dpi=fig.dpi, metadata={"Software": SOFTWARE})
    return buf.getvalue()


def save_png(fig: Figure, path: Path) -> Path:
    """Write the figure to ``path`` atomically (temporary file, then os.replace)."""
    io.atomic_write(Path(path), png_bytes(fig))
    return Path(path)
