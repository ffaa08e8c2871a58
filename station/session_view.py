"""What a session draws in Meshcat beside the cell: the raw cloud, the probes, the map, a legend.

Each part has its own path, so Meshcat's scene tree toggles it: ``/hardprobe/raw_cloud`` (T0,
grey; hidden when the first map appears, not deleted), ``/hardprobe/map`` (the latest map),
``/hardprobe/legend``, ``/hardprobe/probes/NNNN`` (one white sphere per probed point, one size)
and ``/hardprobe/targets/NNNN`` (the current target).

- **Framing.** When T0 arrives the view camera is set (``Meshcat.SetCameraPose``) to look at the
  object's centre from the camera's side (+x, -y, above), close enough that the object and the
  legend beside it fill the view.
- **One colour scale.** The map is coloured on viridis over one scale for the whole session,
  fixed at the first map (:func:`hardprobe.colour_scale.session_scale`: 0 to twice the hardest
  probe so far, rounded up; harder points saturate). The legend (N/mm) is an image on a quad
  beside the object, facing the initial view.
- **Recording.** Meshcat recordings do not capture ``SetObject`` (docs/design.md §5): everything
  is added once and animated by its ``visible`` property, keyed at the simulated time. The map is
  one object replaced at each probe, so a recording holds the last map only (shown from the time
  of the first): its size does not grow with the number of map snapshots.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from pydrake.geometry import Cylinder, Mesh, Meshcat, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.perception import BaseField, Fields, PointCloud

from hardprobe.colour_scale import (
    LEGEND_BAR_AXES,
    hardness_rgb8,
    session_scale,
    write_legend_png,
)
from hardprobe.frames import direction_vector

ROOT = "/hardprobe"
#: Direction from the object to the view camera (W): the depth camera's side, from above.
VIEW_DIRECTION = np.array([1.0, -0.6, 0.8]) / np.linalg.norm([1.0, -0.6, 0.8])
#: Meshcat's default camera: 75 deg vertical field of view.
VIEW_FOV_Y = np.deg2rad(75.0)
#: The legend quad: height and width in units of the object's radius, and its image's aspect.
LEGEND_HEIGHT = 1.15
LEGEND_ASPECT = 300 / 720
#: Height of the legend's lower edge above the table top (m).
TABLE_CLEARANCE = 0.005
RAW_RGBA = Rgba(0.6, 0.6, 0.6, 1.0)
PROBE_RGBA = Rgba(1.0, 1.0, 1.0, 1.0)
PROBE_RADIUS = 0.0015
LEGEND_NOTES = ("grey points: raw cloud", "white spheres: probes")


def _cloud(points: np.ndarray, rgb: np.ndarray | None = None) -> PointCloud:
    fields = BaseField.kXYZs | (BaseField.kRGBs if rgb is not None else BaseField.kNone)
    cloud = PointCloud(len(points), Fields(fields))
    cloud.mutable_xyzs()[:] = np.asarray(points, dtype=np.float32).T
    if rgb is not None:
        cloud.mutable_rgbs()[:] = rgb
    return cloud


def _quad_obj(width: float, height: float) -> str:
    """An OBJ quad in its x-y plane (normal +z), centred, textured by ``legend.png``."""
    w, h = width / 2, height / 2
    return (
        "mtllib legend.mtl\n"
        f"v {-w} {-h} 0\nv {w} {-h} 0\nv {w} {h} 0\nv {-w} {h} 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n"
        "usemtl legend\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n"
    )


class SessionView:
    """Draws a session in ``meshcat``; ``recording`` keys visibility changes at sim times."""

    def __init__(self, meshcat: Meshcat, recording: bool = False) -> None:
        self._meshcat = meshcat
        self._recording = recording
        self._scale: tuple[float, float] | None = None
        self._legend_pose: RigidTransform | None = None
        self._legend_height = 0.0

    @property
    def scale(self) -> tuple[float, float] | None:
        """The session's colour scale (N/mm), None until the first map."""
        return self._scale

    def _visible(self, path: str, visible: bool, time: float) -> None:
        self._meshcat.SetProperty(path, "visible", visible, time if self._recording else None)

    def _appear(self, path: str, time: float) -> None:
        self._visible(path, False, 0.0)
        self._visible(path, True, time)

    def show_raw_cloud(self, points: np.ndarray) -> None:
        """T0 (W, m) in grey, and the view framed on it."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        self._meshcat.SetObject(f"{ROOT}/raw_cloud", _cloud(points), 0.0015, RAW_RGBA)
        self.frame(points)

    def frame(self, points: np.ndarray) -> None:
        """Points the view camera at the object of ``points`` (W, m) from
        :data:`VIEW_DIRECTION`; the legend's place is to its right."""
        lo, hi = points.min(axis=0), points.max(axis=0)
        centre = (lo + hi) / 2
        radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.02)
        forward = -VIEW_DIRECTION
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        self._legend_height = LEGEND_HEIGHT * radius
        legend_centre = (
            centre
            + right * (1.2 * radius + 0.5 * LEGEND_ASPECT * self._legend_height)
            + forward * 0.3 * radius
        )
        # A little behind the object, its lower edge above the table top (z = 0).
        lift = max(0.0, TABLE_CLEARANCE - (legend_centre[2] - 0.5 * self._legend_height * up[2]))
        legend_centre[2] += lift
        R = RotationMatrix(np.column_stack([right, up, VIEW_DIRECTION]))
        self._legend_pose = RigidTransform(R, legend_centre)
        target = centre + 0.4 * radius * right
        distance = 0.6 * radius / np.tan(VIEW_FOV_Y / 2) + 0.9 * radius
        self._meshcat.SetCameraPose(target + distance * VIEW_DIRECTION, target)

    def show_target(self, index: int, point: np.ndarray, direction: str, time: float) -> None:
        """An arrow-like marker: a thin cylinder along the approach, ending at the target."""
        path = f"{ROOT}/targets/{index:04d}"
        d = direction_vector(direction)
        self._meshcat.SetObject(path, Cylinder(0.0008, 0.02), Rgba(0.1, 0.8, 0.2, 1))
        R = RotationMatrix.MakeFromOneVector(d, 2)
        self._meshcat.SetTransform(path, RigidTransform(R, np.asarray(point) - 0.01 * d))
        if index > 0:
            self._visible(f"{ROOT}/targets/{index - 1:04d}", False, time)
        self._appear(path, time)

    def show_probe(self, index: int, point: np.ndarray, time: float) -> None:
        """A probed point: a white sphere (its hardness is the map's colour there)."""
        path = f"{ROOT}/probes/{index:04d}"
        self._meshcat.SetObject(path, Sphere(PROBE_RADIUS), PROBE_RGBA)
        self._meshcat.SetTransform(path, RigidTransform(np.asarray(point, dtype=float)))
        self._appear(path, time)

    def show_map(
        self, points: np.ndarray, hardness: np.ndarray, probed: np.ndarray, time: float
    ) -> None:
        """The predicted hardness (N/mm) on the refined cloud (W, m), replacing the previous
        map; the first call fixes the scale from ``probed`` (the hardness of the probes so far)
        and shows the legend."""
        first = self._scale is None
        if first:
            self._scale = session_scale(probed)
        rgb = hardness_rgb8(hardness, *self._scale).T
        self._meshcat.SetObject(f"{ROOT}/map", _cloud(points, rgb), point_size=0.002)
        if first:
            self._appear(f"{ROOT}/map", time)
            self._visible(f"{ROOT}/raw_cloud", False, time)
            self._show_legend(time)

    def _show_legend(self, time: float) -> None:
        if self._legend_pose is None:
            return
        height = self._legend_height
        path = f"{ROOT}/legend"
        with tempfile.TemporaryDirectory() as folder:
            folder = Path(folder)
            write_legend_png(folder / "legend.png", *self._scale, notes=LEGEND_NOTES)
            (folder / "legend.mtl").write_text(
                "newmtl legend\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nmap_Kd legend.png\n"
            )
            (folder / "legend.obj").write_text(_quad_obj(LEGEND_ASPECT * height, height))
            self._meshcat.SetObject(path, Mesh(str(folder / "legend.obj")), Rgba(1, 1, 1, 1))
        self._meshcat.SetTransform(path, self._legend_pose)
        self._show_bar(path, LEGEND_ASPECT * height, height)
        self._appear(path, time)

    def _show_bar(self, path: str, width: float, height: float) -> None:
        """The legend's colour bar again as points of the map's own colours, just in front of
        the image's bar: Meshcat shades point colours unlike a texture, so the bar a colour is
        read against is drawn the way the map is."""
        (x0, y0, w, h), (lo, hi) = LEGEND_BAR_AXES, self._scale
        rows = 120
        spacing = h * height / (rows - 1)
        columns = max(2, round(w * width / spacing) + 1)
        u, v = np.meshgrid(np.linspace(x0, x0 + w, columns), np.linspace(y0, y0 + h, rows))
        local = np.column_stack(
            [(u.ravel() - 0.5) * width, (v.ravel() - 0.5) * height, np.full(u.size, 5e-4)]
        )
        values = lo + (v.ravel() - y0) / h * (hi - lo)
        rgb = hardness_rgb8(values, lo, hi).T
        self._meshcat.SetObject(f"{path}/bar", _cloud(local, rgb), point_size=1.5 * spacing)
