"""A pyplot-free matplotlib Figure and its atomic PNG output (shared by every ``plot_*`` function).

>>> fig = new_figure((4, 3))
>>> type(fig).__name__, fig.get_size_inches().tolist()
('Figure', [4.0, 3.0])
"""

from __future__ import annotations

import io
from pathlib import Path

from matplotlib.figure import Figure

from semgraph.atomicio import atomic_write_bytes


def new_figure(figsize) -> Figure:
    """A :class:`~matplotlib.figure.Figure` of ``figsize`` inches outside pyplot (no window, no backend change)."""
    return Figure(figsize=figsize, layout=None)


def save_png(fig: Figure, path, dpi: int, *, tight: bool = True) -> Path | None:
    """Write ``fig`` as a PNG at ``path`` (``.png`` added to a name without suffix) atomically; nothing when
    ``path`` is None.  Returns the path written.  Raises ValueError for another suffix or a missing folder."""
    if path is None:
        return None
    p = Path(path)
    if p.suffix.lower() not in ("", ".png"):
        raise ValueError(f"path {str(p)!r}: only PNG output is supported (use a .png name)")
    if p.suffix == "":
        p = p.with_suffix(".png")
    if not p.parent.exists():
        raise ValueError(f"path {str(p)!r}: folder {str(p.parent)!r} does not exist")
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format="png", **({"bbox_inches": "tight"} if tight else {}))
    atomic_write_bytes(p, buf.getvalue())
    return p
