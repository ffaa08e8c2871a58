"""The colour scale of a session's hardness (N/mm): matplotlib's viridis.

The files (``hardness_map.ply``'s RGB, ``figure.png``'s colour bar) use it over the final map's
finite hardness range, so a colour means the same N/mm in both. The live Meshcat view cannot
wait for the final map: it fixes its scale once, at its first map (:func:`session_scale`), and
draws a legend for it (:func:`write_legend_png`).
"""

from __future__ import annotations

import numpy as np

#: The colormap's matplotlib name: perceptually uniform, readable in greyscale and by most
#: colour-blind readers; dark purple is the softest point of the session, yellow the hardest.
HARDNESS_COLORMAP = "viridis"


def hardness_range(hardness: np.ndarray) -> tuple[float, float]:
    """(lo, hi) in N/mm: the finite values' minimum and maximum, widened to at least 1e-6 N/mm
    so a uniform map still has a scale; (0, 1) when no value is finite."""
    values = np.asarray(hardness, dtype=np.float64).reshape(-1)
    values = values[np.isfinite(values)]
    if not len(values):
        return 0.0, 1.0
    lo, hi = float(values.min()), float(values.max())
    if hi - lo < 1e-6:
        lo, hi = lo - 5e-7, hi + 5e-7
    return lo, hi


def hardness_rgb8(hardness: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(n, 3) uint8 RGB of ``hardness`` on the colormap over [lo, hi]; values outside are clipped
    to the ends, non-finite ones drawn mid-grey (128, 128, 128)."""
    import matplotlib

    values = np.asarray(hardness, dtype=np.float64).reshape(-1)
    unit = np.clip((values - lo) / (hi - lo), 0.0, 1.0)
    rgba = matplotlib.colormaps[HARDNESS_COLORMAP](np.nan_to_num(unit, nan=0.0))
    rgb = np.round(rgba[:, :3] * 255.0).astype(np.uint8)
    rgb[~np.isfinite(values)] = 128
    return rgb


#: The legend image's colour bar: (left, bottom, width, height) in fractions of the image.
LEGEND_BAR_AXES = (0.12, 0.25, 0.22, 0.68)

#: Mantissas of a rounded scale end: 1, 1.5, 2, 3, 5 or 7 x 10^k.
NICE_STEPS = (1.0, 1.5, 2.0, 3.0, 5.0, 7.0, 10.0)


def session_scale(probed: np.ndarray, headroom: float = 2.0) -> tuple[float, float]:
    """The Meshcat view's one scale (N/mm), fixed from the probes made when its first map is
    drawn: 0 to ``headroom`` x the hardest finite probe, rounded up to 1, 1.5, 2, 3, 5 or 7 x
    10^k; (0, 1) with no finite probe. Harder points later saturate at the top colour."""
    values = np.asarray(probed, dtype=np.float64).reshape(-1)
    values = values[np.isfinite(values) & (values > 0)]
    if not len(values):
        return 0.0, 1.0
    top = headroom * float(values.max())
    decade = 10.0 ** np.floor(np.log10(top))
    mantissa = next(m for m in NICE_STEPS if m * decade >= top * (1 - 1e-9))
    return 0.0, float(f"{mantissa * decade:.6g}")


def write_legend_png(path, lo: float, hi: float, notes: tuple[str, ...] = ()) -> None:
    """A vertical colour bar of the scale [lo, hi] N/mm (the top labelled ">= hi", since harder
    points saturate), with ``notes`` below it (what the other colours mean); PNG, 300 x 720 px
    on white."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize
    from matplotlib.ticker import MaxNLocator

    fig = plt.figure(figsize=(2.5, 6.0), dpi=120, facecolor="white")
    bar = fig.add_axes(LEGEND_BAR_AXES)
    mappable = plt.cm.ScalarMappable(Normalize(lo, hi), matplotlib.colormaps[HARDNESS_COLORMAP])
    colorbar = fig.colorbar(mappable, cax=bar)
    inner = [t for t in MaxNLocator(4).tick_values(lo, hi) if lo <= t < hi - 0.1 * (hi - lo)]
    colorbar.set_ticks([*inner, hi])
    colorbar.set_ticklabels([f"{t:.3g}" for t in inner] + [f">= {hi:.3g}"])
    colorbar.ax.tick_params(labelsize=13)
    fig.text(0.5, 0.96, "hardness (N/mm)", ha="center", va="center", fontsize=14)
    for i, note in enumerate(notes):
        fig.text(0.06, 0.17 - 0.06 * i, note, ha="left", va="center", fontsize=11)
    fig.savefig(path, facecolor="white")
    plt.close(fig)
