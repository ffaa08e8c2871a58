"""Every catalogue object loads; models that cannot be probed are refused with a clear message."""

from __future__ import annotations

import pytest
from pydrake.common.schema import Transform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.framework import DiagramBuilder

from hardprobe.catalogue import CATALOGUE, resolve_object
from hardprobe.models.objects import ObjectConfig, ObjectModelError, add_object


def load(name: str, pose=None):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(), builder)
    added = add_object(plant, scene_graph, ObjectConfig(name=str(name), pose=pose or Transform()))
    plant.Finalize()
    return added


@pytest.mark.parametrize("name", sorted(CATALOGUE))
def test_catalogue_object_loads_with_two_regions(name):
    added = load(name)
    moduli = {region.modulus for region in added.regions}
    assert len(moduli) >= 2, f"{name} needs at least two regions of different hardness"
    lo, hi = added.aabb
    assert lo[2] == pytest.approx(0.0, abs=1e-6), "objects rest on the table"
    assert hi[2] > 0.01


def test_cooked_steak_is_harder_and_smaller_than_raw():
    raw, cooked = load("raw_steak"), load("cooked_steak")
    raw_lean = max(r.modulus for r in raw.regions)
    cooked_lean = max(r.modulus for r in cooked.regions)
    assert 2.0 <= cooked_lean / raw_lean <= 3.0
    raw_lo, raw_hi = raw.aabb
    cooked_lo, cooked_hi = cooked.aabb
    assert (cooked_hi - cooked_lo)[0] < (raw_hi - raw_lo)[0]
    assert cooked_hi[2] > raw_hi[2]


def test_pose_moves_the_object():
    added = load("raw_steak", Transform(translation=[0.05, -0.02, 0.0]))
    lo, hi = added.aabb
    assert (lo + hi)[0] / 2 == pytest.approx(0.05, abs=1e-6)


def test_unreadable_file_is_refused(tmp_path):
    path = tmp_path / "broken.sdf"
    path.write_text("<sdf version='1.9'><model name='x'><link name='a'>")
    with pytest.raises(ObjectModelError, match=r"broken\.sdf: cannot be read"):
        load(path)


def test_model_without_compliant_geometry_is_refused(tmp_path):
    path = tmp_path / "rigid.sdf"
    path.write_text(
        """<?xml version="1.0"?><sdf version="1.9"><model name="rigid"><link name="body">
        <collision name="c"><pose>0 0 0.01 0 0 0</pose><geometry><box><size>0.05 0.05 0.02</size>
        </box></geometry></collision></link></model></sdf>"""
    )
    with pytest.raises(ObjectModelError, match=r"rigid\.sdf: has no compliant-hydroelastic"):
        load(path)


def test_object_too_large_for_the_table_is_refused(write_block):
    path = write_block(size=(0.5, 0.1, 0.05), name="plank")
    with pytest.raises(ObjectModelError, match=r"plank\.sdf: does not fit in the probing area"):
        load(path)


def test_object_off_the_probing_area_is_refused(write_block):
    path = write_block(size=(0.05, 0.05, 0.05), name="offside")
    with pytest.raises(ObjectModelError, match="does not fit"):
        load(path, Transform(translation=[0.3, 0.0, 0.0]))


def test_unknown_name_and_missing_file_name_the_problem(tmp_path):
    with pytest.raises(ValueError, match="unknown object 'steak'"):
        resolve_object("steak")
    with pytest.raises(ValueError, match="does not exist"):
        resolve_object(str(tmp_path / "missing.sdf"))
