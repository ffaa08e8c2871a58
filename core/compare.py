"""``hardprobe compare``: which of two explored objects is harder, and by how much.

The statistic is the ratio of the median probed hardness (B over A) with a percentile bootstrap
interval: probes are resampled with replacement within each session, independently. Medians
resist the odd overload or seam probe; the interval says whether the difference is more than
probe-to-probe scatter. The GP maps' medians (over every point of each refined cloud) are
reported beside it as a second, model-based view.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hardprobe.map_ply import read_hardness_map_ply
from hardprobe.probing.records import usable
from hardprobe.session_files import read_probe_log


@dataclass(frozen=True)
class Comparison:
    """Result of comparing session B against session A (hardness in N/mm)."""

    name_a: str
    name_b: str
    probes_a: int
    probes_b: int
    median_a: float
    median_b: float
    ratio: float
    ratio_low: float
    ratio_high: float
    map_median_a: float
    map_median_b: float
    confidence: float

    @property
    def verdict(self) -> str:
        """One sentence: who is harder, by how much, and whether the interval excludes 1."""
        a, b = self.name_a, self.name_b
        pct = int(round(100 * self.confidence))
        if self.ratio_low > 1.0:
            harder, softer, factor = b, a, self.ratio
            low, high = self.ratio_low, self.ratio_high
        elif self.ratio_high < 1.0:
            harder, softer, factor = a, b, 1.0 / self.ratio
            low, high = 1.0 / self.ratio_high, 1.0 / self.ratio_low
        else:
            return (
                f"no clear difference: {b}/{a} median hardness ratio {self.ratio:.2f} "
                f"({pct} % interval {self.ratio_low:.2f}-{self.ratio_high:.2f} includes 1)"
            )
        return (
            f"{_label(harder)} is harder than {_label(softer)}: {factor:.2f}x the median "
            f"hardness ({pct} % bootstrap interval {low:.2f}-{high:.2f})"
        )


def _label(name: str) -> str:
    """'cooked_steak' -> 'cooked' when comparing the paper's steaks, else the name."""
    for word in ("cooked", "raw"):
        if name.startswith(word + "_"):
            return word
    return name


def session_hardness(directory: str | Path) -> tuple[str, np.ndarray, float]:
    """(object name, usable probe hardness values, median of the GP map) of a session folder."""
    directory = Path(directory)
    if not directory.is_dir():
        raise FileNotFoundError(f"{directory} is not a session folder")
    records = read_probe_log(directory / "probes.jsonl")
    values = np.array(
        [
            r["hardness_n_per_mm"]
            for r in records
            if usable(r["status"], r["contact_point"], r["hardness_n_per_mm"])
        ],
        dtype=float,
    )
    if len(values) < 3:
        raise ValueError(f"{directory}: fewer than 3 successful probes to compare")
    name = directory.name
    summary_path = directory / "summary.json"
    if summary_path.is_file():
        name = json.loads(summary_path.read_text()).get("object", name)
    map_median = math.nan
    ply = directory / "hardness_map.ply"
    if ply.is_file():
        map_median = float(np.median(read_hardness_map_ply(ply)["hardness"]))
    return name, values, map_median


def bootstrap_median_ratio(
    a: np.ndarray, b: np.ndarray, n_boot: int = 10_000, confidence: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """median(b) / median(a) and its percentile-bootstrap interval."""
    rng = np.random.default_rng(seed)
    boot_a = np.median(rng.choice(a, size=(n_boot, len(a)), replace=True), axis=1)
    boot_b = np.median(rng.choice(b, size=(n_boot, len(b)), replace=True), axis=1)
    ratios = boot_b / boot_a
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(ratios, [tail, 100 - tail])
    return float(np.median(b) / np.median(a)), float(low), float(high)


def compare_values(
    name_a: str,
    a: np.ndarray,
    name_b: str,
    b: np.ndarray,
    map_medians: tuple[float, float] = (math.nan, math.nan),
    confidence: float = 0.95,
    seed: int = 0,
) -> Comparison:
    """Compares the probe hardness values ``b`` of object B against ``a`` of A (N/mm);
    ``map_medians``: the two GP maps' medians, reported beside."""
    ratio, low, high = bootstrap_median_ratio(a, b, confidence=confidence, seed=seed)
    return Comparison(
        name_a,
        name_b,
        len(a),
        len(b),
        float(np.median(a)),
        float(np.median(b)),
        ratio,
        low,
        high,
        map_medians[0],
        map_medians[1],
        confidence,
    )


def compare_sessions(
    dir_a: str | Path, dir_b: str | Path, confidence: float = 0.95, seed: int = 0
) -> Comparison:
    """Compares two session folders (B against A)."""
    name_a, a, map_a = session_hardness(dir_a)
    name_b, b, map_b = session_hardness(dir_b)
    return compare_values(name_a, a, name_b, b, (map_a, map_b), confidence, seed)
