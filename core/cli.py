"""The ``hardprobe`` command line.

Sub-commands:
  objects   list the object catalogue
  cell      build the simulated cell, capture one camera frame and print a summary
The Drake-heavy imports happen inside each command, so ``hardprobe --help`` and
``hardprobe objects`` start fast.
"""

from __future__ import annotations

import argparse
import sys
import time

from hardprobe.catalogue import CATALOGUE, DEFAULT_OBJECT


def _cmd_objects(args: argparse.Namespace) -> int:
    width = max(len(name) for name in CATALOGUE)
    for name, entry in CATALOGUE.items():
        marker = "*" if name == DEFAULT_OBJECT else " "
        print(f"{marker} {name:<{width}}  {entry.description}")
    print("(* = default; any SDF with compliant-hydroelastic collisions can be given by path)")
    return 0


def _cmd_cell(args: argparse.Namespace) -> int:
    import numpy as np

    from hardprobe.station import load_scenario, make_station

    scenario = load_scenario(args.scenario)
    scenario.object.name = args.object
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import Meshcat, MeshcatParams

        meshcat = Meshcat(MeshcatParams(host="localhost"))
        print(f"Meshcat: {meshcat.web_url()}")
    t0 = time.perf_counter()
    station = make_station(scenario, meshcat)
    context = station.CreateDefaultContext()
    station.GetInputPort("ur5e.position").FixValue(context, scenario.arm.initial_q)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    cloud = station.GetOutputPort("camera.point_cloud").Eval(context).xyzs().T
    t_render = time.perf_counter() - t0
    finite = cloud[np.all(np.isfinite(cloud), axis=1)]
    above = finite[(np.abs(finite[:, 0]) < 0.15) & (np.abs(finite[:, 1]) < 0.15)]
    above = above[above[:, 2] > 0.003]
    plant = station.GetSubsystemByName("plant")
    plant_context = plant.GetMyContextFromRoot(context)
    p_WB = plant.GetFrameByName("ball_center").CalcPoseInWorld(plant_context).translation()
    force = station.GetOutputPort("stylus.force").Eval(context)[0]
    print(f"hardprobe simulated cell: object {args.object!r}")
    print(f"  built in {t_build:.2f} s; one depth frame rendered in {t_render:.2f} s")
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
    if args.save_cloud:
        import open3d as o3d

        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(above))
        o3d.io.write_point_cloud(args.save_cloud, pcd)
        print(f"  wrote {args.save_cloud}")
    if meshcat is not None:
        from pydrake.systems.analysis import Simulator

        Simulator(station, context).AdvanceTo(0.01)
        input("Meshcat shows the cell; press Enter to exit. ")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hardprobe",
        description="Explore an object's hardness and geometry by active touch (UR5e + stylus).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    objects = sub.add_parser("objects", help="list the object catalogue, one line each")
    objects.set_defaults(run=_cmd_objects)
    cell = sub.add_parser(
        "cell", help="build the simulated cell, render the camera once and print a summary"
    )
    cell.add_argument("--object", default=DEFAULT_OBJECT, help="catalogue name or SDF path")
    cell.add_argument("--scenario", default=None, help="scenario YAML (default: the shipped one)")
    cell.add_argument("--meshcat", action="store_true", help="show the cell in Meshcat (localhost)")
    cell.add_argument("--save-cloud", metavar="PATH.ply", help="write the cloud above the table")
    cell.set_defaults(run=_cmd_cell)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (ValueError, FileNotFoundError) as error:
        print(f"hardprobe: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hardprobe: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
