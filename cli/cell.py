"""``hardprobe cell``: build the simulated cell, capture T0 once, print what it sees."""

from __future__ import annotations

import argparse
import contextlib
import sys

import numpy as np

from hardprobe.perception import SegmentationConfig
from hardprobe.station.capture import capture_cell
from hardprobe.station.scenario import load_scenario


def cell_command(args: argparse.Namespace, meshcat) -> int:
    """Captures the cell of ``--scenario`` with ``--object`` and prints a summary."""
    scenario = load_scenario(args.scenario, scenario_text=args.scenario_text)
    scenario.object.name = args.object
    config = SegmentationConfig(camera_position=scenario.camera_position())
    capture = capture_cell(scenario, config, meshcat=meshcat)
    station, context = capture.station, capture.station_context()
    cloud = station.GetOutputPort("camera.point_cloud").Eval(context).xyzs().T
    finite = cloud[np.all(np.isfinite(cloud), axis=1)]
    above = finite[(np.abs(finite[:, 0]) < 0.15) & (np.abs(finite[:, 1]) < 0.15)]
    above = above[above[:, 2] > 0.003]
    plant = station.GetSubsystemByName("plant")
    p_WB = (
        plant.GetFrameByName("ball_center")
        .CalcPoseInWorld(plant.GetMyContextFromRoot(capture.context))
        .translation()
    )
    force = station.GetOutputPort("stylus.force").Eval(context)[0]
    t_zero = capture.cloud
    print(f"hardprobe simulated cell: object {args.object!r}")
    print(
        f"  built in {capture.build_s:.2f} s; one depth frame rendered and segmented in "
        f"{capture.capture_s:.2f} s"
    )
    print(f"  camera: {len(finite)} valid points, {len(above)} above the table in the probing area")
    if len(above):
        lo, hi = above.min(axis=0), above.max(axis=0)
        print(
            f"  object seen: x {lo[0]:+.3f}..{hi[0]:+.3f}  y {lo[1]:+.3f}..{hi[1]:+.3f}  "
            f"top z {hi[2]:.4f} m"
        )
    print(
        f"  stylus ball centre at {np.round(p_WB, 4).tolist()} m; "
        f"cell reads {force:+.3f} N (untared)"
    )
    print(
        "  station ports: "
        + ", ".join(
            station.get_output_port(i).get_name() for i in range(station.num_output_ports())
        )
    )
    print(f"  segmented object cloud T0: {len(t_zero.points)} points")
    if meshcat is not None:
        from hardprobe.station.session_view import SessionView

        SessionView(meshcat).show_raw_cloud(t_zero.points)
    if args.save_cloud:
        import open3d as o3d

        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(t_zero.points))
        pcd.normals = o3d.utility.Vector3dVector(t_zero.normals)
        if not o3d.io.write_point_cloud(args.save_cloud, pcd):
            raise ValueError(f"--save-cloud {args.save_cloud}: Open3D could not write the file")
        print(f"  wrote T0 with its normals to {args.save_cloud}")
    if meshcat is not None and sys.stdin.isatty():
        with contextlib.suppress(EOFError):  # Ctrl-D ends it as Enter does
            input("Meshcat shows the cell; press Enter to exit. ")
    return 0
