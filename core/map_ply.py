"""``hardness_map.ply``: the hardness map as a point cloud that Open3D, CloudCompare and MeshLab
open with its data (docs/design.md §8)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hardprobe.colour_scale import hardness_range, hardness_rgb8


def write_hardness_map_ply(
    path: str | Path,
    points: np.ndarray,
    hardness: np.ndarray,
    hardness_std: np.ndarray,
    explored: np.ndarray,
    colour_range: tuple[float, float] | None = None,
) -> None:
    """``hardness_map.ply``: the refined cloud (W, m, double x y z) with its data under the names
    each common viewer reads (binary PLY, written by Open3D's tensor API):

    - ``hardness``, ``hardness_std`` (N/mm, float) and ``explored`` (uchar 0/1): the documented
      names, read by Open3D and :func:`read_hardness_map_ply`; a point without a finite
      hardness keeps NaN (never 0 N/mm), which CloudCompare shows as an invalid scalar;
    - ``scalar_hardness``, ``scalar_hardness_std``, ``scalar_explored`` (float): the same values,
      which CloudCompare loads as scalar fields (it reads ``scalar_*`` properties as such);
    - ``quality`` (float): the hardness again, MeshLab's per-vertex quality;
    - ``red``, ``green``, ``blue`` (uchar): the hardness on ``colour_scale.HARDNESS_COLORMAP``
      (viridis) over ``colour_range`` (N/mm), by default the finite hardness values' minimum and
      maximum, so every viewer shows the map in colour.
    """
    import open3d as o3d

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = len(points)
    hardness = np.asarray(hardness, dtype=np.float32)
    hardness_std = np.asarray(hardness_std, dtype=np.float32)
    explored = np.asarray(explored, dtype=np.uint8)
    for name, values in (
        ("hardness", hardness),
        ("hardness_std", hardness_std),
        ("explored", explored),
    ):
        if values.shape != (n,):
            raise ValueError(f"{name} has shape {values.shape}, expected ({n},)")
    lo, hi = hardness_range(hardness) if colour_range is None else colour_range
    if not hi > lo:
        raise ValueError(f"colour_range {colour_range} is empty: it needs lo < hi")
    columns = {
        "colors": hardness_rgb8(hardness, lo, hi),
        "hardness": hardness,
        "hardness_std": hardness_std,
        "explored": explored,
        "scalar_hardness": hardness,
        "scalar_hardness_std": hardness_std,
        "scalar_explored": explored.astype(np.float32),
        "quality": hardness,
    }
    cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(points))
    for name, values in columns.items():
        cloud.point[name] = o3d.core.Tensor(values.reshape(n, -1))
    if not o3d.t.io.write_point_cloud(str(path), cloud):
        raise OSError(f"Open3D could not write {path}")


def read_hardness_map_ply(path: str | Path) -> dict[str, np.ndarray]:
    """Reads ``hardness_map.ply`` back: ``points`` (n,3), ``hardness``, ``hardness_std``,
    ``explored`` (n,)."""
    import open3d as o3d

    cloud = o3d.t.io.read_point_cloud(str(path))
    attributes = cloud.point
    for name in ("hardness", "hardness_std", "explored"):
        if name not in attributes:
            raise ValueError(f"{path}: no '{name}' attribute")
    return {
        "points": attributes["positions"].numpy(),
        "hardness": attributes["hardness"].numpy().reshape(-1),
        "hardness_std": attributes["hardness_std"].numpy().reshape(-1),
        "explored": attributes["explored"].numpy().reshape(-1),
    }
