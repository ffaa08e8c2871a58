"""``figure.png``: one session at a glance, after the paper's Fig. 5.

Six panels on axes fitted to the object (mm, world frame W): a 3D view and the X-Y, X-Z and Y-Z
projections of the map's predicted hardness, the X-Y view of its standard deviation, and the
measured hardness in probe order. The raw camera cloud is light grey under the map; the map
uses the session's one colour scale (``colour_scale``: viridis over the map's hardness range, the
same as ``hardness_map.ply``); probes are black-edged markers of one size filled with their
measured hardness and numbered in the order they were made (1 = first), circles for layer 1
(GP1, top surface) and triangles for layer 2 (GP2).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hardprobe.colour_scale import HARDNESS_COLORMAP, hardness_range
from hardprobe.planning.hardness_map import HardnessMap

#: Colormap of the std panel: not viridis, so it is not read on the hardness colour bar.
STD_COLORMAP = "magma"
RAW_COLOUR = "0.72"
MM = 1000.0
PROBE_MARKERS = {1: "o", 2: "^"}


def _object_limits(points: np.ndarray, margin_mm: float = 3.0) -> np.ndarray:
    """(3, 2) mm: per-axis min and max of ``points`` (m) plus a margin."""
    lo = points.min(axis=0) * MM - margin_mm
    hi = points.max(axis=0) * MM + margin_mm
    return np.stack([lo, hi], axis=1)


def plot_session_figure(
    path: str | Path, raw_points: np.ndarray | None, hardness_map: HardnessMap, title: str
) -> None:
    """Writes :func:`session_figure` to ``path`` (PNG, 1500 x 950 px)."""
    import matplotlib.pyplot as plt

    fig = session_figure(raw_points, hardness_map, title)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def session_figure(
    raw_points: np.ndarray | None,
    hardness_map: HardnessMap,
    title: str,
    max_map_points: int = 4000,
    seed: int = 0,
):
    """The six-panel matplotlib figure of ``hardness_map`` (m, N/mm) over the raw cloud (m);
    at most ``max_map_points`` map points are drawn, a seeded random subset."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.ticker import MaxNLocator

    raw = np.empty((0, 3)) if raw_points is None else np.asarray(raw_points).reshape(-1, 3)
    points = hardness_map.points
    hardness, std = hardness_map.hardness, hardness_map.hardness_std
    probes, probe_hardness = hardness_map.t2[:, :3], hardness_map.t2[:, 3]
    phases = hardness_map.t2_phase
    if len(points) > max_map_points:
        keep = np.random.default_rng(seed).choice(len(points), max_map_points, replace=False)
        points, hardness, std = points[keep], hardness[keep], std[keep]
    lo, hi = hardness_range(hardness_map.hardness)
    norm = matplotlib.colors.Normalize(lo, hi)
    std_lo, std_hi = hardness_range(hardness_map.hardness_std)
    std_norm = matplotlib.colors.Normalize(std_lo, std_hi)
    # magma without its near-white top, which would vanish on the white background.
    std_cmap = matplotlib.colors.ListedColormap(
        matplotlib.colormaps[STD_COLORMAP](np.linspace(0.0, 0.85, 256))
    )
    limits = _object_limits(np.concatenate([points, probes]))
    raw = raw[np.all((raw * MM >= limits[:, 0]) & (raw * MM <= limits[:, 1]), axis=1)]

    fig = plt.figure(figsize=(15, 9.5))
    grid = fig.add_gridspec(
        2, 3, left=0.05, right=0.95, bottom=0.07, top=0.93, wspace=0.3, hspace=0.22
    )
    labels = "xyz"

    def draw_probes(ax, axes_pair, filled=True):
        """One marker size; filled with the measured hardness, or hollow on the std panel."""
        depth = {"depthshade": False} if len(axes_pair) == 3 else {}
        for phase, marker in PROBE_MARKERS.items():
            rows = phases == phase
            fill = (
                {"c": probe_hardness[rows], "cmap": HARDNESS_COLORMAP, "norm": norm}
                if filled
                else {"facecolors": "none"}
            )
            ax.scatter(
                *(probes[rows, i] * MM for i in axes_pair),
                s=70,
                marker=marker,
                edgecolors="black",
                linewidths=1.2,
                zorder=3,
                **fill,
                **depth,
            )
        for number, p in enumerate(probes * MM, start=1):
            at = [p[i] for i in axes_pair]
            if len(axes_pair) == 3:
                ax.text(*at, f" {number}", fontsize=8, zorder=4)
            else:
                ax.annotate(str(number), at, xytext=(4, 4), textcoords="offset points", fontsize=8)

    def projection(cell, axes_pair, values, cmap, value_norm, name, filled=True):
        """A 2D view on the object's limits: equal scales for X-Y, height stretched otherwise."""
        ax = fig.add_subplot(cell)
        i, j = axes_pair
        ax.scatter(raw[:, i] * MM, raw[:, j] * MM, s=2, c=RAW_COLOUR)
        shown = ax.scatter(
            points[:, i] * MM, points[:, j] * MM, s=6, c=values, cmap=cmap, norm=value_norm
        )
        draw_probes(ax, axes_pair, filled)
        ax.set_xlim(*limits[i])
        ax.set_ylim(*limits[j])
        if j != 2:
            ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(f"{labels[i]} (mm)")
        ax.set_ylabel(f"{labels[j]} (mm)")
        ax.set_title(name)
        return ax, shown

    # The 3D box drawn a tenth narrower than its cell: its z label, right of the box, would
    # otherwise fall on the X-Y panel's y label.
    cell = grid[0, 0].get_position(fig)
    ax3d = fig.add_axes(
        (cell.x0 - 0.02, cell.y0, 0.9 * cell.width, cell.height),
        projection="3d",
        computed_zorder=False,
    )
    ax3d.scatter(*(raw.T * MM), s=1, c=RAW_COLOUR, depthshade=False)
    ax3d.scatter(
        *(points.T * MM), s=4, c=hardness, cmap=HARDNESS_COLORMAP, norm=norm, depthshade=False
    )
    draw_probes(ax3d, (0, 1, 2))
    for axis, (a, b) in zip("xyz", limits, strict=True):
        getattr(ax3d, f"set_{axis}lim")(a, b)
        getattr(ax3d, f"set_{axis}label")(f"{axis} (mm)")
    span = np.ptp(limits, axis=1)
    ax3d.set_box_aspect(np.maximum(span, 0.3 * span.max()))
    ax3d.zaxis.set_major_locator(MaxNLocator(3))
    ax3d.set_title("3D: predicted hardness")
    legend = [
        Line2D([], [], ls="", marker="o", ms=4, color=RAW_COLOUR, label="raw cloud"),
        Line2D([], [], ls="", marker="o", ms=4, color="tab:green", label="map (colour bar)"),
    ] + [
        Line2D([], [], ls="", marker=m, ms=8, mfc="white", mec="black", label=f"probe, layer {k}")
        for k, m in PROBE_MARKERS.items()
    ]
    ax3d.legend(handles=legend, loc="upper left", fontsize=8)

    xy, shown = projection(
        grid[0, 1], (0, 1), hardness, HARDNESS_COLORMAP, norm, "X-Y: predicted hardness"
    )
    projection(grid[1, 0], (0, 2), hardness, HARDNESS_COLORMAP, norm, "X-Z: predicted hardness")
    projection(grid[1, 1], (1, 2), hardness, HARDNESS_COLORMAP, norm, "Y-Z: predicted hardness")
    std_ax, std_shown = projection(
        grid[0, 2], (0, 1), std, std_cmap, std_norm, "X-Y: std of the prediction", filled=False
    )
    outside = len(probe_hardness) and (probe_hardness.min() < lo or probe_hardness.max() > hi)
    fig.colorbar(
        shown, ax=xy, label="hardness (N/mm)", extend="both" if outside else "neither", shrink=0.9
    )
    fig.colorbar(std_shown, ax=std_ax, label="std (N/mm)", shrink=0.9)

    order = fig.add_subplot(grid[1, 2])
    numbers = np.arange(1, len(probes) + 1)
    for phase, marker in PROBE_MARKERS.items():
        rows = phases == phase
        order.scatter(
            numbers[rows],
            probe_hardness[rows],
            s=50,
            marker=marker,
            c=probe_hardness[rows],
            cmap=HARDNESS_COLORMAP,
            norm=norm,
            edgecolors="black",
        )
    order.axhspan(lo, hi, color="0.9", zorder=0, label="map's range")
    order.set_xlabel("probe number (order made)")
    order.set_ylabel("measured hardness (N/mm)")
    order.set_title("Probes in order")
    order.xaxis.set_major_locator(MaxNLocator(integer=True))
    order.legend(handles=[*legend[2:], order.patches[0]], fontsize=8)
    fig.suptitle(title)
    return fig
