"""Probe-direction choice on sampled surfaces: a box, a cylinder on its side, L and C shapes."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hardprobe.frames import BALL_RADIUS, DIRECTION_NAMES
from hardprobe.perception import choose_directions, estimate_normals, valid_directions

H = 0.002  # surface sample spacing (m)
RNG = np.random.default_rng(0)


def _face(origin, u, v, normal, noise: float = 0.0002) -> tuple[np.ndarray, np.ndarray]:
    """Grid samples of the rectangle origin + s u + t v (s, t in [0, 1]) with its normal."""
    u, v = np.asarray(u, float), np.asarray(v, float)
    s = np.arange(0.0, 1.0 + 1e-9, H / np.linalg.norm(u))
    t = np.arange(0.0, 1.0 + 1e-9, H / np.linalg.norm(v))
    S, T = np.meshgrid(s, t)
    p = np.asarray(origin, float) + S.reshape(-1, 1) * u + T.reshape(-1, 1) * v
    p = p + RNG.normal(0.0, noise, p.shape)
    return p, np.tile(np.asarray(normal, float), (p.shape[0], 1))


def _cuboid(
    lo, hi, faces=("x-", "x+", "y-", "y+", "z+"), noise: float = 0.0002
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Faces of the axis-aligned box [lo, hi], named by their outward normal."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    dx, dy, dz = np.diag(hi - lo)
    out = []
    for f in faces:
        if f == "x-":
            out.append(_face(lo, dy, dz, [-1, 0, 0], noise))
        elif f == "x+":
            out.append(_face(lo + dx, dy, dz, [1, 0, 0], noise))
        elif f == "y-":
            out.append(_face(lo, dx, dz, [0, -1, 0], noise))
        elif f == "y+":
            out.append(_face(lo + dy, dx, dz, [0, 1, 0], noise))
        elif f == "z+":
            out.append(_face(lo + dz, dx, dy, [0, 0, 1], noise))
        elif f == "z-":
            out.append(_face(lo, dx, dy, [0, 0, -1], noise))
    return out


def _stack(parts: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    return np.vstack([p for p, _ in parts]), np.vstack([n for _, n in parts])


def _with_targets(cloud, normals, targets, target_normals):
    """The cloud with the exact targets added as cloud points (T0 rows, as in GP2)."""
    t = np.asarray(targets, float)
    return np.vstack([cloud, t]), np.vstack([normals, target_normals]), t


BOX_LO, BOX_HI = (-0.05, -0.04, 0.0), (0.05, 0.04, 0.06)
BOX_CENTRES = {
    "z-": ([0.0, 0.0, 0.06], [0, 0, 1]),
    "x+": ([-0.05, 0.0, 0.03], [-1, 0, 0]),
    "x-": ([0.05, 0.0, 0.03], [1, 0, 0]),
    "y+": ([0.0, -0.04, 0.03], [0, -1, 0]),
    "y-": ([0.0, 0.04, 0.03], [0, 1, 0]),
}


def _box():
    cloud, normals = _stack(_cuboid(BOX_LO, BOX_HI))
    names = list(BOX_CENTRES)
    targets = [BOX_CENTRES[k][0] for k in names]
    tn = [BOX_CENTRES[k][1] for k in names]
    return (*_with_targets(cloud, normals, targets, tn), names)


@pytest.mark.parametrize("given_normals", [True, False], ids=["given", "estimated"])
def test_box_face_centres(given_normals: bool) -> None:
    cloud, normals, targets, expected = _box()
    got = choose_directions(targets, cloud, normals if given_normals else None)
    assert got == expected


def test_box_points_at_the_table_contact_are_unprobeable() -> None:
    cloud, normals, _, _ = _box()
    low = np.array(
        [[-0.05, 0.0, 0.001], [0.05, 0.01, 0.003], [0.0, -0.04, 0.0], [0.02, 0.04, 0.004]]
    )
    assert choose_directions(low, cloud, normals) == [None] * 4
    # The same side points a little higher can be probed laterally.
    high = low + [0.0, 0.0, 0.006]
    assert choose_directions(high, cloud, normals) == ["x+", "x-", "y+", "y-"]


def test_table_clearance_rule_uses_ball_centre_height() -> None:
    cloud, normals, _, _ = _box()
    limit = BALL_RADIUS + 0.002
    pts = np.array([[-0.05, 0.0, limit - 0.0002], [-0.05, 0.0, limit + 0.0002]])
    assert choose_directions(pts, cloud, normals) == [None, "x+"]
    lifted = choose_directions(pts + [0, 0, 0.01], cloud, normals, table_z=0.01)
    assert lifted == [None, "x+"]


R_CYL, L_CYL = 0.03, 0.12


def _cylinder_on_side():
    """Axis along y at height R; lateral surface all round plus both end discs."""
    n_ang = int(2 * np.pi * R_CYL / H)
    ang = np.linspace(0, 2 * np.pi, n_ang, endpoint=False)
    ys = np.arange(-L_CYL / 2, L_CYL / 2 + 1e-9, H)
    A, Y = np.meshgrid(ang, ys)
    nrm = np.column_stack([np.cos(A.ravel()), np.zeros(A.size), np.sin(A.ravel())])
    side = nrm * R_CYL + np.column_stack([np.zeros(A.size), Y.ravel(), np.full(A.size, R_CYL)])
    disc = []
    for r in np.arange(0, R_CYL, H):
        a = np.linspace(0, 2 * np.pi, max(1, int(2 * np.pi * r / H)), endpoint=False)
        disc.append(np.column_stack([r * np.cos(a), r * np.sin(a)]))
    d = np.vstack(disc)
    ends = [
        (np.column_stack([d[:, 0], np.full(len(d), s * L_CYL / 2), d[:, 1] + R_CYL]), [0, s, 0])
        for s in (-1, 1)
    ]
    pts = [side] + [e for e, _ in ends]
    nrms = [nrm] + [np.tile(n, (len(e), 1)) for e, n in ends]
    cloud = np.vstack(pts) + RNG.normal(0, 0.0002, (sum(map(len, pts)), 3))
    return cloud, np.vstack(nrms).astype(float)


@pytest.mark.parametrize("given_normals", [True, False], ids=["given", "estimated"])
def test_cylinder_on_its_side(given_normals: bool) -> None:
    cloud, normals = _cylinder_on_side()
    targets = np.array(
        [
            [0.0, 0.0, 2 * R_CYL],
            [-R_CYL, 0.01, R_CYL],
            [R_CYL, -0.01, R_CYL],
            [0.0, -L_CYL / 2, R_CYL],
            [0.0, L_CYL / 2, R_CYL],
        ]
    )
    got = choose_directions(targets, cloud, normals if given_normals else None)
    assert got == ["z-", "x+", "x-", "y+", "y-"]


def test_cylinder_underside_never_z_minus_and_contact_line_unprobeable() -> None:
    cloud, normals = _cylinder_on_side()
    below_axis = cloud[(cloud[:, 2] < R_CYL - 0.002) & (np.abs(cloud[:, 1]) < L_CYL / 2 - 0.003)]
    got = choose_directions(below_axis, cloud, normals)
    assert "z-" not in got
    contact = below_axis[below_axis[:, 2] < 0.004]
    assert contact.shape[0] > 50
    assert choose_directions(contact, cloud, normals) == [None] * contact.shape[0]
    # The upper half is reachable from above.
    top = cloud[(cloud[:, 2] > 1.8 * R_CYL) & (np.abs(cloud[:, 1]) < L_CYL / 2 - 0.004)]
    assert set(choose_directions(top, cloud, normals)) == {"z-"}


def _l_shape():
    """A base slab x in [-5, 5] cm, 2 cm high, with a 3 cm wide tower 8 cm high at x < -2 cm."""
    parts = _cuboid((-0.02, -0.03, 0.0), (0.05, 0.03, 0.02), faces=("x+", "y-", "y+", "z+"))
    parts += _cuboid((-0.05, -0.03, 0.0), (-0.02, 0.03, 0.08), faces=("x-", "y-", "y+", "z+"))
    parts += [_face((-0.02, -0.03, 0.02), (0, 0.06, 0), (0, 0, 0.06), [1, 0, 0])]
    return _stack(parts)


L_CENTRES = {
    "base top": ([0.015, 0.0, 0.02], [0, 0, 1], "z-"),
    "tower top": ([-0.035, 0.0, 0.08], [0, 0, 1], "z-"),
    "inner wall": ([-0.02, 0.0, 0.05], [1, 0, 0], "x-"),
    "outer wall": ([-0.05, 0.0, 0.04], [-1, 0, 0], "x+"),
    "base end": ([0.05, 0.0, 0.01], [1, 0, 0], "x-"),
    "tower side -y": ([-0.035, -0.03, 0.05], [0, -1, 0], "y+"),
    "tower side +y": ([-0.035, 0.03, 0.05], [0, 1, 0], "y-"),
    "base side -y": ([0.015, -0.03, 0.01], [0, -1, 0], "y+"),
}


def test_l_shape_face_centres() -> None:
    cloud, normals = _l_shape()
    names = list(L_CENTRES)
    cloud, normals, targets = _with_targets(
        cloud, normals, [L_CENTRES[k][0] for k in names], [L_CENTRES[k][1] for k in names]
    )
    got = dict(zip(names, choose_directions(targets, cloud, normals), strict=True))
    assert got == {k: L_CENTRES[k][2] for k in names}


def test_l_shape_inner_corner_blocks_z_minus_near_the_wall() -> None:
    cloud, normals = _l_shape()
    xs = np.array([-0.019, -0.018, -0.017, -0.012, -0.010])
    pts = np.column_stack([xs, np.zeros(5), np.full(5, 0.02)])
    got = choose_directions(pts, cloud, normals)
    # Within ball radius + margin (3.5 mm) of the wall the ball would hit it.
    assert got[:3] == [None, None, None]
    assert got[3:] == ["z-", "z-"]


@pytest.mark.parametrize(
    ("arm_height", "noise"),
    [(0.05, 0.0002), (0.09, 0.0002), (0.05, 0.0008)],
    ids=["low_arm", "arm_above_corridor_length", "noisy"],
)
def test_points_under_an_overhang_never_get_z_minus(arm_height: float, noise: float) -> None:
    """A C shape: base slab, post at x < -3 cm, arm over the slab up to x = 3 cm."""
    slab = ("x+", "y-", "y+", "z+")
    parts = _cuboid((-0.05, -0.03, 0.0), (0.05, 0.03, 0.02), faces=slab, noise=noise)
    parts += _cuboid((-0.05, -0.03, 0.0), (-0.03, 0.03, arm_height), faces=("x-",), noise=noise)
    wall = ((-0.03, -0.03, 0.02), (0, 0.06, 0), (0, 0, arm_height - 0.02), [1, 0, 0], noise)
    parts += [_face(*wall)]
    arm = ((-0.05, -0.03, arm_height), (0.03, 0.03, arm_height + 0.01), ("x+", "z+", "z-"))
    parts += _cuboid(*arm, noise=noise)
    cloud, normals = _stack(parts)
    slab_top = (np.abs(cloud[:, 2] - 0.02) < 0.004) & (np.abs(normals[:, 2] - 1) < 1e-9)
    under = slab_top & (cloud[:, 0] > -0.03) & (cloud[:, 0] < 0.03)
    got = choose_directions(cloud[under], cloud, normals)
    assert under.sum() > 500 and "z-" not in got
    clear = slab_top & (cloud[:, 0] > 0.04) & (np.abs(cloud[:, 1]) < 0.025)
    assert set(choose_directions(cloud[clear], cloud, normals)) == {"z-"}


def test_a_noisy_top_surface_stays_probeable() -> None:
    """Camera-like noise (0.8 mm, what the 2 mm voxel cloud of the sim camera shows) on a
    box: its own top points must not block each other's corridors."""
    cloud, normals = _stack(_cuboid(BOX_LO, BOX_HI, noise=0.0008))
    top = (normals[:, 2] > 0.5) & (np.abs(cloud[:, 0]) < 0.045) & (np.abs(cloud[:, 1]) < 0.035)
    got = choose_directions(cloud[top], cloud, normals)
    assert got.count("z-") / len(got) > 0.97
    side = (normals[:, 0] > 0.5) & (cloud[:, 2] > 0.01) & (cloud[:, 2] < 0.05)
    side &= np.abs(cloud[:, 1]) < 0.03
    got = choose_directions(cloud[side], cloud, normals)
    assert got.count("x-") / len(got) > 0.97


