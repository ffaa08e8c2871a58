"""IK per probe direction: standoff pose accuracy, unreachable targets, the closed-form branches,
the probe line and its joint-space spline."""

import numpy as np
import pytest

from hardprobe.frames import direction_vector
from hardprobe.models.cell import CellLayout
from hardprobe.probing.motion import TravelPlan
from hardprobe.probing.protocol import ProbeProtocol
from hardprobe.systems.probe_ik import ProbeIk
from hardprobe.systems.probe_planning import LINE_TOLERANCE, plan_line, plan_travel, stylus_clear

#: A 20 x 20 x 12 cm box on the table. With the default base (x = -0.40 m, yawed pi) the
#: x+ direction (stylus pointing away from the base) is reachable only for faces at x >~ 0,
#: so the box stands at x = 0..0.2 m.
BOX_MIN = np.array([0.0, -0.1, 0.0])
BOX_MAX = np.array([0.2, 0.1, 0.12])
Q_START = np.array([0.0, -1.9, 1.9, -1.571, -1.571, 0.0])
STANDOFF = 0.015


@pytest.fixture(scope="module")
def ik():
    return ProbeIk(CellLayout(), (BOX_MIN, BOX_MAX))


def random_face_targets(n: int, seed: int = 0):
    """Points on the five probed faces (the bottom face does not exist for probing); side
    targets at least 6 cm up (the wrist housing needs the room above the table)."""
    rng = np.random.default_rng(seed)
    names = ("x+", "x-", "y+", "y-", "z-")
    for i in range(n):
        name = names[i % 5]
        u = direction_vector(name)
        p = rng.uniform(BOX_MIN + 0.01, BOX_MAX - 0.01)
        if name == "z-":
            p[2] = BOX_MAX[2]
        else:
            p[2] = rng.uniform(0.06, BOX_MAX[2] - 0.01)
            axis = int(np.flatnonzero(u)[0])
            p[axis] = BOX_MIN[axis] if u[axis] > 0 else BOX_MAX[axis]
        yield name, p


@pytest.mark.parametrize(("name", "point"), list(random_face_targets(50)))
def test_standoff_pose_on_every_face(ik, name, point):
    u = direction_vector(name)
    p_goal = point - STANDOFF * u
    q = ik.solve(p_goal, u, Q_START)
    assert q is not None, f"{name} at {point} reported unreachable"
    X = ik.ball_pose(q)
    assert np.linalg.norm(X.translation() - p_goal) < 0.5e-3
    angle = np.degrees(np.arccos(np.clip(X.rotation().matrix()[:, 2] @ u, -1, 1)))
    assert angle < 0.5
    assert ik.within_limits(q)
    assert ik.collision_free(q)


@pytest.mark.parametrize(
    ("name", "point"),
    [
        ("z-", (-0.45, 0.0, 0.10)),  # inside the arm's own base column
        ("x-", (-1.60, 0.0, 0.10)),  # behind the base, beyond reach
        ("x-", (0.10, 0.0, -0.05)),  # under the table top
    ],
)
def test_unreachable_targets(ik, name, point):
    u = direction_vector(name)
    assert ik.solve(np.asarray(point) - STANDOFF * u, u, Q_START) is None


def test_line_keeps_the_ball_on_the_line_and_the_rotation(ik):
    u = direction_vector("y+")
    p0 = np.array([0.1, -0.1, 0.08]) - STANDOFF * u
    q0 = ik.solve(p0, u, Q_START)
    R = ik.ball_pose(q0).rotation()
    s_values = np.arange(0.0, 0.032, 0.0005)
    rows = ik.line(q0, p0, u, s_values)
    assert rows.shape == (len(s_values), 6)
    assert np.allclose(rows[0], q0, atol=1e-6)
    assert np.max(np.abs(np.diff(rows, axis=0))) < 0.05
    for s, q in zip(s_values, rows, strict=True):
        X = ik.ball_pose(q)
        assert np.linalg.norm(X.translation() - (p0 + s * u)) < 1e-9
        assert np.allclose(X.rotation().matrix(), R.matrix(), atol=1e-9)


