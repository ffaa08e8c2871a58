"""The raw object cloud T0 as the session sees it: one rendered, noisy depth frame, segmented.

The station (default scenario, the object at the table centre, camera noise seeded by
``seed``) and :class:`~hardprobe.systems.object_cloud_camera.ObjectCloudCamera` run for a
few milliseconds, exactly as in a session
(:func:`hardprobe.station.capture.capture_object_cloud`). The cloud is cached under
``cache_dir`` keyed by object file contents, seed and the scenario.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hardprobe.catalogue import resolve_object

#: Simulated time after which the camera system has captured T0 (s).
CAPTURE_TIME = 0.015


@dataclass(frozen=True)
class RawCloud:
    """T0: (n, 3) points p_W (m) and (n, 3) outward unit normals."""

    points: np.ndarray
    normals: np.ndarray


def scenario_yaml(name: str, seed: int) -> str:
    """The default scenario with the object and the camera-noise seed set."""
    _, path = resolve_object(name)
    return (
        f"object: {{name: {json.dumps(str(path))}}}\n"
        f"depth_noise: {{enabled: true, seed: {int(seed)}}}"
    )


def capture_cloud(name: str, seed: int, cache_dir: Path | None = None) -> RawCloud:
    """Renders one depth frame of the object and segments T0 (cached)."""
    _, path = resolve_object(name)
    data = scenario_yaml(name, seed)
    key = hashlib.sha256((hashlib.sha256(path.read_bytes()).hexdigest() + data).encode())
    cache = None
    if cache_dir is not None:
        cache = Path(cache_dir) / f"cloud_{path.stem}_seed{seed}_{key.hexdigest()[:16]}.npz"
        if cache.is_file():
            stored = np.load(cache, allow_pickle=False)
            return RawCloud(stored["points"], stored["normals"])
    cloud = _render(data)
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        np.savez(cache, points=cloud.points, normals=cloud.normals)
    return cloud


def _render(data: str) -> RawCloud:
    from hardprobe.perception import SegmentationConfig
    from hardprobe.station import load_scenario
    from hardprobe.station.capture import capture_object_cloud

    scenario = load_scenario(data=data)
    config = SegmentationConfig(camera_position=scenario.camera_position())
    cloud = capture_object_cloud(scenario, config, until=CAPTURE_TIME)
    return RawCloud(np.asarray(cloud.points, float), np.asarray(cloud.normals, float))