def test_prefers_z_minus_when_several_are_valid() -> None:
    cloud, _, _, _ = _box()
    edge = np.array([[-0.05, 0.0, 0.06]])
    tilted = np.tile([-np.sqrt(0.5), 0.0, np.sqrt(0.5)], (len(cloud), 1))
    valid = valid_directions(edge, cloud, tilted, max_angle_deg=50.0)
    assert valid.shape == (1, len(DIRECTION_NAMES))
    assert valid[0].tolist() == [name in ("x+", "z-") for name in DIRECTION_NAMES]
    assert choose_directions(edge, cloud, tilted, max_angle_deg=50.0) == ["z-"]


def test_angle_limit() -> None:
    cloud, normals, _, _ = _box()
    p = np.array([[0.0, 0.0, 0.06]])
    for deg, expect in [(40.0, "z-"), (50.0, None)]:
        a = np.deg2rad(deg)
        n = np.tile([0.0, np.sin(a), np.cos(a)], (len(cloud), 1))
        assert choose_directions(p, cloud, n) == [expect]


def test_estimated_normals_point_outward() -> None:
    cloud, normals = _stack(_cuboid(BOX_LO, BOX_HI))
    lo, hi = np.asarray(BOX_LO) + 0.008, np.asarray(BOX_HI) - 0.008
    in_face = (cloud >= lo) & (cloud <= hi) | (np.abs(normals) > 0.5)
    interior = in_face.all(axis=1)
    est = estimate_normals(cloud[interior], cloud)
    cos = np.einsum("ij,ij->i", est, normals[interior])
    assert interior.sum() > 3000 and cos.min() > 0.98
    towards = estimate_normals(cloud[interior], cloud, viewpoint=[0.5, 0.0, 0.45])
    seen = normals[interior] @ np.array([0.5, 0.0, 0.45]) > 0
    assert np.all(np.einsum("ij,ij->i", towards, normals[interior])[seen] > 0.98)