def test_closed_form_branches_match_the_plant(ik):
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 6)
        X = ik.ball_pose(q)
        assert np.allclose(ik.ball_pose_closed_form(q), X.GetAsMatrix4(), atol=1e-12)
        branches = ik.branches(X)
        assert any(np.allclose(np.angle(np.exp(1j * (b - q))), 0.0, atol=1e-6) for b in branches)
        for b in branches:
            assert np.allclose(ik.ball_pose(b).GetAsMatrix4(), X.GetAsMatrix4(), atol=1e-9)


def test_closed_form_takes_a_batch_of_configurations(ik):
    q = np.random.default_rng(4).uniform(-np.pi, np.pi, (7, 6))
    batch = ik.ball_pose_closed_form(q)
    assert batch.shape == (7, 4, 4)
    for qi, X in zip(q, batch, strict=True):
        assert np.allclose(X, ik.ball_pose(qi).GetAsMatrix4(), atol=1e-12)


#: The default session's raw steak: its camera cloud's bounding box (W, m).
STEAK_MIN = np.array([-0.0656, -0.0543, -0.0017])
STEAK_MAX = np.array([0.0684, 0.0532, 0.0285])


@pytest.fixture(scope="module")
def steak_ik():
    return ProbeIk(CellLayout(), (STEAK_MIN, STEAK_MAX))


@pytest.mark.parametrize(
    "point",
    [
        (0.0649, -0.0175, 0.0150),
        (0.0645, -0.0126, 0.0165),
        (0.0647, 0.0132, 0.0163),
        (0.0644, 0.0037, 0.0183),
        (0.0652, 0.0363, 0.0198),
    ],
)
def test_low_lateral_targets_of_the_default_session_are_reachable(steak_ik, point):
    """x- targets on the steak's camera-side face 15-20 mm up (the lowest the planner asks
    for): reachable only with the bracket pointing down; from the start configuration the
    local solver alone (the IK before issue 13's fix) found none of these."""
    u = direction_vector("x-")
    p_goal = np.asarray(point) - STANDOFF * u
    q = steak_ik.solve(p_goal, u, Q_START)
    assert q is not None, f"x- at {point} reported unreachable"
    X = steak_ik.ball_pose(q)
    assert np.linalg.norm(X.translation() - p_goal) < 1e-6
    assert X.rotation().matrix()[:, 2] @ u > np.cos(1e-4)
    assert steak_ik.within_limits(q) and steak_ik.collision_free(q)


def test_a_lateral_target_below_the_brackets_reach_is_unreachable(steak_ik):
    """The bracket's end is 10 mm below the ball centre at best, so with the 5 mm clearance a
    lateral ball centre 13 mm above the table has no collision-free pose."""
    u = direction_vector("x-")
    p_goal = np.array([0.065, 0.0, 0.013]) - STANDOFF * u
    assert steak_ik.solve(p_goal, u, Q_START) is None
    assert steak_ik.solutions(p_goal, u, Q_START) == []


def test_obstacle_box_blocks_the_arm_not_the_stylus():
    free = ProbeIk(CellLayout())
    u = direction_vector("z-")
    # Ball centre 2 cm below the box top: the ball and the stem are inside the box.
    q = free.solve(np.array([0.1, 0.0, 0.10]), u, Q_START)
    assert q is not None and free.collision_free(q)
    assert ProbeIk(CellLayout(), (BOX_MIN, BOX_MAX)).collision_free(q)
    # A box tall enough to swallow the wrist: in collision.
    tall = ProbeIk(CellLayout(), (BOX_MIN, np.array([0.2, 0.1, 0.30])))
    assert not tall.collision_free(q)


