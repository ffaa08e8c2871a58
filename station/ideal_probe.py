"""Ground truth: the hardness an ideal, noiseless probe of the protocol measures at a point.

The probe protocol (docs/design.md §4) evaluated quasi-statically: a free stylus ball (R = 2.5 mm,
rigid hydroelastic, the simulated cell's mesh) is placed at poses along the probe line in a
*continuous* plant (time_step = 0, so contact results follow from the positions at once,
docs/design.md §5) that holds only the scenario's object. The force is the contact force on the
ball read from the plant's contact results -- not the weld reaction, the load-cell model, the
arm or the controller of the simulated cell -- so a bug in either path cannot hide in both.
Contact is the first depth where the force exceeds the threshold (bisected to ``tolerance``);
the samples are the forces at that depth plus each press step; the slope fit and the
penetration-at-contact estimate (``extra["penetration_mm"]``) are the probe controller's
(:func:`hardprobe.probing.hardness.curve_hardness`).
Used by tests and benchmarks.
"""

from __future__ import annotations

import copy

import numpy as np
from pydrake.geometry import AddRigidHydroelasticProperties, ProximityProperties
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from hardprobe.frames import BALL_RADIUS, direction_vector
from hardprobe.models.ball_mesh import ball_shape
from hardprobe.models.objects import add_object
from hardprobe.probing.hardness import curve_hardness
from hardprobe.probing.protocol import ProbeProtocol
from hardprobe.probing.records import ProbeResult, ProbeTarget
from hardprobe.station.scenario import Scenario

#: Depth step (m) of the search for the threshold crossing before bisection.
_SEARCH_STEP = 2.5e-4


class IdealProbe:
    """Quasi-static, noise-free probe of the scenario's object.

    Args:
        scenario: supplies the object (name/path and pose) and the ball's mesh resolution.
        protocol: threshold, press steps, force and travel limits, standoff.
        resolution_hint: ball mesh resolution (m); default the scenario's.
        tolerance: precision of the contact depth (m).
    """

    def __init__(
        self,
        scenario: Scenario,
        protocol: ProbeProtocol | None = None,
        resolution_hint: float | None = None,
        tolerance: float = 1e-6,
    ) -> None:
        hint = scenario.ball_resolution_hint if resolution_hint is None else resolution_hint
        if not (hint > 0 and tolerance > 0):
            raise ValueError("resolution_hint and tolerance must be positive")
        self.protocol = protocol if protocol is not None else ProbeProtocol()
        self.tolerance = float(tolerance)
        config = copy.copy(scenario.plant_config)
        config.time_step = 0.0
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlant(config, builder)
        self.object = add_object(plant, scene_graph, scenario.object)
        instance = plant.AddModelInstance("ideal_probe")
        self._ball = plant.AddRigidBody(
            "ball", instance, SpatialInertia.SolidSphereWithMass(0.01, BALL_RADIUS)
        )
        props = ProximityProperties()
        AddRigidHydroelasticProperties(hint, props)
        props.AddProperty("material", "coulomb_friction", CoulombFriction(0.3, 0.3))
        self._ball_geometry = plant.RegisterCollisionGeometry(
            self._ball, RigidTransform(), ball_shape(BALL_RADIUS, hint), "ball", props
        )
        plant.Finalize()
        self._plant = plant
        self._diagram = builder.Build()
        self._context = self._diagram.CreateDefaultContext()
        self._plant_context = plant.GetMyMutableContextFromRoot(self._context)

    def force(self, p_WB, direction) -> float:
        """Compressive force (N) on a ball centred at p_WB (m) moving along ``direction``:
        the contact force on the ball projected on -u."""
        u = _unit(direction)
        R_WB = RotationMatrix.MakeFromOneVector(u, 2)
        X_WB = RigidTransform(R_WB, np.asarray(p_WB, dtype=float).reshape(3))
        self._plant.SetFreeBodyPose(self._plant_context, self._ball, X_WB)
        results = self._plant.get_contact_results_output_port().Eval(self._plant_context)
        f_ball_W = np.zeros(3)
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            F = info.F_Ac_W().translational()
            if surface.id_M() == self._ball_geometry:
                f_ball_W += F
            elif surface.id_N() == self._ball_geometry:
                f_ball_W -= F
        ball = self._ball.index()
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            if info.bodyB_index() == ball:
                f_ball_W += info.contact_force()
            elif info.bodyA_index() == ball:
                f_ball_W -= info.contact_force()
        return float(-f_ball_W @ u)

    def probe(self, point, direction: str, index: int = 0) -> ProbeResult:
        """The protocol at expected surface point ``point`` (W, m) along ``direction``
        (``x+`` ...): status ``ok``, ``overload`` or ``no_contact``, its curve and hardness."""
        p = self.protocol
        target = ProbeTarget(index, 2, point, direction)
        u = direction_vector(direction)
        p_WS0 = target.point - 1e-3 * p.standoff_mm * u
        limit = 1e-3 * (p.standoff_mm + p.travel_limit_mm) - BALL_RADIUS
        s_contact = self._crossing(p_WS0, u, limit)
        if s_contact is None:
            return ProbeResult(target=target, status="no_contact")
        status = "ok"
        d_mm, f_n = [], []
        for k in range(p.n_samples):
            depth = s_contact + 1e-3 * p.press_step_mm * k
            force = self.force(p_WS0 + depth * u, u)
            if force > p.force_limit_n:
                status = "overload"
                break
            d_mm.append(p.press_step_mm * k)
            f_n.append(force)
        hardness, r2, fits = curve_hardness(d_mm, f_n, p.min_fit_samples)
        extra: dict = {"contact_depth_m": s_contact, **fits}
        return ProbeResult(
            target=target,
            status=status,
            contact_point=p_WS0 + (s_contact + BALL_RADIUS) * u,
            displacement_mm=np.array(d_mm),
            force_n=np.array(f_n),
            hardness_n_per_mm=hardness,
            fit_r2=r2,
            extra=extra,
        )

    def _crossing(self, p_WS0, u, limit: float) -> float | None:
        """Smallest ball travel s (m) from p_WS0 where the force exceeds the threshold."""
        threshold = self.protocol.contact_threshold_n
        below = 0.0
        if self.force(p_WS0, u) > threshold:
            return 0.0
        for s in np.arange(_SEARCH_STEP, limit + _SEARCH_STEP, _SEARCH_STEP):
            s = min(float(s), limit)
            if self.force(p_WS0 + s * u, u) > threshold:
                above = s
                break
            below = s
        else:
            return None
        while above - below > self.tolerance:
            middle = 0.5 * (above + below)
            if self.force(p_WS0 + middle * u, u) > threshold:
                above = middle
            else:
                below = middle
        return above


def _unit(direction) -> np.ndarray:
    if isinstance(direction, str):
        return direction_vector(direction)
    u = np.asarray(direction, dtype=float).reshape(3)
    if not np.isclose(np.linalg.norm(u), 1.0, atol=1e-6):
        raise ValueError(f"direction must be a probe direction name or a unit vector, got {u}")
    return u