def test_bad_input() -> None:
    cloud, normals, targets, _ = _box()
    with pytest.raises(ValueError, match="points"):
        choose_directions(np.zeros((3, 2)), cloud)
    with pytest.raises(ValueError, match="NaN"):
        choose_directions(np.array([[np.nan, 0, 0]]), cloud)
    with pytest.raises(ValueError, match="empty"):
        choose_directions(targets, np.zeros((0, 3)))
    with pytest.raises(ValueError, match="normals must have"):
        choose_directions(targets, cloud, normals[:-1])
    with pytest.raises(ValueError, match="zero-length"):
        choose_directions(targets, cloud, np.zeros_like(cloud))
    with pytest.raises(ValueError, match="max_angle_deg"):
        choose_directions(targets, cloud, normals, max_angle_deg=95.0)
    with pytest.raises(ValueError, match="corridor_length"):
        choose_directions(targets, cloud, normals, corridor_length=0.0)
    assert choose_directions(np.zeros((0, 3)), cloud) == []


def test_thousands_of_points_are_fast() -> None:
    rng = np.random.default_rng(3)
    cloud, normals = _stack(_cuboid(BOX_LO, BOX_HI))
    keep = rng.choice(len(cloud), 5000, replace=False)
    cloud, normals = cloud[keep], normals[keep]
    choose_directions(cloud[:10], cloud, normals)
    # CPU time of this process (all its threads), not wall time: what other processes on a
    # loaded machine take from it does not count, the work itself does.
    t0 = time.process_time()
    got = choose_directions(cloud, cloud, normals)
    cpu = time.process_time() - t0
    assert len(got) == 5000 and got.count("z-") > 1000
    assert cpu < 2.0, f"choose_directions took {cpu:.2f} CPU s for 5,000 points"
