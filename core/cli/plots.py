"""Plots of a simulation's statistics (``python -m core simulate --plot``, ``make demo``'s curves.png).

matplotlib is optional: without it :func:`plot_stats` writes nothing and returns False.
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import ProcAgeError


def plot_stats(stats: dict, path: str) -> bool:
    """Plot destroyed fraction and mean composite per group over frames; False when matplotlib is missing."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    frames = [f["frame"] for f in stats["frames"]]
    groups = sorted({g for f in stats["frames"] for g in f["groups"]})
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for g in groups:
        axes[0].plot(frames, [f["groups"].get(g, {}).get("destroyed", np.nan) for f in stats["frames"]], label=g)
        axes[1].plot(frames, [f["groups"].get(g, {}).get("composite", np.nan) for f in stats["frames"]], label=g)
    axes[0].set_title("destroyed fraction")
    axes[1].set_title("mean composite")
    for ax in axes:
        ax.set_xlabel("frame")
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7)
    fig.suptitle(stats["scenario"])
    fig.tight_layout()
    try:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        fig.savefig(path, dpi=100)
    except OSError as exc:
        raise ProcAgeError(f"cannot write the plot {path}: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return True
