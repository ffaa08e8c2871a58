"""Which raw-cloud points sample the top surface z = f(x, y) that GP1 models.

The paper initialises GP1 with the whole raw cloud (T1 = T0), but z = f(x, y) is
single-valued only on the top surface: side-face points would pull the surface down
along the outline. A point is a top-surface sample when

1. its normal is within ``max_angle_deg`` of +z (normals estimated with Open3D from
   neighbours within ``normal_radius`` and flipped towards +z when none are given), and
2. no cloud point within ``radius`` of it in x-y lies more than ``tolerance`` higher
   (it is not covered, e.g. the lower surface under an overhang).
"""

from __future__ import annotations

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree


def estimate_up_normals(cloud: np.ndarray, radius: float = 0.01, max_nn: int = 30) -> np.ndarray:
    """Unit normals of an (n, 3) cloud (m) by local PCA (Open3D), oriented towards +z."""
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(cloud, dtype=float)))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=max_nn))
    pcd.orient_normals_to_align_with_direction(np.array([0.0, 0.0, 1.0]))
    return np.asarray(pcd.normals).copy()


def top_surface_mask(
    cloud: np.ndarray,
    normals: np.ndarray | None = None,
    *,
    max_angle_deg: float = 45.0,
    radius: float = 0.01,
    tolerance: float = 0.01,
    normal_radius: float = 0.01,
) -> np.ndarray:
    """(n,) bool: rows of ``cloud`` (n, 3) (m, world frame) that sample the top surface."""
    cloud = np.asarray(cloud, dtype=float)
    if cloud.ndim != 2 or cloud.shape[1] != 3:
        raise ValueError(f"cloud must be an (n, 3) array, got shape {cloud.shape}")
    if normals is None:
        normals = estimate_up_normals(cloud, radius=normal_radius)
    normals = np.asarray(normals, dtype=float)
    if normals.shape != cloud.shape:
        raise ValueError(f"normals must have the cloud's shape {cloud.shape}, got {normals.shape}")
    length = np.linalg.norm(normals, axis=1)
    facing_up = normals[:, 2] > np.cos(np.radians(max_angle_deg)) * np.maximum(length, 1e-12)
    tree = cKDTree(cloud[:, :2])
    pairs = tree.sparse_distance_matrix(tree, radius, output_type="ndarray")
    z = cloud[:, 2]
    z_above = z.copy()
    np.maximum.at(z_above, pairs["i"], z[pairs["j"]])
    return facing_up & (z >= z_above - tolerance)
