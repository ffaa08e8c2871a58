"""The cell's fixed parts in a plant: table, camera tripod, UR5e and stylus, and their poses.

:func:`add_cell` takes a :class:`CellLayout` (the arm's base pose and the camera's position and
aim, W, m and rad), not a scenario, so the IK, the cell view and the simulated station build the
same cell from the same three numbers (docs/design.md §2). Nothing here simulates.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant

from hardprobe.models.parsing import make_parser

#: ur_rtde joint order; q = [0, -pi/2, pi/2, -pi/2, -pi/2, 0] holds the tool pointing down.
UR5E_JOINTS: tuple[str, ...] = ("joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6")


@dc.dataclass(frozen=True)
class CellLayout:
    """Where the cell's parts stand in W: the UR5e's base pose [x, y, z, roll, pitch, yaw]
    (m, rad), and the camera's position and the point it looks at (m)."""

    base_pose: tuple[float, ...] = (-0.40, 0.0, 0.0, 0.0, 0.0, float(np.pi))
    camera_position: tuple[float, ...] = (0.50, 0.0, 0.45)
    camera_target: tuple[float, ...] = (0.0, 0.0, 0.02)


def pose_from_list(pose) -> RigidTransform:
    """[x, y, z, roll, pitch, yaw] -> RigidTransform."""
    if len(pose) != 6:
        raise ValueError(f"a pose is [x, y, z, roll, pitch, yaw], got {len(pose)} numbers")
    return RigidTransform(RollPitchYaw(pose[3:]), np.asarray(pose[:3], dtype=float))


def add_cell(plant: MultibodyPlant, layout: CellLayout):
    """Adds table, tripod, UR5e (welded at its base pose) and the stylus (welded to tool0).

    Returns the arm's model instance.
    """
    parser = make_parser(plant)
    parser.AddModels(url="package://hardprobe/table.sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table"))
    (arm,) = parser.AddModels(url="package://hardprobe/ur5e.urdf")
    plant.WeldFrames(
        plant.world_frame(),
        plant.GetFrameByName("base_link", arm),
        pose_from_list(layout.base_pose),
    )
    (stylus,) = parser.AddModels(url="package://hardprobe/stylus.sdf")
    plant.WeldFrames(plant.GetFrameByName("tool0", arm), plant.GetFrameByName("load_cell", stylus))
    (tripod,) = parser.AddModels(url="package://hardprobe/camera_tripod.sdf")
    p_WC = np.asarray(layout.camera_position, dtype=float)
    to_target = np.asarray(layout.camera_target, dtype=float) - p_WC
    yaw = float(np.arctan2(to_target[1], to_target[0]))
    plant.WeldFrames(
        plant.world_frame(),
        plant.GetFrameByName("head", tripod),
        RigidTransform(RollPitchYaw(0.0, 0.0, yaw), p_WC),
    )
    return arm
