"""Accuracy, consistency and association metrics of a run against its ground truth.

- ATE: RMSE of the estimated positions against the true ones, unaligned (the start pose is
  known, so no alignment is owed) and after the least-squares SE(2) alignment (Umeyama
  1991, without scale: the alignment minimising Σ‖R pᵢ + t - qᵢ‖²).
- Map RMSE over matched landmarks, unaligned and SE(2)-aligned on the map itself. An
  estimated landmark is matched to the majority true id of the observations associated with
  it (each true landmark keeps the estimate with most votes); without ids, by the
  minimum-distance assignment (Hungarian, scipy) gated at half the smallest true
  inter-landmark spacing, beyond which a match would be ambiguous.
- Association errors: associated observations whose landmark's majority id is another one.
- Pose NEES eᵀ P⁻¹ e with e = (Δx, Δy, wrapped Δθ), over the steps whose P has full
  numerical rank (:data:`NEES_CONDITION`); rank-deficient steps are skipped.

Every metric that does not apply (no ground truth, no map, no covariance) is ``None``.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np
from scipy.optimize import linear_sum_assignment

from . import _core
from .errors import InputError

Array = np.ndarray


@dataclass(frozen=True)
class Metric:
    """One metric of a run: a key of summary.json, a sweep row column and a table column."""

    key: str
    unit: str
    description: str
    arrow: str  # the column type of results.parquet: "double" or "int64"
    column: str | None = None  # header in the `ramf run` table; None: not shown there
    fmt: str = "{:.3f}"  # its format there
    report: str | None = None  # label in the `ramf report` tables; None: not shown there


METRICS: tuple[Metric, ...] = (
    Metric("ate_rmse_m", "m", "position RMSE, no alignment (the first pose is known)",
           "double", "ATE m", report="ATE [m]"),
    Metric("ate_rmse_aligned_m", "m", "position RMSE after the best SE(2) alignment",
           "double", "ATE al. m", report="ATE aligned [m]"),
    Metric("heading_rmse_deg", "deg", "heading RMSE", "double", "head. deg", "{:.2f}",
           report="heading [°]"),
    Metric("map_rmse_m", "m", "matched landmarks' position RMSE, no alignment", "double",
           "map m"),
    Metric("map_rmse_aligned_m", "m", "matched landmarks' RMSE after the map's best SE(2) "
           "alignment", "double", "map al. m", report="map aligned [m]"),
    Metric("landmarks_estimated", "", "landmarks in the final map", "int64", "lm est", "{:d}"),
    Metric("landmarks_matched", "", "estimated landmarks matched to a true one", "int64",
           "lm match", "{:d}"),
    Metric("landmarks_spurious", "", "estimated landmarks with no true one behind them "
           "(neither matched nor a duplicate)", "int64",
           report="spurious lm"),
    Metric("association_errors", "", "observations assigned to a wrong landmark", "int64",
           "assoc err", "{:d}", report="assoc. errors"),
    Metric("association_precision", "", "readings associated rightly / readings associated",
           "double", report="assoc. precision"),
    Metric("association_recall", "", "readings associated rightly / readings with a true id",
           "double", report="assoc. recall"),
    Metric("landmarks_duplicate", "", "final-map landmarks beyond the first of one true "
           "landmark", "int64", report="duplicate lm"),
    Metric("landmarks_resolvable", "", "groups of true landmarks the sensor can tell apart "
           "(resolvable_groups)", "int64"),
    Metric("association_precision_resolvable", "", "association_precision with the true "
           "landmarks of one resolvable group counted as one", "double"),
    Metric("association_recall_resolvable", "", "association_recall, resolvable groups as "
           "one landmark", "double"),
    Metric("landmarks_duplicate_resolvable", "", "landmarks_duplicate, resolvable groups as "
           "one landmark", "int64"),
    Metric("nees_pose_mean", "", "mean pose NEES (3 dof)", "double", "NEES mean", "{:.3g}",
           report="NEES mean"),
    Metric("nees_pose_median", "", "median pose NEES (3 dof)", "double", "NEES med", "{:.3g}"),
    Metric("runtime_s", "s", "wall time of all steps", "double"),
    Metric("step_mean_us", "µs", "mean wall time of a step", "double", "step µs", "{:.1f}",
           report="µs/step"),
)  # fmt: skip
"""Every metric :func:`evaluate` returns, in the order of the tables: the one list that
summary.json, the stdout table, the sweep rows and the report read."""


def wrap_angle(a: Array) -> Array:
    """Wraps angles to (-π, π]."""
    w = np.mod(a, 2 * np.pi)
    return np.where(w > np.pi, w - 2 * np.pi, w)


def align_se2(source: Array, target: Array) -> tuple[Array, Array]:
    """(R, t) minimising Σ‖R sᵢ + t - tᵢ‖² over rotations R and translations t (Umeyama)."""
    source, target = np.asarray(source, float), np.asarray(target, float)
    if len(source) < 2:
        return np.eye(2), (target.mean(0) - source.mean(0)) if len(source) else np.zeros(2)
    mu_s, mu_t = source.mean(0), target.mean(0)
    cov = (target - mu_t).T @ (source - mu_s)
    u, _, vt = np.linalg.svd(cov)
    d = np.diag([1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
    rotation = u @ d @ vt
    return rotation, mu_t - rotation @ mu_s


def rmse(a: Array, b: Array) -> float:
    """sqrt(mean ‖aᵢ - bᵢ‖²)."""
    return float(np.sqrt(np.mean(np.sum((np.asarray(a) - np.asarray(b)) ** 2, axis=1))))


def aligned_rmse(estimate: Array, truth: Array) -> float:
    """RMSE after the best SE(2) alignment of ``estimate`` onto ``truth``."""
    rotation, t = align_se2(estimate, truth)
    return rmse(estimate @ rotation.T + t, truth)


NEES_CONDITION = 1e9
"""A pose covariance whose eigenvalues span more than this ratio counts as rank-deficient
for the NEES. An exactly singular P (after a first step from P₀ = 0 with two-channel
motion noise, or particles collapsed onto two or three distinct poses) comes out of
float64 arithmetic with a smallest eigenvalue of round-off size, n ε λmax ≈ 7e-16 λmax
per operation and more after thousands of propagations; e P⁻¹ e then measures the
round-off (1e8-1e20 was reported). numpy's rank tolerance (n ε, a ratio of 1.5e15) still
lets such steps through on Sim II's FastSLAM 1.0 (mean 8.7e17); 1e12 and 1e9 give the
same values there and on MR.CLAM robot 1, and 1e9 leaves six more orders of margin."""


def pose_nees(poses: Array, covs: Array, truth: Array) -> Array:
    """NEES eᵀ P⁻¹ e of each pose whose covariance has full numerical rank (eigenvalues
    within :data:`NEES_CONDITION` of the largest, all positive, none NaN); other steps are skipped,
    so a rank-deficient P never yields a huge or negative NEES."""
    e = poses - truth
    e[:, 2] = wrap_angle(e[:, 2])
    out = []
    for ek, pk in zip(e, covs, strict=True):
        if not np.isfinite(pk).all():
            continue
        values, vectors = np.linalg.eigh(0.5 * (pk + pk.T))
        if not values[-1] > 0 or values[0] <= values[-1] / NEES_CONDITION:
            continue
        z = vectors.T @ ek
        out.append(float(np.sum(z * z / values)))
    return np.asarray(out)


class Labelled(Protocol):
    """What the association scores read: the readings (step, range, bearing, true id)."""

    @property
    def observations(self) -> Array: ...


class _Readings(NamedTuple):
    """Readings relabelled (the resolvable groups as true ids), for the same scores."""

    observations: Array


def majority_ids(result: _core.RunResult, scenario: Labelled) -> dict[int, int]:
    """For each estimated landmark id, the most frequent true id among its observations."""
    truth_ids = scenario.observations[:, 3].astype(np.int64)
    votes: dict[int, Counter[int]] = {}
    for est, true in zip(result.associations, truth_ids, strict=True):
        if est >= 0 and true >= 0:
            votes.setdefault(int(est), Counter())[int(true)] += 1
    # Ties go to the smaller true id, so the result does not depend on dict order.
    return {est: min(c.items(), key=lambda kv: (-kv[1], kv[0]))[0] for est, c in votes.items()}


def match_landmarks(result: _core.RunResult, scenario: _core.Scenario) -> list[tuple[int, int]]:
    """Pairs (row in result.landmark_means, row in scenario.landmarks), one-to-one."""
    ids = result.landmark_ids
    truth = scenario.landmarks
    if len(ids) == 0 or len(truth) == 0:
        return []
    majority = majority_ids(result, scenario)
    if majority:
        row_of = {int(i): r for r, i in enumerate(ids)}
        votes = Counter(int(a) for a in result.associations if a >= 0)
        best: dict[int, int] = {}
        for est, true in majority.items():
            if est not in row_of:
                continue
            if true not in best or (votes[est], -est) > (votes[best[true]], -best[true]):
                best[true] = est
        return sorted((row_of[est], true) for true, est in best.items())
    means = result.landmark_means
    d = np.linalg.norm(means[:, None, :] - truth[None, :, :], axis=2)
    gate = gate_distance(truth)
    rows, cols = linear_sum_assignment(np.where(d <= gate, d, 1e9))
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if d[r, c] <= gate]


def gate_distance(truth: Array) -> float:
    """Half the smallest distance between two true landmarks (infinite for one landmark)."""
    if len(truth) < 2:
        return float("inf")
    d = np.linalg.norm(truth[:, None, :] - truth[None, :, :], axis=2)
    d[np.diag_indices_from(d)] = np.inf
    return 0.5 * float(d.min())


def association_errors(result: _core.RunResult, scenario: _core.Scenario) -> int | None:
    """Observations assigned to a landmark whose majority true id is another one."""
    truth_ids = scenario.observations[:, 3].astype(np.int64)
    used = (result.associations >= 0) & (truth_ids >= 0)
    if not used.any():
        return None
    majority = majority_ids(result, scenario)
    return int(
        sum(
            majority[int(est)] != int(true)
            for est, true in zip(result.associations[used], truth_ids[used], strict=True)
        )
    )


def association_quality(
    result: _core.RunResult, scenario: Labelled
) -> tuple[float | None, float | None, int | None]:
    """Per reading, against the true ids (None without them): precision = the readings
    associated to a landmark whose majority id is theirs, over the readings associated;
    recall = the same, over the readings with a true id; and the duplicates, the final
    map's landmarks beyond the first that share a majority id (two estimates of one true
    landmark)."""
    truth_ids = scenario.observations[:, 3].astype(np.int64)
    labelled = truth_ids >= 0
    if not labelled.any():
        return None, None, None
    majority = majority_ids(result, scenario)
    used = (result.associations >= 0) & labelled
    correct = sum(
        majority[int(est)] == int(true)
        for est, true in zip(result.associations[used], truth_ids[used], strict=True)
    )
    precision = correct / int(used.sum()) if used.any() else None
    owners = Counter(majority[int(i)] for i in result.landmark_ids if int(i) in majority)
    duplicates = sum(n - 1 for n in owners.values())
    return precision, correct / int(labelled.sum()), duplicates


RESOLUTION_SIGMAS = 3.03
"""Two true landmarks closer than this many σ_pos are one resolvable landmark: √χ²₂(0.99),
so one reading's 99% region at the typical range covers both."""


