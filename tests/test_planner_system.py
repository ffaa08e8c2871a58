"""The GpPlanner LeafSystem against a fake probe in a Diagram, and its state replay."""

from dataclasses import replace

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantValueSource

from hardprobe.planning import TwoLayerGpPlanner
from hardprobe.planning.synthetic import SyntheticSteak, run_session
from hardprobe.systems.gp_planner import GpPlanner, PlannerState

STEAK = SyntheticSteak()
CLOUD = STEAK.sample(400, seed=41)
OPTIONS = dict(
    num1=4, num2=6, seed=2, max_kernel_points=200, direction_options={"facet_tolerance": 0.006}
)
PERIOD = 0.01


class FakeProbe(LeafSystem):
    """Answers each new target with the synthetic steak's ideal probe, one period later."""

    def __init__(self) -> None:
        super().__init__()
        self._target = self.DeclareAbstractInputPort("target", AbstractValue.Make(None))
        self._last = self.DeclareAbstractState(AbstractValue.Make(None))
        self.DeclarePeriodicUnrestrictedUpdateEvent(PERIOD, 0.0, self._update)
        self.DeclareAbstractOutputPort(
            "probe_result",
            lambda: AbstractValue.Make(None),
            lambda context, out: out.set_value(context.get_abstract_state(self._last).get_value()),
            {self.abstract_state_ticket(self._last)},
        )

    def _update(self, context, state) -> None:
        target = self._target.Eval(context)
        last = context.get_abstract_state(self._last).get_value()
        if target is None or (last is not None and last.index == target.index):
            return
        state.get_mutable_abstract_state(self._last).set_value(STEAK.answer(target))


def _diagram(cloud_value):
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(cloud_value)))
    planner = builder.AddSystem(GpPlanner(period=PERIOD, **OPTIONS))
    probe = builder.AddSystem(FakeProbe())
    builder.Connect(source.get_output_port(), planner.GetInputPort("object_cloud"))
    builder.Connect(planner.GetOutputPort("target"), probe.get_input_port())
    builder.Connect(probe.get_output_port(), planner.GetInputPort("probe_result"))
    return builder.Build(), planner


@pytest.fixture(scope="module")
def reference():
    planner = TwoLayerGpPlanner(CLOUD, **OPTIONS)
    return planner, run_session(planner, STEAK)


def _same_targets(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert (x.index, x.phase, x.direction, x.cloud_index) == (
            y.index,
            y.phase,
            y.direction,
            y.cloud_index,
        )
        np.testing.assert_allclose(x.point, y.point, rtol=0, atol=1e-12)


def test_simulated_session_equals_the_drake_free_planner(reference):
    planner_ref, targets_ref = reference
    diagram, planner = _diagram(CLOUD)
    simulator = Simulator(diagram)
    context = planner.GetMyContextFromRoot(simulator.get_context())
    assert planner.GetOutputPort("done").Eval(context)[0] == 0.0
    simulator.AdvanceTo(3 * PERIOD * len(targets_ref))
    state = planner.planner_state(context)
    _same_targets([r.target for r in state.results], targets_ref)
    assert state.done and planner.GetOutputPort("done").Eval(context)[0] == 1.0
    assert planner.GetOutputPort("target").Eval(context) is None
    hmap = planner.GetOutputPort("hardness_map").Eval(context)
    np.testing.assert_allclose(hmap.t2, planner_ref.hardness_map().t2, rtol=1e-12)


def test_state_replay_rebuilds_the_planner(reference):
    planner_ref, targets_ref = reference
    diagram, planner = _diagram(CLOUD)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(3 * PERIOD * len(targets_ref))
    full = planner.planner_state(planner.GetMyContextFromRoot(simulator.get_context()))
    # Rewind a fresh Context to the state after 5 probes: the cached planner is ahead of
    # it, so it must be rebuilt from the state and continue the same plan.
    rewound = replace(full, results=full.results[:5], target=targets_ref[5])
    context = diagram.CreateDefaultContext()
    planner_context = planner.GetMyContextFromRoot(context)
    planner_context.get_mutable_abstract_state(0).set_value(rewound)
    hmap = planner.GetOutputPort("hardness_map").Eval(planner_context)
    np.testing.assert_allclose(hmap.t2, planner_ref.hardness_map().t2[:5], rtol=1e-12)
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(3 * PERIOD * len(targets_ref))
    final = planner.planner_state(planner.GetMyContextFromRoot(simulator.get_context()))
    _same_targets([r.target for r in final.results], targets_ref)


class _Cloud:
    """An ObjectCloud-like value: points plus outward normals."""

    def __init__(self, points, normals):
        self.points, self.normals = points, normals


def test_waits_for_the_cloud_and_accepts_an_object_cloud():
    diagram, planner = _diagram(None)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(5 * PERIOD)
    context = planner.GetMyContextFromRoot(simulator.get_context())
    assert planner.planner_state(context) == PlannerState()
    assert planner.GetOutputPort("target").Eval(context) is None
    assert planner.GetOutputPort("hardness_map").Eval(context) is None
    assert planner.GetOutputPort("done").Eval(context)[0] == 0.0
    normals = np.tile([0.0, 0.0, 1.0], (CLOUD.shape[0], 1))
    diagram, planner = _diagram(_Cloud(CLOUD, normals))
    simulator = Simulator(diagram)
    simulator.AdvanceTo(PERIOD / 2)
    state = planner.planner_state(planner.GetMyContextFromRoot(simulator.get_context()))
    assert state.target is not None and state.target.phase == 1
    np.testing.assert_array_equal(state.normals, normals)


def test_rejects_bad_construction():
    with pytest.raises(ValueError, match="period"):
        GpPlanner(period=0.0)
    with pytest.raises(ValueError, match="object_cloud input"):
        GpPlanner(cloud=CLOUD)
