"""Depth-camera backends behind ``camera.point_cloud``: replay (PLY/PCD), RealSense, Percipio.

Every backend's :meth:`capture` returns a :class:`Capture`: the points in the camera frame C
(m, shape (N, 3), invalid pixels dropped) and the depth image (m, shape (H, W), NaN where
invalid), or a 0 x 0 depth image when the source has none (a replayed cloud). The station
moves the points to the world frame with the extrinsics X_WC from the configuration.
RealSense needs ``pyrealsense2`` (``pip install pyrealsense2``); Percipio needs the vendor's
``pcammls`` Python SDK (not on PyPI). Both are imported only when chosen.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from pydrake.math import RigidTransform

from hardprobe.hardware.config import CameraHardwareConfig


@dataclass(frozen=True)
class Capture:
    """Points p_CP in C (m, (N, 3)) and the depth image (m, (H, W); (0, 0) if none)."""

    points_C: np.ndarray
    depth_m: np.ndarray


class CameraBackend(Protocol):
    def capture(self) -> Capture: ...

    def close(self) -> None: ...


class ReplayBackend:
    """A recorded capture (PLY or PCD, read with Open3D); every capture returns it again."""

    def __init__(self, path: str | Path) -> None:
        import open3d as o3d

        path = Path(path)
        if path.suffix.lower() not in (".ply", ".pcd"):
            raise ValueError(f"camera replay file must be .ply or .pcd, got {path.name!r}")
        if path.is_dir():
            raise ValueError(f"camera replay file {path} is a directory, not a .ply or .pcd")
        if not path.is_file():
            raise FileNotFoundError(f"camera replay file {path} does not exist")
        points = np.asarray(o3d.io.read_point_cloud(str(path)).points, dtype=float)
        if points.shape[0] == 0:
            raise ValueError(f"camera replay file {path} holds no points (empty or not a cloud)")
        bad = int(np.count_nonzero(~np.all(np.isfinite(points), axis=1)))
        if bad:
            raise ValueError(f"camera replay file {path} holds {bad} points that are not finite")
        self._capture = Capture(points, np.zeros((0, 0), np.float32))

    def capture(self) -> Capture:
        return self._capture

    def close(self) -> None:
        pass


class RealSenseBackend:
    """An Intel RealSense depth stream via ``pyrealsense2``."""

    def __init__(self, config: CameraHardwareConfig) -> None:
        try:
            import pyrealsense2 as rs
        except ImportError:
            raise ImportError(
                "camera backend 'realsense' needs pyrealsense2: pip install pyrealsense2"
            ) from None
        self._rs = rs
        self._pipeline = rs.pipeline()
        rs_config = rs.config()
        if config.serial:
            rs_config.enable_device(config.serial)
        rs_config.enable_stream(rs.stream.depth, config.width, config.height, rs.format.z16, 30)
        profile = self._pipeline.start(rs_config)
        self._scale = profile.get_device().first_depth_sensor().get_depth_scale()
        self._range = config.depth_range

    def capture(self) -> Capture:
        depth = self._pipeline.wait_for_frames().get_depth_frame()
        depth_m = np.asanyarray(depth.get_data()).astype(np.float32) * self._scale
        vertices = self._rs.pointcloud().calculate(depth).get_vertices()
        points = np.asanyarray(vertices).view(np.float32).reshape(-1, 3).astype(float)
        return _clip(points, depth_m, self._range)

    def close(self) -> None:
        self._pipeline.stop()


class PercipioBackend:
    """A Percipio depth camera via the vendor's ``pcammls`` SDK (depth mapped to 3D, mm)."""

    def __init__(self, config: CameraHardwareConfig) -> None:
        try:
            import pcammls
        except ImportError:
            raise ImportError(
                "camera backend 'percipio' needs the Percipio pcammls Python SDK (not on PyPI):"
                " install it from the vendor's camport / pcammls release"
            ) from None
        self._pc = pcammls
        self._sdk = pcammls.PercipioSDK()
        devices = self._sdk.ListDevice()
        chosen = [d for d in devices if not config.serial or d.id == config.serial]
        if not chosen:
            raise ConnectionError(f"no Percipio camera found (serial {config.serial!r})")
        self._handle = self._sdk.Open(chosen[0].id)
        if not self._sdk.isValidHandle(self._handle):
            raise ConnectionError(f"cannot open the Percipio camera {chosen[0].id}")
        self._sdk.DeviceStreamEnable(self._handle, pcammls.PERCIPIO_STREAM_DEPTH)
        self._sdk.DeviceStreamOn(self._handle)
        self._scale = self._sdk.DeviceReadCalibDepthScaleUnit(self._handle)
        self._calib = self._sdk.DeviceReadCalibData(self._handle, pcammls.PERCIPIO_STREAM_DEPTH)
        self._range = config.depth_range

    def capture(self) -> Capture:
        for frame in self._sdk.DeviceStreamRead(self._handle, 2000):
            if frame.streamID == self._pc.PERCIPIO_STREAM_DEPTH:
                cloud = self._pc.pointcloud_data_list()
                self._sdk.DeviceStreamMapDepthImageToPoint3D(frame, self._calib, self._scale, cloud)
                xyz_mm = cloud.as_nparray()
                depth_m = (xyz_mm[..., 2] / 1000.0).astype(np.float32)
                return _clip(xyz_mm.reshape(-1, 3) / 1000.0, depth_m, self._range)
        raise TimeoutError("the Percipio camera sent no depth frame within 2 s")

    def close(self) -> None:
        self._sdk.DeviceStreamOff(self._handle)
        self._sdk.Close(self._handle)


def _clip(points: np.ndarray, depth_m: np.ndarray, depth_range: list[float]) -> Capture:
    """Drops points outside the depth range (z, m) and marks those pixels NaN."""
    lo, hi = depth_range
    keep = np.isfinite(points).all(axis=1) & (points[:, 2] >= lo) & (points[:, 2] <= hi)
    depth = depth_m.copy()
    depth[(depth < lo) | (depth > hi)] = np.nan
    return Capture(points[keep], depth)


def open_camera(config: CameraHardwareConfig) -> CameraBackend:
    """The backend ``config.backend`` names."""
    config.validate()
    if config.backend == "replay":
        if not config.file:
            raise ValueError("camera backend 'replay' needs camera.file (a .ply or .pcd)")
        return ReplayBackend(config.file)
    if config.backend == "realsense":
        return RealSenseBackend(config)
    return PercipioBackend(config)


def X_WC_of(config: CameraHardwareConfig) -> RigidTransform:
    """The camera pose in W from ``X_WC`` (a ``schema.Transform``, required)."""
    config.validate(complete=True)
    return config.X_WC.GetDeterministicValue()
