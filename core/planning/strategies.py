"""How the planner picks the next probe among a layer's eligible candidates.

- ``paper``: the largest posterior standard deviation (Algorithm 1's acquisition).
- ``random``: uniform over the eligible candidates, from the planner's seeded generator.
- ``grid``: farthest-point raster: the candidate farthest from every probe target so far
  (the first one nearest the candidates' centroid). Deterministic; over a layer's budget
  it spreads the same number of probes evenly over the same candidates.
- ``travel``: the standard deviation divided by ``1 + t / time_scale_s``, where t is the
  estimated time to move the stylus from the previous target (:class:`TravelModel`).
- ``lognormal``: in phase 2, the std of the hardness itself in N/mm, exp(mu + s^2/2)
  sqrt(exp(s^2) - 1) for GP2's ln k ~ N(mu, s^2): the paper's std of ln k treats a soft and a
  hard place alike, this one follows up where the hardness is high and uncertain.
- ``straddle``: in phase 2, the level-set rule of Gotovos et al. (IJCAI 2013),
  1.96 s - |mu - h| on ln k, with h halfway between the softest and hardest ln k probed:
  it probes where the map is unsure on which side of the boundary between the materials a
  point lies.
- ``ivr``: in phase 2, integrated variance reduction: the candidate whose probe would remove
  the most latent variance of ln k summed over a fixed subset of the cloud,
  sum_i cov(i, j)^2 / var(j) (its predictive variance, noise included). The subset is 64
  points spread evenly over the whole cloud by farthest-point sampling (the planner's
  ``INTEGRATION_POINTS``), unprobeable points (the rim, the edge bands, the sides) included:
  the map is wanted there too, and a probe next to them is what reduces their variance.

- ``hybrid``: in both phases, on GP2's posterior of ln k (in phase 1 at the
  cloud's top point nearest each E1 point; the first probe, before any hardness is known,
  is ``grid``'s, nearest the centroid): the std of ln k (space filling, the paper's phase-2
  rule) until the hardest probe reads ``HYBRID_CONTRAST``
  (a factor 1.5) above the median probe (the base material), then on every
  ``HYBRID_EVERY``-th probe the straddle rule with the level halfway between the base
  material and the hardest probe: half the probes keep filling space, half follow up the
  boundary of what reads harder than the base, e.g. around a probe that read much harder
  than its neighbours (a phantom's inclusion). Softer readings (free edges, seams) do not
  move the level. Its turn counts the answered targets, so a replay of the same results
  takes the same turns. Phase 1's probes still train GP1 (they are ``z-`` probes of E1);
  GP1's height std, which the camera cloud already makes nearly flat, put them in the four
  corners of E1 (BENCHMARKS.md section 6).
- ``hybrid_tivr``: ``hybrid_ivr`` with the straddle turns replaced by targeted variance
  reduction on the boundary (a SUR rule for level sets, after Picheny et al. 2010 and Bect et
  al. 2012): ``ivr``'s sum over the ``BOUNDARY_POINTS`` cloud points most likely to lie on the
  other side of the level than the map says, each weighted by that probability
  Phi(-|mu - h| / s). It probes where a reading resolves the most of the boundary around it
  (e.g. all sides of an inclusion after one hard probe), not only the single most uncertain
  boundary point.
- ``hybrid_ivr`` (the default): ``hybrid`` with ``ivr`` instead of the std on the
  space-filling turns (both phases). The std of ln k is largest at the rim of the
  candidates, where a pad's inclusions are not; ``ivr`` places the probes where they remove
  the most variance over the whole cloud (README, Benchmarks round 5, 5 seeds: the best
  material error on the phantom, the component and the real raster; worse than ``hybrid`` on
  the winding tube).

The other phase-2 rules (``lognormal``, ``straddle``, ``ivr``) take ``paper``'s choice in
phase 1, where the acquisition is GP1's height std.

Ties (scores within a relative 1e-9 of the best) go to the lowest candidate index, so the
choice does not depend on rounding. With no acquisition (a layer with no training data
has the same prior std everywhere), ``paper`` and ``travel`` take ``grid``'s choice.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.special import ndtr

STRATEGIES: tuple[str, ...] = (
    "paper",
    "random",
    "grid",
    "travel",
    "lognormal",
    "straddle",
    "ivr",
    "hybrid",
    "hybrid_ivr",
    "hybrid_tivr",
)

#: The strategy of a planner (and of ``hardprobe simulate``) that is not told one: the best
#: by the benchmark's material error (BENCHMARKS.md). ``paper`` is Algorithm 1's rule.
DEFAULT_STRATEGY = "hybrid_ivr"

#: Strategies whose phase-2 score needs GP2's mean and covariance, not only its std.
PHASE2_RULES: tuple[str, ...] = (
    "lognormal",
    "straddle",
    "ivr",
    "hybrid",
    "hybrid_ivr",
    "hybrid_tivr",
)

#: Strategies that also pick phase 1's probes by GP2's posterior (at the cloud's top point
#: nearest each E1 point), not by GP1's height std.
HARDNESS_PHASE1: tuple[str, ...] = ("hybrid", "hybrid_ivr", "hybrid_tivr")

#: Width (in std) of the straddle rule's confidence interval (Gotovos et al. 2013).
STRADDLE_BETA_SQRT = 1.96

#: Spread of ln k probed (largest - smallest) from which ``hybrid`` sees two materials: ln 1.5.
HYBRID_CONTRAST = float(np.log(1.5))

#: ``hybrid`` takes the straddle rule on every HYBRID_EVERY-th probe once it sees two materials.
HYBRID_EVERY = 2

#: Cloud points ``hybrid_tivr``'s boundary turns sum the variance reduction over.
BOUNDARY_POINTS = 64

#: Relative tolerance under which two scores count as tied.
TIE_RTOL = 1e-9


@dataclass(frozen=True)
class TravelModel:
    """Estimated time (s) for the stylus to go from one probe to the next.

    t = |p - p_prev| / speed + direction_change_s * [direction != previous direction]:
    straight-line tool travel at a nominal Cartesian speed (m/s) plus a fixed cost for
    re-orienting the stylus to another approach direction. A crude model of the UR5e
    moving slowly near the object; it only has to rank candidates.
    """

    speed: float = 0.05
    direction_change_s: float = 3.0
    time_scale_s: float = 5.0

    def __post_init__(self) -> None:
        for name in ("speed", "time_scale_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not self.direction_change_s >= 0.0:
            raise ValueError(f"direction_change_s must be >= 0, got {self.direction_change_s}")

    def times(
        self,
        p_prev: np.ndarray,
        direction_prev: str,
        points: np.ndarray,
        directions: np.ndarray,
    ) -> np.ndarray:
        """(m,) times (s) from (p_prev (3,), direction_prev) to (points (m, 3), directions (m,))."""
        distance = np.linalg.norm(np.asarray(points) - np.asarray(p_prev), axis=1)
        change = np.asarray(directions) != direction_prev
        return distance / self.speed + self.direction_change_s * change

    def discount(self, times: np.ndarray) -> np.ndarray:
        """Factor 1 / (1 + t / time_scale_s) that scales a candidate's std."""
        return 1.0 / (1.0 + np.asarray(times) / self.time_scale_s)


