"""Shared by the tutorial scripts: where they write their figures and runs (not a tutorial itself)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

FIGURES = Path(__file__).resolve().parent / "figures"
FIGURES.mkdir(exist_ok=True)


def workdir(name: str) -> Path:
    """A fresh folder for a tutorial's run files (``CFTLAB_TUTORIAL_OUT`` or a temporary folder)."""
    root = Path(os.environ.get("CFTLAB_TUTORIAL_OUT") or tempfile.mkdtemp(prefix="cftlab-tutorial-"))
    out = root / name
    out.mkdir(parents=True, exist_ok=True)
    return out


def save(fig, name: str) -> Path:
    """Write ``fig`` into the site's figure folder as ``name``.png and close it."""
    import matplotlib.pyplot as plt

    path = FIGURES / f"{name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")
    return path
