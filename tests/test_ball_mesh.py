"""The stylus ball's mesh scaled to the sphere (models/ball_mesh.py) against Drake's sphere mesh.

Forces are read from a continuous plant (the ideal probe's way, docs/design.md §5) of the ball
pressed d deep into a 6 x 6 x 4 cm block of 200 kPa along -z, whose hydroelastic force is
(E/H) times the volume of the ball's polyhedron below the block's top.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.common import MemoryFile
from pydrake.geometry import (
    AddRigidHydroelasticProperties,
    InMemoryMesh,
    Mesh,
    ProximityProperties,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from hardprobe.frames import BALL_RADIUS as R
from hardprobe.models.ball_mesh import (
    ball_polyhedron,
    ball_shape,
    obj_text,
    polyhedron_volume,
    refinement_level,
    unit_sphere_tessellation,
)
from hardprobe.models.objects import add_object
from hardprobe.station import load_scenario

BLOCK = (0.06, 0.06, 0.04)
E = 200e3
H = min(BLOCK) / 2


def cap_volume(d: float) -> float:
    return math.pi * d**2 * (R - d / 3)


@pytest.fixture(scope="module")
def block(tmp_path_factory):
    from conftest import block_sdf

    path = tmp_path_factory.mktemp("block") / "block.sdf"
    path.write_text(block_sdf(BLOCK, E, "block"))
    return load_scenario(data=f"object: {{name: '{path}'}}").object


def force_of(object_config, shape, hint: float):
    """force(d): the contact force (N, its magnitude along z) on ``shape`` centred R - d above
    the block's top."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=0.0, contact_model="hydroelastic_with_fallback"), builder
    )
    add_object(plant, scene_graph, object_config)
    ball = plant.AddRigidBody(
        "ball", plant.AddModelInstance("ball"), SpatialInertia.SolidSphereWithMass(0.01, R)
    )
    props = ProximityProperties()
    AddRigidHydroelasticProperties(hint, props)
    plant.RegisterCollisionGeometry(ball, RigidTransform(), shape, "ball", props)
    plant.Finalize()
    context = plant.GetMyMutableContextFromRoot(builder.Build().CreateDefaultContext())

    def force(d: float) -> float:
        plant.SetFreeBodyPose(context, ball, RigidTransform([0.0, 0.0, BLOCK[2] + R - d]))
        results = plant.get_contact_results_output_port().Eval(context)
        assert results.num_hydroelastic_contacts() == 1
        return abs(float(results.hydroelastic_contact_info(0).F_Ac_W().translational()[2]))

    return force


def mesh_shape(vertices, triangles) -> Mesh:
    return Mesh(InMemoryMesh(mesh_file=MemoryFile(obj_text(vertices, triangles), ".obj", "b")))


@pytest.mark.parametrize(
    ("hint", "level", "volume_error"), [(0.001, 2, 0.012), (0.0005, 3, 0.002), (0.00025, 4, 3e-4)]
)
def test_levels_volume_and_equator(hint, level, volume_error):
    """Drake's level for the hint; the scaled polyhedron's volume near the sphere's (all but
    the equator at the equal-volume scale), its equator polygon's area pi R^2."""
    assert refinement_level(R, hint) == level
    vertices, triangles = unit_sphere_tessellation(level)
    assert triangles.shape == (8 * 4**level, 3)
    assert np.allclose(np.linalg.norm(vertices, axis=1), 1.0)
    assert polyhedron_volume(vertices, triangles) < 4 / 3 * math.pi
    scaled, _ = ball_polyhedron(R, hint)
    volume = polyhedron_volume(scaled, triangles)
    assert volume == pytest.approx(4 / 3 * math.pi * R**3, rel=volume_error)
    equator = scaled[np.abs(scaled[:, 2]) < 1e-12]
    assert equator.shape[0] == 4 * 2**level
    x, y = equator[np.argsort(np.arctan2(equator[:, 1], equator[:, 0]))][:, :2].T
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert area == pytest.approx(math.pi * R**2, rel=1e-9)


@pytest.mark.parametrize("hint", [0.0005, 0.00025])
def test_unscaled_tessellation_is_drakes_sphere(block, hint):
    """The same polyhedron as Drake's sphere mesh: the same force at every depth."""
    drake = force_of(block, Sphere(R), hint)
    vertices, triangles = unit_sphere_tessellation(refinement_level(R, hint))
    ours = force_of(block, mesh_shape(R * vertices, triangles), hint)
    for d in (0.0005, 0.001, 0.002, 0.003):
        assert ours(d) == pytest.approx(drake(d), rel=1e-9)


def test_scaled_caps_match_the_sphere(block):
    """R/5: Drake's sphere reads the 1 mm cap 4.5 % low, the scaled mesh within 0.3 % from 1 mm
    to R."""
    hint = 0.0005
    drake = force_of(block, Sphere(R), hint)
    ours = force_of(block, ball_shape(R, hint), hint)
    assert drake(0.001) / (E / H * cap_volume(0.001)) < 0.96
    for d in (0.001, 0.002, 0.0025):
        assert ours(d) == pytest.approx(E / H * cap_volume(d), rel=0.003), d