def resolvable_groups(scenario: _core.Scenario) -> Array:
    """For each true landmark, the index of its resolvable group: single-linkage clusters of
    landmarks closer than RESOLUTION_SIGMAS · σ_pos, where σ_pos = √(σ_r² + (r̄ σ_b)²) is a
    reading's position spread at the median range r̄ of the scenario's readings."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    truth = scenario.landmarks
    if len(truth) < 2 or len(scenario.observations) == 0:
        return np.arange(len(truth))
    sensor = scenario.sensor
    r = float(np.median(scenario.observations[:, 1]))
    sigma = math.hypot(sensor.sigma_range, r * sensor.sigma_bearing)
    # Single linkage at a threshold is the components of the graph of pairs within it
    # (a k-d tree's pairs: O(n log n), where a dendrogram's distances are O(n²)).
    pairs = cKDTree(truth).query_pairs(RESOLUTION_SIGMAS * sigma, output_type="ndarray")
    n = len(truth)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def _resolvable_scores(
    result: _core.RunResult, scenario: _core.Scenario
) -> tuple[int | None, float | None, float | None, int | None]:
    """(groups, precision, recall, duplicates) with each resolvable group as one landmark."""
    if len(scenario.landmarks) == 0:
        return None, None, None, None
    groups = resolvable_groups(scenario)
    ids = scenario.observations[:, 3].astype(np.int64)
    known = (ids >= 0) & (ids < len(groups))
    labels = np.where(known, groups[np.clip(ids, 0, len(groups) - 1)], -1)
    grouped = _Readings(np.column_stack([scenario.observations[:, :3], labels]))
    return (int(groups.max()) + 1, *association_quality(result, grouped))


def _finite_or_none(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)


def reference_ate(poses: Array, times: Array, reference: Array) -> float | None:
    """Aligned ATE against a position reference (t, x, y) such as GPS: the estimated
    positions interpolated at the reference times inside the run, SE(2)-aligned onto it."""
    inside = (reference[:, 0] >= times[0]) & (reference[:, 0] <= times[-1])
    ref = reference[inside]
    if len(ref) < 2:
        return None
    at = np.column_stack(
        [np.interp(ref[:, 0], times, poses[:, 0]), np.interp(ref[:, 0], times, poses[:, 1])]
    )
    return aligned_rmse(at, ref[:, 1:3])


def evaluate(
    result: _core.RunResult,
    scenario: _core.Scenario,
    *,
    times: Array | None = None,
    reference: Array | None = None,
) -> dict[str, Any]:
    """The metrics of one run, with the keys of summary.json (INTERFACE.md): one per
    entry of :data:`METRICS`, None where it does not apply.

    Without true poses, a position ``reference`` (rows t, x, y, e.g. GPS) with the
    estimates' ``times`` gives ``ate_rmse_aligned_m`` (:func:`reference_ate`); the
    reference's frame is arbitrary, so the unaligned ATE stays None.
    """
    if isinstance(result, _core.Scenario) or isinstance(scenario, _core.RunResult):
        raise InputError(
            "evaluate(result, scenario): expected a run's result and the Scenario it ran "
            f"on, got {type(result).__name__} and {type(scenario).__name__}"
        )
    truth = scenario.true_poses
    poses = result.poses
    readings, associations = len(scenario.observations), len(result.associations)
    if len(truth) not in (1, len(poses)) or associations != readings:
        raise InputError(
            f"evaluate: the result has {len(poses)} poses and {associations} associations, "
            f"the scenario {len(truth)} true poses and {readings} observations: evaluate a "
            "run against the scenario it ran on"
        )
    has_truth = len(truth) == len(poses)
    out: dict[str, Any] = dict.fromkeys(m.key for m in METRICS)
    if has_truth:
        out["ate_rmse_m"] = rmse(poses[:, :2], truth[:, :2])
        out["ate_rmse_aligned_m"] = aligned_rmse(poses[:, :2], truth[:, :2])
        dtheta = wrap_angle(poses[:, 2] - truth[:, 2])
        out["heading_rmse_deg"] = float(np.degrees(np.sqrt(np.mean(dtheta**2))))
    elif reference is not None and times is not None:
        out["ate_rmse_aligned_m"] = reference_ate(poses, times, reference)

    estimated = len(result.landmark_ids)
    pairs = match_landmarks(result, scenario) if estimated else []
    if pairs:
        est = result.landmark_means[[r for r, _ in pairs]]
        true = scenario.landmarks[[c for _, c in pairs]]
        out["map_rmse_m"] = rmse(est, true)
        out["map_rmse_aligned_m"] = aligned_rmse(est, true) if len(pairs) >= 2 else None
    out["landmarks_estimated"] = estimated
    out["landmarks_matched"] = len(pairs) if estimated else 0
    out["association_errors"] = association_errors(result, scenario)
    (
        out["association_precision"],
        out["association_recall"],
        out["landmarks_duplicate"],
    ) = association_quality(result, scenario)
    (
        out["landmarks_resolvable"],
        out["association_precision_resolvable"],
        out["association_recall_resolvable"],
        out["landmarks_duplicate_resolvable"],
    ) = _resolvable_scores(result, scenario)
    # Spurious: no true landmark behind it; a duplicate has one, so it is not counted twice.
    unmatched = estimated - out["landmarks_matched"]
    out["landmarks_spurious"] = (
        unmatched - (out["landmarks_duplicate"] or 0) if len(scenario.landmarks) else None
    )

    nees = pose_nees(poses, result.pose_covs, truth) if has_truth else np.empty(0)
    out["nees_pose_mean"] = _finite_or_none(float(nees.mean())) if nees.size else None
    out["nees_pose_median"] = _finite_or_none(float(np.median(nees))) if nees.size else None

    seconds = result.step_seconds
    out["runtime_s"] = float(seconds.sum())
    out["step_mean_us"] = float(seconds.mean() * 1e6) if seconds.size else None
    return out


def landmarks_observed(scenario: _core.Scenario) -> int | None:
    """How many distinct true landmarks the scans saw (None without ids)."""
    ids = scenario.observations[:, 3]
    return int(np.unique(ids[ids >= 0]).size) if (ids >= 0).any() else None
