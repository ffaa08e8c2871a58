"""``hardness_map.ply`` carries its data under the names Open3D, CloudCompare and MeshLab read,
and colours on the session's viridis scale."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from hardprobe.map_ply import read_hardness_map_ply, write_hardness_map_ply

#: matplotlib's viridis at 0 and 1 (#440154 and #fde725), written out so the test does not
#: check the writer against the function the writer uses.
VIRIDIS_LOW = (68, 1, 84)
VIRIDIS_HIGH = (253, 231, 37)


def write_example(path, n=40, colour_range=None):
    rng = np.random.default_rng(3)
    points = rng.normal(0.0, 0.02, (n, 3))
    hardness = np.linspace(0.2, 1.4, n)
    hardness_std = np.linspace(0.05, 0.01, n)
    explored = np.zeros(n, dtype=bool)
    explored[[0, 5]] = True
    write_hardness_map_ply(path, points, hardness, hardness_std, explored, colour_range)
    return points, hardness, hardness_std, explored


def header(path) -> list[str]:
    text = path.read_bytes().split(b"end_header", 1)[0].decode("ascii")
    return [line for line in text.splitlines() if line.startswith("property")]


def test_header_names_the_properties_every_viewer_reads(tmp_path):
    path = tmp_path / "hardness_map.ply"
    write_example(path)
    properties = header(path)
    assert properties[:3] == ["property double x", "property double y", "property double z"]
    assert set(properties[3:]) == {
        "property uchar red",
        "property uchar green",
        "property uchar blue",
        "property float hardness",
        "property float hardness_std",
        "property uchar explored",
        "property float scalar_hardness",
        "property float scalar_hardness_std",
        "property float scalar_explored",
        "property float quality",
    }


def test_open3d_reads_values_and_viridis_colours_back(tmp_path):
    path = tmp_path / "hardness_map.ply"
    points, hardness, hardness_std, explored = write_example(path)
    cloud = o3d.t.io.read_point_cloud(str(path))
    attributes = cloud.point
    np.testing.assert_allclose(attributes["positions"].numpy(), points)
    for name in ("hardness", "scalar_hardness", "quality"):
        np.testing.assert_allclose(attributes[name].numpy().reshape(-1), hardness, rtol=1e-6)
    for name in ("hardness_std", "scalar_hardness_std"):
        np.testing.assert_allclose(attributes[name].numpy().reshape(-1), hardness_std, rtol=1e-6)
    np.testing.assert_array_equal(attributes["explored"].numpy().reshape(-1), explored)
    np.testing.assert_array_equal(attributes["scalar_explored"].numpy().reshape(-1), explored)
    rgb = attributes["colors"].numpy()
    assert rgb.dtype == np.uint8
    assert tuple(rgb[0]) == VIRIDIS_LOW
    assert tuple(rgb[-1]) == VIRIDIS_HIGH
    # Viridis brightens monotonically: a harder point is never darker.
    assert np.all(np.diff(rgb.astype(int).sum(axis=1)) >= -3)
    legacy = o3d.io.read_point_cloud(str(path))
    assert legacy.has_colors()
    np.testing.assert_allclose(np.asarray(legacy.colors)[-1], np.array(VIRIDIS_HIGH) / 255.0)


def test_colour_range_fixes_the_scale_and_clips(tmp_path):
    path = tmp_path / "hardness_map.ply"
    write_example(path, colour_range=(0.5, 1.0))
    hardness = read_hardness_map_ply(path)["hardness"]
    rgb = o3d.t.io.read_point_cloud(str(path)).point["colors"].numpy()
    assert np.all(rgb[hardness <= 0.5] == VIRIDIS_LOW)
    assert np.all(rgb[hardness >= 1.0] == VIRIDIS_HIGH)
    inside = (hardness > 0.55) & (hardness < 0.95)
    assert inside.any()
    assert not np.any(np.all(rgb[inside] == VIRIDIS_LOW, axis=1))
    with pytest.raises(ValueError, match="colour_range"):
        write_example(path, colour_range=(1.0, 1.0))


def test_reader_returns_the_documented_arrays(tmp_path):
    path = tmp_path / "hardness_map.ply"
    points, hardness, hardness_std, explored = write_example(path)
    back = read_hardness_map_ply(path)
    assert set(back) == {"points", "hardness", "hardness_std", "explored"}
    np.testing.assert_allclose(back["points"], points)
    np.testing.assert_allclose(back["hardness_std"], hardness_std, rtol=1e-6)
    assert back["explored"].sum() == 2


def test_nan_hardness_stays_nan_and_is_drawn_grey(tmp_path):
    """A map point without a finite hardness is NaN in the file, never 0 N/mm (which would read
    as the softest material); its colour is mid-grey, and the colour scale ignores it."""
    path = tmp_path / "hardness_map.ply"
    points = np.zeros((4, 3)) + np.arange(4)[:, None] * 0.01
    hardness = np.array([0.2, np.nan, 1.0, 0.6])
    hardness_std = np.array([0.05, np.nan, 0.01, 0.02])
    write_hardness_map_ply(path, points, hardness, hardness_std, np.array([1, 0, 1, 0]))
    back = read_hardness_map_ply(path)
    assert np.isnan(back["hardness"][1]) and np.isnan(back["hardness_std"][1])
    np.testing.assert_allclose(back["hardness"][[0, 2, 3]], [0.2, 1.0, 0.6], rtol=1e-6)
    cloud = o3d.t.io.read_point_cloud(str(path))
    assert np.isnan(cloud.point["scalar_hardness"].numpy()[1, 0])
    assert np.isnan(cloud.point["quality"].numpy()[1, 0])
    colours = cloud.point["colors"].numpy()
    assert tuple(colours[1]) == (128, 128, 128)
    assert tuple(colours[0]) == VIRIDIS_LOW and tuple(colours[2]) == VIRIDIS_HIGH
