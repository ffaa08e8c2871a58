"""``figure.png``: the paper's Fig. 5 layout for one session.

A 3D view and the X-Y, X-Z and Y-Z projections. The raw camera cloud is drawn in yellow; the
refined cloud's points carry the GP's predicted hardness (colour and size); probed points are
blue-edged markers sized by their measured hardness.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _sizes(values: np.ndarray, lo: float, hi: float, smallest: float, largest: float):
    span = max(hi - lo, 1e-12)
    return smallest + (largest - smallest) * np.clip((values - lo) / span, 0.0, 1.0)


def plot_session_figure(
    path: str | Path,
    raw_points: np.ndarray,
    map_points: np.ndarray,
    map_hardness: np.ndarray,
    probe_points: np.ndarray,
    probe_hardness: np.ndarray,
    title: str,
    max_map_points: int = 2500,
    seed: int = 0,
) -> None:
    """Writes the four-view figure (m, N/mm) to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    raw_points = np.asarray(raw_points).reshape(-1, 3)
    map_points = np.asarray(map_points).reshape(-1, 3)
    probe_points = np.asarray(probe_points).reshape(-1, 3)
    map_hardness = np.asarray(map_hardness).reshape(-1)
    probe_hardness = np.asarray(probe_hardness).reshape(-1)
    rng = np.random.default_rng(seed)
    if len(map_points) > max_map_points:
        keep = rng.choice(len(map_points), max_map_points, replace=False)
        map_points, map_hardness = map_points[keep], map_hardness[keep]
    values = np.concatenate([map_hardness, probe_hardness])
    values = values[np.isfinite(values)]
    lo, hi = (float(values.min()), float(values.max())) if len(values) else (0.0, 1.0)
    norm = matplotlib.colors.Normalize(lo, hi)
    mm = 1000.0

    fig = plt.figure(figsize=(12, 9))
    views = [(None, "3D"), ((0, 1), "X-Y"), ((0, 2), "X-Z"), ((1, 2), "Y-Z")]
    labels = "xyz"
    scatter = None
    for slot, (axes_pair, name) in enumerate(views, start=1):
        if axes_pair is None:
            ax = fig.add_subplot(2, 2, slot, projection="3d")
            project = lambda p: (p[:, 0] * mm, p[:, 1] * mm, p[:, 2] * mm)  # noqa: E731
            ax.set_zlabel("z (mm)")
        else:
            ax = fig.add_subplot(2, 2, slot)
            i, j = axes_pair
            project = lambda p, i=i, j=j: (p[:, i] * mm, p[:, j] * mm)  # noqa: E731
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel(f"{labels[i]} (mm)")
            ax.set_ylabel(f"{labels[j]} (mm)")
        ax.scatter(*project(raw_points), s=1, c="gold", alpha=0.35, label="raw cloud")
        scatter = ax.scatter(
            *project(map_points),
            s=_sizes(map_hardness, lo, hi, 1, 12),
            c=map_hardness,
            cmap="viridis",
            norm=norm,
            label="predicted",
        )
        if len(probe_points):
            ax.scatter(
                *project(probe_points),
                s=_sizes(probe_hardness, lo, hi, 20, 120),
                c=probe_hardness,
                cmap="viridis",
                norm=norm,
                edgecolors="blue",
                linewidths=1.5,
                label="probed",
            )
        ax.set_title(name)
        if slot == 1:
            ax.set_xlabel("x (mm)")
            ax.set_ylabel("y (mm)")
            ax.legend(loc="upper left", fontsize=8, markerscale=2)
    fig.subplots_adjust(wspace=0.45, hspace=0.3)
    fig.colorbar(scatter, ax=fig.axes, shrink=0.6, label="hardness (N/mm)")
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