def first_max(scores: np.ndarray, eligible: np.ndarray) -> int:
    """Index of the largest eligible score; near-ties go to the lowest index."""
    masked = np.where(eligible, scores, -np.inf)
    best = masked.max()
    return int(np.flatnonzero(masked >= best - TIE_RTOL * abs(best))[0])


def farthest_point(positions: np.ndarray, eligible: np.ndarray, probed: np.ndarray) -> int:
    """Eligible candidate farthest from all ``probed`` (k, 3) points, or nearest the
    eligible candidates' centroid when nothing has been probed."""
    if probed.shape[0] == 0:
        centroid = positions[eligible].mean(axis=0)
        return first_max(-np.linalg.norm(positions - centroid, axis=1), eligible)
    return first_max(cKDTree(probed).query(positions)[0], eligible)


@dataclass(frozen=True)
class Posterior:
    """GP2's posterior at the candidates, for the phase-2 rules (natural-log units).

    Attributes:
        mean: (m,) mean of ln k (held to the probed range).
        std: (m,) predictive std of ln k (white noise included).
        level: the straddle rule's ln k level h.
        covariance: callable (rows, keep=True, columns=None) -> (len(rows), len(columns))
            latent covariance of ln k between cloud rows and the candidates ``columns`` (all m
            when None; ``keep=False``: do not replace the block the engine keeps up to date,
            the integration rows').
        integration_rows: candidates the ``ivr`` rule sums the variance over.
        base: median ln k probed (the base material), for ``hybrid``.
        high: largest ln k probed, for ``hybrid``.
        probes: targets answered so far (both phases), for ``hybrid``'s turn.
        cloud_mean, cloud_std: (n,) mean and predictive std of ln k at every cloud row (the
            rows ``covariance`` takes), for ``hybrid_tivr``; None when the candidates are the
            cloud (then ``mean`` and ``std``).
    """

    mean: np.ndarray
    std: np.ndarray
    level: float
    covariance: Callable[..., np.ndarray]
    integration_rows: np.ndarray
    base: float = 0.0
    high: float = 0.0
    probes: int = 0
    cloud_mean: np.ndarray | None = None
    cloud_std: np.ndarray | None = None


