"""The session's Meshcat view: one colour scale fixed at the first map, a legend, the view framed
on the object, a recording that does not grow with the map snapshots; with Chromium installed, a
screenshot of the recorded page shows the object large and the legend."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams

from hardprobe.colour_scale import session_scale
from hardprobe.station.session_view import ROOT, VIEW_FOV_Y, SessionView


def box_cloud(n: int = 6000, seed: int = 0) -> np.ndarray:
    """Points on the top and the +x face of a 13 x 9 x 3 cm box on the table (m)."""
    rng = np.random.default_rng(seed)
    top = np.column_stack(
        [rng.uniform(-0.065, 0.065, n), rng.uniform(-0.045, 0.045, n), np.full(n, 0.03)]
    )
    side = np.column_stack(
        [np.full(n // 3, 0.065), rng.uniform(-0.045, 0.045, n // 3), rng.uniform(0, 0.03, n // 3)]
    )
    return np.vstack([top, side])


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat(MeshcatParams(host="localhost"))


def test_the_scale_is_twice_the_hardest_first_probe_rounded_up():
    assert session_scale(np.array([0.03, 0.071])) == (0.0, 0.15)
    assert session_scale(np.array([0.4])) == (0.0, 1.0)
    assert session_scale(np.array([2.6, np.nan])) == (0.0, 7.0)
    assert session_scale(np.array([])) == (0.0, 1.0)


def test_the_scale_is_fixed_at_the_first_map(meshcat):
    view = SessionView(meshcat)
    points = box_cloud(300)
    view.show_raw_cloud(points)
    view.show_map(points, np.full(len(points), 0.05), np.array([0.05]), 1.0)
    assert view.scale == (0.0, 0.1)
    view.show_map(points, np.full(len(points), 0.5), np.array([0.05, 0.5]), 2.0)
    assert view.scale == (0.0, 0.1)
    assert meshcat.HasPath(f"{ROOT}/legend") and meshcat.HasPath(f"{ROOT}/raw_cloud")


class _CameraPose:
    """Stands in for Meshcat where only SetCameraPose is looked at."""

    def __init__(self) -> None:
        self.pose = None

    def SetObject(self, *args, **kwargs) -> None:
        pass

    def SetCameraPose(self, eye, target) -> None:
        self.pose = (np.asarray(eye, dtype=float), np.asarray(target, dtype=float))


def test_the_view_is_framed_on_the_object():
    """Every point of the object projects inside the view (75 deg vertical field of view, 16:10
    window) and the object spans at least half the view's height."""
    fake = _CameraPose()
    points = box_cloud()
    SessionView(fake).show_raw_cloud(points)
    eye, target = fake.pose
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0, 0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = points - eye
    depth = rel @ forward
    assert np.all(depth > 0)
    half_h = np.tan(VIEW_FOV_Y / 2)
    x = (rel @ right) / depth / (half_h * 1.6)
    y = (rel @ up) / depth / half_h
    assert np.all(np.abs(x) < 1) and np.all(np.abs(y) < 1)
    assert y.max() - y.min() > 1.0  # more than half of the height (which spans 2)


def _recording(snapshots: int) -> str:
    """The recorded page of a view with ``snapshots`` probes, each with a new map."""
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    view = SessionView(meshcat, recording=True)
    meshcat.StartRecording(set_visualizations_while_recording=True)
    points = box_cloud(4000)
    view.show_raw_cloud(points)
    for i in range(snapshots):
        view.show_probe(i, points[i], 0.5 * (i + 1))
        view.show_map(points, np.full(len(points), 0.01 * i), np.array([0.05]), 0.5 * (i + 1))
    meshcat.StopRecording()
    meshcat.PublishRecording()
    return meshcat.StaticHtml()


def test_a_recording_does_not_grow_with_the_map_snapshots():
    """18 more snapshots of a 5300-point map add less than one map's worth (~100 kB of point
    data); each adds only its probe sphere."""
    two, twenty = len(_recording(2)), len(_recording(20))
    assert twenty - two < 40_000, (two, twenty)


def _screenshot(html, png, profile, attempts: int = 3) -> None:
    """Chromium's headless screenshot of ``html`` after 3 s of virtual time (the recording loads
    in well under that). Software WebGL makes the real time per virtual second vary from run to
    run (2-150 s measured for 15 s of virtual time), and a run now and then never returns, so
    each attempt is cut at 120 s and tried again, up to ``attempts`` times."""
    command = [
        "chromium",
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        f"--user-data-dir={profile}",
        f"--screenshot={png}",
        "--window-size=1280,800",
        "--virtual-time-budget=3000",
        html.as_uri(),
    ]
    for _ in range(attempts):
        try:
            subprocess.run(command, check=True, capture_output=True, timeout=120)
            return
        except subprocess.TimeoutExpired:
            shutil.rmtree(profile, ignore_errors=True)
    pytest.fail(f"chromium did not write a screenshot in {attempts} attempts of 120 s")


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian's chromium is not installed")
def test_a_screenshot_of_the_recording_shows_the_object_large_and_the_legend(tmp_path):
    html = tmp_path / "meshcat.html"
    html.write_text(_recording(5))
    png = tmp_path / "shot.png"
    _screenshot(html, png, tmp_path / "profile")
    import matplotlib.image

    rgb = (matplotlib.image.imread(png)[:, :, :3] * 255).astype(int)
    height, width = rgb.shape[:2]
    # Map points are coloured, the background and the legend's panel grey: the object is
    # the saturated pixels left of the legend.
    saturated = rgb.max(axis=2) - rgb.min(axis=2) > 40
    rows, cols = np.nonzero(saturated[:, : int(0.65 * width)])
    assert len(rows) > 0.1 * height * width, len(rows)
    assert rows.max() - rows.min() > 0.5 * height and cols.max() - cols.min() > 0.35 * width
    # The legend: a light panel in the right third holding a column of colours.
    legend = rgb[:, int(0.65 * width) :]
    panel = (legend.min(axis=2) > 190).sum()
    bar_rows = np.nonzero(saturated[:, int(0.65 * width) :].sum(axis=1) > 20)[0]
    assert panel > 0.05 * legend[:, :, 0].size and bar_rows.max() - bar_rows.min() > 0.3 * height
