"""The planner's output: the 4D point set T2 and hardness over the refined cloud."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HardnessMap:
    """Algorithm 1's result plus the model's prediction everywhere (world frame W).

    Attributes:
        t2: (k, 4) the probes that gave a hardness: contact point x, y, z (m) and
            hardness (N/mm), in probe order.
        t2_phase: (k,) the layer (1 or 2) each row of ``t2`` came from.
        points: (N, 3) the refined cloud (m): the raw cloud with probed coordinates
            replaced and, unless disabled, unprobed top-surface heights taken from GP1,
            followed by the phase-1 contact points (GP1 extends the raw cloud).
        hardness: (N,) predicted hardness at ``points`` (N/mm): the lognormal median
            exp(mu) of GP2's log-hardness (of the two-material map's with the planner's
            ``hardness_map_model="two_material"`` when it applies); NaN before any hardness
            is known.
        hardness_std: (N,) the lognormal std (N/mm); NaN likewise.
        explored: (N,) True where the point was touched by a probe.
    """

    t2: np.ndarray
    t2_phase: np.ndarray
    points: np.ndarray
    hardness: np.ndarray
    hardness_std: np.ndarray
    explored: np.ndarray

    def __post_init__(self) -> None:
        n = self.points.shape[0]
        if self.points.shape != (n, 3) or self.t2.ndim != 2 or self.t2.shape[1] != 4:
            raise ValueError(f"bad shapes: points {self.points.shape}, t2 {self.t2.shape}")
        for name in ("hardness", "hardness_std", "explored"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"{name} must have shape ({n},), got {getattr(self, name).shape}")
        if self.t2_phase.shape != (self.t2.shape[0],):
            raise ValueError(f"t2_phase must have shape ({self.t2.shape[0]},)")
