"""Writing a matplotlib figure: the one place that makes the folder, saves and closes (a figure left open
keeps its memory for the life of the process).

Example:
    >>> fig, ax = plt.subplots()
    >>> save_figure(fig, "results/plot.png")
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def save_figure(fig: Any, path: str | Path, dpi: int = 110, tight: bool = True) -> Path:
    """Lay ``fig`` out (``tight_layout``), write it to ``path`` (folders made), close it; returns the path."""
    import matplotlib.pyplot as plt

    if tight:
        fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
