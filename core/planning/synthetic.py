"""A synthetic object with a known surface and hardness field, for tests and benchmarks.

A box-ish steak on the table (world frame W, table top z = 0, m): a ``length`` x ``width``
footprint centred at the origin, flat side walls and a domed top
z = height + dome * (1 - (2x/L)^2) (1 - (2y/W)^2). Its hardness (N/mm) changes smoothly
from ``soft`` at -x to ``hard`` at +x over ``transition`` (m): two regions, as a steak
half-cooked. :meth:`SyntheticSteak.sample` imitates a camera above the table (noisy top,
sparser sides); :meth:`SyntheticSteak.answer` is an ideal probe.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hardprobe.frames import direction_vector
from hardprobe.probing.records import ProbeResult, ProbeTarget


@dataclass(frozen=True)
class SyntheticSteak:
    """Geometry (m) and hardness field (N/mm) of the synthetic object."""

    length: float = 0.12
    width: float = 0.08
    height: float = 0.03
    dome: float = 0.005
    soft: float = 0.05
    hard: float = 0.3
    transition: float = 0.01

    def top_z(self, xy: np.ndarray) -> np.ndarray:
        """True top-surface height (m) at (m, 2) points inside the footprint."""
        xy = np.asarray(xy, dtype=float)
        u = np.clip(2.0 * xy[:, 0] / self.length, -1.0, 1.0)
        v = np.clip(2.0 * xy[:, 1] / self.width, -1.0, 1.0)
        return self.height + self.dome * (1.0 - u**2) * (1.0 - v**2)

    def hardness(self, points: np.ndarray) -> np.ndarray:
        """True hardness (N/mm) at (m, 3) points: a sigmoid in x from soft to hard."""
        x = np.asarray(points, dtype=float)[:, 0]
        return self.soft + (self.hard - self.soft) / (1.0 + np.exp(-x / self.transition))

    def sample(
        self, n: int, noise: float = 0.002, side_fraction: float = 0.3, seed: int = 0
    ) -> np.ndarray:
        """(n, 3) camera-like cloud: uniform top and side points plus Gaussian noise (m)."""
        rng = np.random.default_rng(seed)
        n_side = int(round(side_fraction * n))
        n_top = n - n_side
        top_xy = rng.uniform(
            [-self.length / 2, -self.width / 2], [self.length / 2, self.width / 2], (n_top, 2)
        )
        top = np.column_stack([top_xy, self.top_z(top_xy)])
        perimeter = 2.0 * (self.length + self.width)
        s = rng.uniform(0.0, perimeter, n_side)
        side_xy = np.empty((n_side, 2))
        half_l, half_w = self.length / 2, self.width / 2
        for lo, hi, fn in (
            (0.0, self.length, lambda t: np.column_stack([t - half_l, np.full_like(t, -half_w)])),
            (
                self.length,
                self.length + self.width,
                lambda t: np.column_stack([np.full_like(t, half_l), t - half_w]),
            ),
            (
                self.length + self.width,
                2 * self.length + self.width,
                lambda t: np.column_stack([half_l - t, np.full_like(t, half_w)]),
            ),
            (
                2 * self.length + self.width,
                perimeter,
                lambda t: np.column_stack([np.full_like(t, -half_l), half_w - t]),
            ),
        ):
            rows = (s >= lo) & (s < hi)
            side_xy[rows] = fn(s[rows] - lo)
        side_z = rng.uniform(0.0, 1.0, n_side) * self.top_z(side_xy)
        cloud = np.concatenate([top, np.column_stack([side_xy, side_z])])
        return cloud + rng.normal(0.0, noise, cloud.shape)

    def contact(self, target: ProbeTarget) -> np.ndarray | None:
        """Where an ideal probe along the target's direction meets the surface (m), or None
        when the probe's line misses the object."""
        p = np.array(target.point, dtype=float)
        half = np.array([self.length / 2, self.width / 2])
        if target.direction == "z-":
            if np.any(np.abs(p[:2]) > half):
                return None
            return np.array([p[0], p[1], self.top_z(p[None, :2])[0]])
        d = direction_vector(target.direction)
        axis = int(np.argmax(np.abs(d)))
        other = 1 - axis
        if abs(p[other]) > half[other] or not 0.0 <= p[2] <= self.top_z(p[None, :2])[0]:
            return None
        p[axis] = -np.sign(d[axis]) * half[axis]
        return p

    def answer(self, target: ProbeTarget, noise: float = 0.05, seed: int = 0) -> ProbeResult:
        """An ideal probe's result with multiplicative hardness noise (relative std);
        ``no_contact`` when the probe misses the object."""
        contact = self.contact(target)
        if contact is None:
            return ProbeResult(target=target, status="no_contact")
        rng = np.random.default_rng([seed, target.index])
        k = float(self.hardness(contact[None])[0] * np.exp(noise * rng.normal()))
        return ProbeResult(target=target, status="ok", contact_point=contact, hardness_n_per_mm=k)


def run_session(
    planner, steak: SyntheticSteak, noise: float = 0.05, seed: int = 0
) -> list[ProbeTarget]:
    """Answer every target of ``planner`` with ``steak``'s ideal probe; returns the targets."""
    targets = []
    while (target := planner.next_target()) is not None:
        targets.append(target)
        planner.add_measurement(steak.answer(target, noise=noise, seed=seed))
    return targets
