"""Inverse kinematics of the probe: the stylus axis along a probe direction, the ball centre
at a point, collision-free against the table and the object's bounding box.

:class:`ProbeIk` owns its own continuous plant (table, tripod, UR5e, stylus from
:func:`hardprobe.models.cell.add_cell`, no object) plus one box for the object's
cloud bounding box (W, m). The arm's links keep ``clearance`` from the table and the box;
the stylus (load cell, stem and ball) is exempt from the box because it must reach into it
to touch, and only ``ball_center`` (80 mm out and 70 mm off the flange axis on its offset
bracket, ``models/stylus.sdf``) ever enters it.

The ball is a sphere, so a probe fixes only the stylus axis; the roll about it is free. Two
ways to find a standoff pose, in this order (:meth:`ProbeIk.solve`):

* Drake ``InverseKinematics`` from the current configuration (position + angle-between-vectors
  constraints, a quadratic cost on the distance from the current configuration so the arm does
  not flip): the nearest pose when it is collision-free.
* Otherwise every exact solution of the UR5e's closed form
  (:mod:`hardprobe.systems.ur_kinematics`: up to 8 branches) at :data:`ROLLS` rolls of the
  offset bracket about the stylus axis, the collision-free ones nearest the current
  configuration first (:meth:`ProbeIk.solutions`). A local solver misses these: lateral
  targets 15-20 mm above the table are reachable only with the bracket pointing down (its end
  is 10 mm below the ball centre, so the ball needs 15 mm for the 5 mm clearance) within about
  +-20 deg, and from the fixed seeds SNOPT stopped where the wrist met the table with the axis
  4 deg off (measured on the default session's ``x-`` targets).

:meth:`ProbeIk.line` gives the joints along a probe line with the ball frame's rotation held,
from the same closed form and branch (exact: the ball centre is on the line to rounding).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.geometry import Box, CollisionFilterDeclaration, GeometrySet, ProximityProperties
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.solvers import Solve
from pydrake.systems.framework import DiagramBuilder

from hardprobe.models.cell import UR5E_JOINTS, CellLayout, add_cell
from hardprobe.systems import ur_kinematics

#: The default scenario's tool-down start (rad, ur_rtde order).
START_Q: tuple[float, ...] = (0.0, -1.9, 1.9, -1.571, -1.571, 0.0)
#: Rolls of the bracket about the stylus axis tried by :meth:`ProbeIk.solutions` (10 deg
#: apart; roll 0 points the bracket down, towards -z W, for lateral directions).
ROLLS = 36

#: Bodies of the UR5e whose collision with the table is never possible in use (the base on
#: the table top).
_BASE_BODIES = ("base_link", "link_1")
_STYLUS_BODIES = ("load_cell", "stylus")


def _validate_aabb(obstacle_aabb) -> tuple[np.ndarray, np.ndarray] | None:
    if obstacle_aabb is None:
        return None
    try:
        lo, hi = (np.asarray(v, dtype=float).reshape(3) for v in obstacle_aabb)
    except (TypeError, ValueError):
        raise ValueError(
            "obstacle_aabb must be (aabb_min, aabb_max), each 3 numbers (W, m)"
        ) from None
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
        raise ValueError(f"obstacle_aabb must be finite with max > min, got {lo} .. {hi}")
    return lo, hi


class ProbeIk:
    """IK for the ball centre frame ``ball_center`` (its +z is the stylus axis = motion).

    Args:
        cell: the cell's layout (arm base pose, camera tripod; no object).
        obstacle_aabb: (min, max) of the object's cloud bounding box in W (m), or None.
        clearance: minimum distance of arm links to the table and the box (m).
        position_tolerance: half-width of the IK position box (m).
        angle_tolerance: allowed angle between stylus axis and direction (rad).
    """

    def __init__(
        self,
        cell: CellLayout,
        obstacle_aabb=None,
        clearance: float = 0.005,
        position_tolerance: float = 1e-5,
        angle_tolerance: float = 1e-4,
    ) -> None:
        if clearance < 0:
            raise ValueError(f"clearance must be >= 0, got {clearance}")
        self.obstacle_aabb = _validate_aabb(obstacle_aabb)
        self.clearance = float(clearance)
        self.position_tolerance = float(position_tolerance)
        self.angle_tolerance = float(angle_tolerance)
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        self._arm = add_cell(plant, cell)
        obstacle_id = None
        if self.obstacle_aabb is not None:
            lo, hi = self.obstacle_aabb
            props = ProximityProperties()
            obstacle_id = plant.RegisterCollisionGeometry(
                plant.world_body(),
                RigidTransform(0.5 * (lo + hi)),
                Box(*(hi - lo)),
                "object_aabb",
                props,
            )
        plant.Finalize()
        self._filter_collisions(plant, scene_graph, obstacle_id)
        self._diagram = builder.Build()
        self._plant = plant
        self._context = self._diagram.CreateDefaultContext()
        self._plant_context = plant.GetMyMutableContextFromRoot(self._context)
        self._sg_context = scene_graph.GetMyContextFromRoot(self._context)
        self._scene_graph = scene_graph
        self._ball = plant.GetFrameByName("ball_center")
        self._world = plant.world_frame()
        base = plant.GetFrameByName("base_link", self._arm)
        tool0 = plant.GetFrameByName("tool0", self._arm)
        #: X_W_base and X_tool0_B (4x4), the fixed ends of the closed-form chain.
        self._T_W_base = base.CalcPoseInWorld(self._plant_context).GetAsMatrix4()
        self._T_base_W = np.linalg.inv(self._T_W_base)
        self._T_tool0_B = self._ball.CalcPose(self._plant_context, tool0).GetAsMatrix4()
        self._T_B_tool0 = np.linalg.inv(self._T_tool0_B)
        self.q_lower = plant.GetPositionLowerLimits()
        self.q_upper = plant.GetPositionUpperLimits()
        self.v_max = plant.GetVelocityUpperLimits()
        joints = [plant.GetJointByName(n, self._arm).position_start() for n in UR5E_JOINTS]
        if joints != list(range(6)):
            raise RuntimeError(f"unexpected UR5e joint order in the IK plant: {joints}")

    @staticmethod
    def _filter_collisions(plant, scene_graph, obstacle_id) -> None:
        def geometries(names):
            ids = []
            for name in names:
                ids += plant.GetCollisionGeometriesForBody(plant.GetBodyByName(name))
            return GeometrySet(ids)

        table = geometries(["table"])
        declaration = CollisionFilterDeclaration().ExcludeBetween(table, geometries(_BASE_BODIES))
        if obstacle_id is not None:
            declaration.ExcludeBetween(GeometrySet([obstacle_id]), geometries(_STYLUS_BODIES))
            declaration.ExcludeBetween(GeometrySet([obstacle_id]), table)
        scene_graph.collision_filter_manager().Apply(declaration)

    def ball_pose(self, q) -> RigidTransform:
        """X_WB of the ball-centre frame at joint positions q (rad)."""
        self._plant.SetPositions(self._plant_context, self._check_q(q))
        return self._ball.CalcPoseInWorld(self._plant_context)

    def ball_center(self, q) -> np.ndarray:
        """p_WB, the ball centre (m) at q."""
        return self.ball_pose(q).translation()

    def min_distance(self, q, influence: float = 0.05) -> float:
        """Smallest signed distance (m) between unfiltered geometry pairs at q, capped at
        ``influence``."""
        self._plant.SetPositions(self._plant_context, self._check_q(q))
        query = self._scene_graph.get_query_output_port().Eval(self._sg_context)
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(influence)
        return min((p.distance for p in pairs), default=influence)

    def collision_free(self, q) -> bool:
        """True when every arm link keeps ``clearance`` from table, box and itself at q."""
        return self.min_distance(q) >= self.clearance - 1e-6

    def within_limits(self, q) -> bool:
        q = self._check_q(q)
        return bool(np.all(q >= self.q_lower) and np.all(q <= self.q_upper))

    def solve(self, p_WB, direction, q_current) -> np.ndarray | None:
        """Joint positions putting the ball centre at p_WB (W, m) with the stylus axis along the
        unit vector ``direction`` (W), collision-free and within limits, near q_current (rad):
        Drake's IK from q_current when its answer is collision-free, else the nearest of
        :meth:`solutions`; None when there is none (unreachable)."""
        p_WB, u, q_current = self._check_target(p_WB, direction, q_current)
        q = self._solve_from(p_WB, u, q_current)
        if q is not None and self.collision_free(q):
            return q
        found = self.solutions(p_WB, u, q_current, first=True)
        return found[0] if found else None

    def solutions(self, p_WB, direction, q_current, first: bool = False) -> list[np.ndarray]:
        """Every closed-form solution (rad) of the ball at p_WB (W, m) with its axis along
        ``direction`` over :data:`ROLLS` rolls about it, within limits (each joint shifted by
        whole turns towards q_current) and collision-free, the smallest largest-joint move from
        q_current (which sets the travel's time) first; only that one with ``first``."""
        p_WB, u, q_current = self._check_target(p_WB, direction, q_current)
        candidates = []
        for roll in range(ROLLS):
            X_WB = RigidTransform(self._rotation(u, 2 * np.pi * roll / ROLLS), p_WB)
            for q in self.branches(X_WB):
                q = self._unwrap(q, q_current)
                if self.within_limits(q):
                    candidates.append(q)
        candidates.sort(
            key=lambda q: (np.max(np.abs(q - q_current)), np.linalg.norm(q - q_current))
        )
        found = []
        for q in candidates:
            if self.collision_free(q):
                found.append(q)
                if first:
                    break
        return found

    def branches(self, X_WB: RigidTransform) -> list[np.ndarray]:
        """The closed-form joint solutions (rad, each in (-pi, pi]) of the ball pose X_WB."""
        T = self._T_base_W @ X_WB.GetAsMatrix4() @ self._T_B_tool0
        return ur_kinematics.inverse(T)

    def line(self, q_goal, p_WS0, direction, s_values) -> np.ndarray:
        """Joint positions (k, 6, rad) with the ball centre at p_WS0 + s u (W, m) for the first k
        of ``s_values`` (m, increasing from 0), the ball frame's rotation held at q_goal's and
        each row the closed-form solution nearest the previous one (the same branch); it stops
        before a point that is out of reach or where that branch jumps (> 0.2 rad a joint)."""
        q_prev = self._check_q(q_goal)
        u = np.asarray(direction, dtype=float).reshape(3)
        R_WB = self.ball_pose(q_prev).rotation()
        rows = []
        for s in s_values:
            found = self.branches(RigidTransform(R_WB, np.asarray(p_WS0) + s * u))
            if not found:
                break
            q = min(
                (self._unwrap(q, q_prev) for q in found),
                key=lambda q: np.max(np.abs(q - q_prev)),
            )
            if np.max(np.abs(q - q_prev)) > 0.2 or not self.within_limits(q):
                break
            rows.append(q)
            q_prev = q
        return np.array(rows).reshape(-1, 6)

    def ball_pose_closed_form(self, q) -> np.ndarray:
        """X_WB (4x4) at q (6, rad) by the closed-form chain, (N, 4, 4) for q of shape (N, 6)
        (numpy only; matches :meth:`ball_pose`)."""
        return self._T_W_base @ ur_kinematics.forward(q) @ self._T_tool0_B

    @staticmethod
    def _rotation(u: np.ndarray, roll: float) -> RotationMatrix:
        """R_WB with +z along u and +x (the bracket, from the flange axis to the ball) at
        ``roll`` (rad) about u from straight down (from W's +x when u is vertical)."""
        down = np.array([0.0, 0.0, -1.0]) - u * (-u[2])
        if np.linalg.norm(down) < 1e-6:
            down = np.array([1.0, 0.0, 0.0]) - u * u[0]
        x0 = down / np.linalg.norm(down)
        y0 = np.cross(u, x0)
        x = np.cos(roll) * x0 + np.sin(roll) * y0
        return RotationMatrix(np.column_stack([x, np.cross(u, x), u]))

    def _check_target(self, p_WB, direction, q_current):
        p_WB = np.asarray(p_WB, dtype=float).reshape(3)
        u = np.asarray(direction, dtype=float).reshape(3)
        if not np.isclose(np.linalg.norm(u), 1.0, atol=1e-6):
            raise ValueError(f"direction must be a unit vector, got {u}")
        return p_WB, u, self._check_q(q_current)

    def _solve_from(self, p_WB, u, q_current) -> np.ndarray | None:
        ik = InverseKinematics(self._plant, self._plant_context)
        tol = np.full(3, self.position_tolerance)
        ik.AddPositionConstraint(self._ball, np.zeros(3), self._world, p_WB - tol, p_WB + tol)
        ik.AddAngleBetweenVectorsConstraint(
            self._world, u, self._ball, np.array([0.0, 0.0, 1.0]), 0.0, self.angle_tolerance
        )
        prog = ik.get_mutable_prog()
        q = ik.q()
        prog.AddQuadraticErrorCost(np.eye(6), q_current, q)
        prog.SetInitialGuess(q, q_current)
        result = Solve(prog)
        if not result.is_success():
            return None
        solution = self._unwrap(result.GetSolution(q), q_current)
        if not (self.within_limits(solution) and self._meets_pose(solution, p_WB, u)):
            return None
        return self._exact(solution, p_WB, u)

    def _exact(self, q, p_WB, u) -> np.ndarray | None:
        """The closed-form solution nearest q (the same branch) with the ball exactly at p_WB
        and its axis exactly along u, the roll of q kept (the solver meets both only to its
        tolerance, and the probe line starts from here)."""
        R = self.ball_pose(q).rotation()
        z = R.matrix()[:, 2]
        axis = np.cross(z, u)
        angle = float(np.arctan2(np.linalg.norm(axis), z @ u))
        if angle > 0.0:
            R = RotationMatrix(AngleAxis(angle, axis / np.linalg.norm(axis))) @ R
        found = [self._unwrap(b, q) for b in self.branches(RigidTransform(R, p_WB))]
        best = min(found, key=lambda b: np.max(np.abs(b - q)), default=None)
        if best is None or np.max(np.abs(best - q)) > 1e-2 or not self.within_limits(best):
            return None
        return best

    def _unwrap(self, q, q_reference) -> np.ndarray:
        """Shifts each joint by whole turns to the value nearest q_reference that stays within
        the limits (the same pose, a shorter move)."""
        turns = np.round((q_reference - q) / (2 * np.pi))
        shifted = q + 2 * np.pi * turns
        inside = (shifted >= self.q_lower) & (shifted <= self.q_upper)
        return np.where(inside, shifted, q)

    def _meets_pose(self, q, p_WB, u) -> bool:
        X = self.ball_pose(q)
        axis = X.rotation().matrix()[:, 2]
        angle = np.arccos(np.clip(axis @ u, -1.0, 1.0))
        position_ok = np.linalg.norm(X.translation() - p_WB) <= 2 * self.position_tolerance
        return bool(position_ok and angle <= 2 * self.angle_tolerance)

    def _check_q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be 6 finite joint positions (rad), got {q}")
        return q