def variance_reduction(cov: np.ndarray, s: np.ndarray, weights: np.ndarray | None = None):
    """(m,) sum_i w_i cov(i, j)^2 / s_j^2: the latent variance at the rows of ``cov`` (r, m)
    that a probe at candidate j (predictive std s_j) removes, each row weighted by w_i."""
    sq = cov**2 if weights is None else weights[:, None] * cov**2
    return sq.sum(axis=0) / np.maximum(s**2, 1e-300)


def largest(values: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` largest ``values`` in increasing index order, ties to the lowest
    index: the set of the first k of a stable argsort of -values, by one O(n) partition."""
    k = min(k, values.size)
    if k == 0:
        return np.zeros(0, dtype=int)
    kth = np.partition(values, values.size - k)[values.size - k]
    above = np.flatnonzero(values > kth)
    ties = np.flatnonzero(values == kth)[: k - above.size]
    return np.sort(np.concatenate([above, ties]))


def boundary_score(
    posterior: Posterior, level: float, eligible: np.ndarray | None = None
) -> np.ndarray:
    """``hybrid_tivr``'s boundary turn: the variance reduction over the ``BOUNDARY_POINTS``
    cloud rows with the largest probability Phi(-|mu - h| / s) of lying on the other side of
    the level h than their mean, weighted by it. Only the ``eligible`` candidates (all when
    None) are scored, the others score -inf: their covariance block is not computed."""
    mu = posterior.mean if posterior.cloud_mean is None else posterior.cloud_mean
    s = posterior.std if posterior.cloud_std is None else posterior.cloud_std
    wrong = ndtr(-np.abs(mu - level) / np.maximum(s, 1e-12))
    rows = largest(wrong, BOUNDARY_POINTS)
    m = posterior.std.shape[0]
    columns = np.arange(m) if eligible is None else np.flatnonzero(eligible)
    cov = posterior.covariance(rows, keep=False, columns=columns)
    score = np.full(m, -np.inf)
    score[columns] = variance_reduction(cov, posterior.std[columns], wrong[rows])
    return score


def boundary_turn(posterior: Posterior | None) -> bool:
    """Whether a ``hybrid`` strategy's next probe is a boundary (straddle) turn: it has seen
    two materials (the hardest probe ``HYBRID_CONTRAST`` above the median) and it is the
    ``HYBRID_EVERY``-th answered target. The other turns fill space."""
    if posterior is None:
        return False
    turn = posterior.probes % HYBRID_EVERY == HYBRID_EVERY - 1
    return bool(posterior.high - posterior.base >= HYBRID_CONTRAST and turn)


def covering_lattice(xy: np.ndarray, radius: float, offsets: int = 6) -> np.ndarray:
    """(k, 2) rows of ``xy`` (m) forming a hexagonal lattice whose covering radius over the
    points is about ``radius`` (m): every point lies within ``radius`` of a lattice node.

    The lattice has spacing sqrt(3) ``radius`` (rows 1.5 ``radius`` apart), its rows along
    the points' major principal axis in x-y; of ``offsets`` x ``offsets`` shifts of it within
    one cell, the one whose Voronoi cells contain points in the fewest nodes is kept. Each
    kept node is replaced by the point nearest it, so the nodes are points that can be probed.
    A hexagonal lattice is the thinnest covering of the plane by discs: 2.6 ``radius``^2 of
    area a node, against about twice the nodes for farthest-point sampling to the same radius
    (measured on the phantom's top: 35 against 66 for 10 mm).
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if not radius > 0.0:
        raise ValueError(f"radius must be > 0 (m), got {radius}")
    if xy.shape[0] == 0:
        return xy.copy()
    centre = xy.mean(axis=0)
    q = xy - centre
    if xy.shape[0] >= 3:
        _, vectors = np.linalg.eigh(q.T @ q)
        q = q @ vectors[:, ::-1]
    a, h = np.sqrt(3.0) * radius, 1.5 * radius
    lo, hi = q.min(axis=0) - a, q.max(axis=0) + a
    best: tuple[int, np.ndarray] | None = None
    for ox in np.arange(offsets) / offsets * a:
        for oy in np.arange(offsets) / offsets * 2.0 * h:
            grid = np.array(
                [
                    [x, y]
                    for k, y in enumerate(np.arange(lo[1] + oy, hi[1], h))
                    for x in np.arange(lo[0] + ox + 0.5 * a * (k % 2), hi[0], a)
                ]
            )
            kept = np.unique(cKDTree(grid).query(q)[1])
            if best is None or kept.size < best[0]:
                best = (kept.size, grid[kept])
    rows = np.unique(cKDTree(q).query(best[1])[1])
    return xy[rows]


def lattice_pick(
    nodes: np.ndarray,
    radius: float,
    positions: np.ndarray,
    eligible: np.ndarray,
    probed: np.ndarray,
    score: np.ndarray | None = None,
) -> int | None:
    """The candidate for the next open node of a :func:`covering_lattice`, or None when every
    node is covered.

    A node is open while no probe target lies within ``radius / 2`` of it in x-y; its
    candidate is the ``eligible`` one (of the (m, 3) ``positions``, all pressed from above)
    nearest it in x-y. With a (m,) ``score`` (the space-filling rule's, larger is better) the
    next candidate is the best scored of the open nodes' candidates; without one, that of
    the open node farthest in x-y from every probe (nearest the nodes' centroid before any
    probe). On the phantom the ``ivr`` order found the deep inclusion within 5 mm in 8 of 10
    seeds against 4 of 10 farthest-first (issue 12 round 10). Ties go to the lowest index.
    """
    if nodes.shape[0] == 0 or not np.any(eligible):
        return None
    if probed.shape[0]:
        gap = cKDTree(probed[:, :2]).query(nodes)[0]
        open_ = gap > 0.5 * radius
        if not np.any(open_):
            return None
        if score is not None:
            rows = np.flatnonzero(eligible)
            nearest = rows[cKDTree(positions[rows, :2]).query(nodes[open_])[1]]
            mask = np.zeros(eligible.shape[0], dtype=bool)
            mask[nearest] = True
            return first_max(score, mask)
        node = nodes[first_max(gap, open_)]
    else:
        centred = -np.linalg.norm(nodes - nodes.mean(axis=0), axis=1)
        node = nodes[first_max(centred, np.ones(nodes.shape[0], dtype=bool))]
    return first_max(-np.linalg.norm(positions[:, :2] - node, axis=1), eligible)


def phase2_score(
    strategy: str, posterior: Posterior, eligible: np.ndarray | None = None
) -> np.ndarray:
    """(m,) score of a phase-2 rule (larger is better); a rule may leave candidates outside
    ``eligible`` (m,) bool unscored (-inf)."""
    mu, s = posterior.mean, posterior.std
    if strategy == "lognormal":
        return np.exp(mu + 0.5 * s**2) * np.sqrt(np.expm1(s**2))
    if strategy == "straddle":
        return STRADDLE_BETA_SQRT * s - np.abs(mu - posterior.level)
    if strategy in ("hybrid", "hybrid_ivr", "hybrid_tivr"):
        level = 0.5 * (posterior.base + posterior.high)
        if boundary_turn(posterior):
            if strategy == "hybrid_tivr":
                return boundary_score(posterior, level, eligible)
            return STRADDLE_BETA_SQRT * s - np.abs(mu - level)
        return s if strategy == "hybrid" else phase2_score("ivr", posterior)
    if strategy == "ivr":
        return variance_reduction(posterior.covariance(posterior.integration_rows), s)
    raise ValueError(f"{strategy!r} is not a phase-2 rule; expected one of {PHASE2_RULES}")


def pick(
    strategy: str,
    *,
    std: np.ndarray | None,
    posterior: Posterior | None = None,
    eligible: np.ndarray,
    positions: np.ndarray,
    directions: np.ndarray,
    probed: np.ndarray,
    previous: tuple[np.ndarray, str] | None,
    rng: np.random.Generator,
    travel: TravelModel,
) -> int:
    """Index of the next candidate.

    Args:
        strategy: one of ``STRATEGIES``.
        std: (m,) acquisition (posterior std) or None when the layer has no data.
        posterior: GP2's posterior in phase 2 (None in phase 1 or without data), for the
            phase-2 rules; without it they take ``paper``'s choice.
        eligible: (m,) bool, candidates that may be proposed (at least one True).
        positions: (m, 3) candidate points p_W (m).
        directions: (m,) probe direction of each candidate.
        probed: (k, 3) targets probed so far (m), for ``grid``.
        previous: (point, direction) of the last target, for ``travel``.
        rng: the planner's generator, for ``random``.
        travel: the travel-time model, for ``travel``.
    """
    if not np.any(eligible):
        raise ValueError("no eligible candidate to pick from")
    if strategy == "random":
        return int(rng.choice(np.flatnonzero(eligible)))
    if strategy == "grid" or std is None:
        return farthest_point(positions, eligible, probed)
    if strategy == "paper" or (strategy in PHASE2_RULES and posterior is None):
        return first_max(std, eligible)
    if strategy in PHASE2_RULES:
        return first_max(phase2_score(strategy, posterior, eligible), eligible)
    if strategy == "travel":
        if previous is None:
            return first_max(std, eligible)
        times = travel.times(previous[0], previous[1], positions, directions)
        return first_max(std * travel.discount(times), eligible)
    raise ValueError(f"unknown strategy {strategy!r}; expected one of {', '.join(STRATEGIES)}")