def test_bad_input_raises(ik):
    with pytest.raises(ValueError, match="unit vector"):
        ik.solve(np.zeros(3), np.array([0.0, 0.0, -2.0]), Q_START)
    with pytest.raises(ValueError, match="6 finite"):
        ik.solve(np.zeros(3), direction_vector("z-"), np.zeros(5))
    with pytest.raises(ValueError, match="max > min"):
        ProbeIk(CellLayout(), (BOX_MAX, BOX_MIN))
    with pytest.raises(ValueError, match="aabb_min, aabb_max"):
        ProbeIk(CellLayout(), (1.0, 2.0))


def test_probe_line_spline_stays_on_the_line(ik):
    protocol = ProbeProtocol()
    u = direction_vector("x-")
    p0 = np.array([0.2, 0.0, 0.08]) - STANDOFF * u
    q0 = ik.solve(p0, u, Q_START)
    line = plan_line(ik, protocol, q0, p0, u)
    assert line is not None and line.error <= LINE_TOLERANCE
    assert line.reach > 0.03
    assert np.allclose(line.q(0.0), q0, atol=1e-9)
    R = ik.ball_pose(q0).rotation().matrix()
    for s in np.random.default_rng(0).uniform(0.0, line.reach, 50):
        X = ik.ball_pose(line.q(s))
        assert np.linalg.norm(X.translation() - (p0 + s * u)) < LINE_TOLERANCE
        assert np.allclose(X.rotation().matrix(), R, atol=1e-6)
    assert line.q(line.reach + 1e-4) is None and line.q(-1e-4) is None


def _standoff_q(ik, point, direction, q_seed):
    u = direction_vector(direction)
    p = np.asarray(point) - STANDOFF * u
    return ik.solve(p, u, q_seed), p, u


def test_travel_between_top_targets_is_one_direct_leg_clear_of_the_box(steak_ik):
    """Two top targets 7 cm apart on the steak: one joint-space leg, the stylus clear of the
    box at every sample, shorter than the legs up to the safe height, across and down."""
    protocol = ProbeProtocol()
    q_a, _, _ = _standoff_q(steak_ik, (-0.04, -0.03, 0.025), "z-", Q_START)
    q_b, p_b, u = _standoff_q(steak_ik, (0.03, 0.042, 0.025), "z-", q_a)
    travel = plan_travel(steak_ik, protocol, q_a, q_b, p_b, u)
    assert len(travel.waypoints) == 2 and stylus_clear(steak_ik, travel)
    z_safe = STEAK_MAX[2] + protocol.safe_clearance_m
    ups = [
        steak_ik.solve(np.array([*p[:2], z_safe]), u, q)
        for p, q in ((steak_ik.ball_center(q_a), q_a), (p_b, q_b))
    ]
    via = TravelPlan.through(
        [q_a, *ups, q_b], protocol.joint_speed_rad_s, protocol.joint_accel_rad_s2
    )
    assert travel.duration < 0.5 * via.duration


def test_stylus_check_rejects_a_leg_through_the_box(steak_ik):
    """From the camera-side face to the top, one joint-space leg swings the ball into the
    steak and the table: the stylus check refuses it and the travel rises above the box."""
    protocol = ProbeProtocol()
    q_side, _, _ = _standoff_q(steak_ik, (0.065, -0.01, 0.018), "x-", Q_START)
    q_top, p_top, u = _standoff_q(steak_ik, (0.0, -0.01, 0.025), "z-", q_side)
    direct = TravelPlan.through([q_side, q_top], 3.0, 6.0)
    assert not stylus_clear(steak_ik, direct)
    travel = plan_travel(steak_ik, protocol, q_side, q_top, p_top, u)
    assert len(travel.waypoints) > 2
    highest = max(steak_ik.ball_center(q)[2] for q in travel.waypoints[1:-1])
    assert highest > STEAK_MAX[2] + 0.05
    # The box removed, the same leg is allowed.
    assert stylus_clear(ProbeIk(CellLayout()), direct)
