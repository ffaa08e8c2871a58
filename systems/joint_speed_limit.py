"""The simulated arm's command path: each joint's target moves at most at its speed limit.

The real cell's driver (:meth:`hardprobe.hardware.ur_driver.UrDriver.servo_j`) clips every servoJ
target's step from the previous one, per joint, to ``max_joint_speed`` times the command period;
the UR5e itself never moves a joint faster than its limit (pi rad/s). The simulated station puts
this system in front of its joint servo so that a position command is followed the same way: a
command far from the arm (a test's 1 rad jump to its start pose) is reached at the joint speed
limit instead of in one plant step, which with an 8 ms plant step drove the ball 65 mm into the
table under the test's block (issue 13). Commands within the limit, as every command of the probe
controller is, pass unchanged and without delay.

Built from Drake's C++ primitives (a Python LeafSystem evaluated every 2 ms cost ~5 % of a
session's CPU): y = p + clamp(u - p, -step, step), p the previous y, held by a zero-order hold of
y - q0 (whose zero initial state is p = q0).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Gain,
    Saturation,
    ZeroOrderHold,
)


def make_joint_speed_limit(q0, max_speed, period: float) -> Diagram:
    """A Diagram with input ``q_command`` and output ``q_limited`` (rad): the previous output
    moved towards the command by at most ``max_speed * period`` (rad/s times s) per joint,
    sampled every ``period`` (s); the previous output starts at ``q0`` (rad)."""
    q0 = np.asarray(q0, dtype=float)
    step = np.broadcast_to(np.asarray(max_speed, dtype=float), q0.shape) * period
    if not (period > 0 and np.all(step > 0)):
        raise ValueError(f"period and max_speed must be > 0, got {period}, {max_speed}")
    n = q0.size
    builder = DiagramBuilder()
    offset = builder.AddSystem(ConstantVectorSource(q0))
    minus_offset = builder.AddSystem(ConstantVectorSource(-q0))
    hold = builder.AddSystem(ZeroOrderHold(period, n))
    previous = builder.AddSystem(Adder(2, n))
    negate = builder.AddSystem(Gain(-1.0, n))
    error = builder.AddSystem(Adder(2, n))
    clamp = builder.AddSystem(Saturation(-step, step))
    limited = builder.AddSystem(Adder(2, n))
    held = builder.AddSystem(Adder(2, n))
    builder.Connect(offset.get_output_port(), previous.get_input_port(0))
    builder.Connect(hold.get_output_port(), previous.get_input_port(1))
    builder.Connect(previous.get_output_port(), negate.get_input_port())
    builder.Connect(negate.get_output_port(), error.get_input_port(1))
    builder.Connect(error.get_output_port(), clamp.get_input_port())
    builder.Connect(previous.get_output_port(), limited.get_input_port(0))
    builder.Connect(clamp.get_output_port(), limited.get_input_port(1))
    builder.Connect(limited.get_output_port(), held.get_input_port(0))
    builder.Connect(minus_offset.get_output_port(), held.get_input_port(1))
    builder.Connect(held.get_output_port(), hold.get_input_port())
    builder.ExportInput(error.get_input_port(0), "q_command")
    builder.ExportOutput(limited.get_output_port(), "q_limited")
    diagram = builder.Build()
    diagram.set_name("joint_speed_limit")
    return diagram
