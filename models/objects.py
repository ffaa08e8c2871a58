"""Adding a probed object to the plant, and refusing models that cannot be probed.

An object is an SDF whose collision geometries carry ``drake:compliant_hydroelastic``
properties (docs/design.md §9). It is welded to the world at its scenario pose. A model is refused,
with a message naming the file, when it cannot be parsed, has no compliant-hydroelastic
collision geometry, is more than one body, or does not fit
in the probing area on the table.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.schema import Transform
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Mesh, SceneGraph, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant

from hardprobe.catalogue import resolve_object
from hardprobe.models.parsing import make_parser

#: The probing area on the table (W, m): a 30 cm square around the table centre, 20 cm high,
#: where the arm reaches every probe direction (README, "The cell").
PROBING_AREA_MIN = np.array([-0.15, -0.15, -0.001])
PROBING_AREA_MAX = np.array([0.15, 0.15, 0.20])


@dataclass
class ObjectConfig:
    """The probed object: a catalogue name or an SDF path, and its pose on the table.

    ``pose`` is X_WO, the model frame in W (a Drake ``schema.Transform``: translation in m,
    ``rotation: !Rpy {deg: [roll, pitch, yaw]}``); the catalogue's model
    frames sit at the centre of the object's footprint, so the default rests it at the table
    centre (docs/design.md §9).
    """

    name: str = "raw_steak"
    pose: Transform = field(default_factory=Transform)


class ObjectModelError(ValueError):
    """A model that cannot be probed; the message names the file and the problem."""


@dataclass(frozen=True)
class CompliantRegion:
    """One compliant geometry of the object: its name, modulus (Pa) and world AABB (m)."""

    name: str
    modulus: float
    aabb_min: np.ndarray
    aabb_max: np.ndarray


@dataclass(frozen=True)
class AddedObject:
    """What :func:`add_object` put in the plant."""

    name: str
    path: Path
    model_instance: object
    X_WO: RigidTransform
    regions: tuple[CompliantRegion, ...]

    @property
    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame bounding box of all compliant geometries (m)."""
        return (
            np.min([r.aabb_min for r in self.regions], axis=0),
            np.max([r.aabb_max for r in self.regions], axis=0),
        )


def shape_half_extents(shape) -> np.ndarray:
    """Half extents of a shape's bounding box in its own frame (m)."""
    if isinstance(shape, Box):
        return 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
    if isinstance(shape, Sphere):
        return np.full(3, shape.radius())
    if isinstance(shape, Cylinder):
        return np.array([shape.radius(), shape.radius(), 0.5 * shape.length()])
    if isinstance(shape, Capsule):
        return np.array([shape.radius(), shape.radius(), 0.5 * shape.length() + shape.radius()])
    if isinstance(shape, Ellipsoid):
        return np.array([shape.a(), shape.b(), shape.c()])
    if isinstance(shape, Mesh | Convex):
        vertices = np.asarray(shape.GetConvexHull().vertices())
        return np.max(np.abs(vertices), axis=0)
    raise ObjectModelError(f"unsupported collision shape {type(shape).__name__}")


def world_aabb(shape, X_WG: RigidTransform) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounding box in W of a shape posed at X_WG."""
    half = shape_half_extents(shape)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    if isinstance(shape, Mesh | Convex):
        corners = np.asarray(shape.GetConvexHull().vertices())
    p_WC = X_WG.multiply(corners.T).T
    return p_WC.min(axis=0), p_WC.max(axis=0)


def add_object(plant: MultibodyPlant, scene_graph: SceneGraph, config: ObjectConfig) -> AddedObject:
    """Parses the object, welds its body to the world at ``config.pose`` and validates it.

    Call before ``plant.Finalize()``. An object is one rigid body carrying one collision
    geometry per region (as the catalogue's); several bodies are refused.
    """
    name, path = resolve_object(config.name)
    try:
        models = make_parser(plant).AddModels(str(path))
    except Exception as error:  # Drake reports every parse problem as a RuntimeError
        raise ObjectModelError(f"{path}: cannot be read as a model: {error}") from None
    if len(models) != 1:
        raise ObjectModelError(f"{path}: expected one model, found {len(models)}")
    (instance,) = models
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(instance)]
    if len(bodies) != 1:
        raise ObjectModelError(
            f"{path}: a probed object must be one body (found {len(bodies)}); "
            "give each region its own collision geometry on one link"
        )
    X_WO = config.pose.GetDeterministicValue()
    plant.WeldFrames(plant.world_frame(), bodies[0].body_frame(), X_WO)
    inspector = scene_graph.model_inspector()
    regions = []
    for geometry_id in plant.GetCollisionGeometriesForBody(bodies[0]):
        props = inspector.GetProximityProperties(geometry_id)
        if props is None or not props.HasProperty("hydroelastic", "hydroelastic_modulus"):
            continue
        X_WG = X_WO.multiply(inspector.GetPoseInFrame(geometry_id))
        lo, hi = world_aabb(inspector.GetShape(geometry_id), X_WG)
        modulus = props.GetProperty("hydroelastic", "hydroelastic_modulus")
        regions.append(CompliantRegion(inspector.GetName(geometry_id), modulus, lo, hi))
    if not regions:
        raise ObjectModelError(
            f"{path}: has no compliant-hydroelastic collision geometry "
            "(add <drake:compliant_hydroelastic/> and <drake:hydroelastic_modulus> to a collision)"
        )
    added = AddedObject(name, path, instance, X_WO, tuple(regions))
    lo, hi = added.aabb
    if np.any(lo < PROBING_AREA_MIN) or np.any(hi > PROBING_AREA_MAX):
        raise ObjectModelError(
            f"{path}: does not fit in the probing area on the table: its bounding box "
            f"{np.round(lo, 3).tolist()} .. {np.round(hi, 3).tolist()} m is outside "
            f"{PROBING_AREA_MIN.tolist()} .. {PROBING_AREA_MAX.tolist()} m"
        )
    return added
