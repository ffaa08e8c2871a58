"""Unit-free coordinates for the planner's Gaussian processes.

Inputs: world-frame points (m) are centred on the raw cloud's bounding-box centre and
divided by its largest side, one isotropic factor so that an RBF length scale means the
same along x, y and z. Outputs: shifted by a mean and divided by a spread, fixed when a
layer's hyperparameters are learned, so a kernel's signal variance stays meaningful.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class InputScaler:
    """Maps p_W (m) to (p_W - centre) / extent; ``centre`` (3,) in m, ``extent`` in m."""

    centre: np.ndarray
    extent: float

    @classmethod
    def from_cloud(cls, cloud: np.ndarray, min_extent: float = 1e-3) -> InputScaler:
        """Bounding-box centre and largest side of an (n, 3) cloud (at least ``min_extent``)."""
        lo, hi = cloud.min(axis=0), cloud.max(axis=0)
        return cls(centre=(lo + hi) / 2.0, extent=max(float(np.max(hi - lo)), min_extent))

    def xyz(self, points: np.ndarray) -> np.ndarray:
        """Scale (m, 3) world points for GP2."""
        return (np.asarray(points, dtype=float) - self.centre) / self.extent

    def xy(self, points_xy: np.ndarray) -> np.ndarray:
        """Scale (m, 2) world xy for GP1."""
        return (np.asarray(points_xy, dtype=float) - self.centre[:2]) / self.extent


@dataclass(frozen=True)
class OutputScaler:
    """Maps a value v to (v - offset) / scale; the inverse maps predictions back."""

    offset: float
    scale: float

    @classmethod
    def from_values(cls, values: np.ndarray, min_scale: float, fallback: float) -> OutputScaler:
        """Mean and standard deviation of ``values``; ``fallback`` spread for < 2 values,
        at least ``min_scale`` otherwise."""
        values = np.asarray(values, dtype=float).reshape(-1)
        if values.size == 0:
            raise ValueError("cannot normalise an empty set of values")
        if values.size < 2:
            return cls(offset=float(values[0]), scale=fallback)
        return cls(offset=float(values.mean()), scale=max(float(values.std()), min_scale))

    def forward(self, values: np.ndarray) -> np.ndarray:
        return (np.asarray(values, dtype=float) - self.offset) / self.scale

    def mean_back(self, mean: np.ndarray) -> np.ndarray:
        return np.asarray(mean) * self.scale + self.offset

    def std_back(self, std: np.ndarray) -> np.ndarray:
        return np.asarray(std) * self.scale
