"""The smoothing reference (``gtsam``): batch Levenberg-Marquardt over every pose and landmark.

The accuracy yardstick for the filters: the maximum a posteriori trajectory and map given
all the data at once, with the filters' own noise models and given associations.

- Poses x₀ … x_T (``gtsam.Pose2``) and landmarks l_j (``Point2``).
- A prior on x₀ at the known start pose (σ 1e-6: the filters start with P₀ = 0).
- One ``BetweenFactorPose2`` per control: every motion model here is SE(2)-equivariant, so
  the relative motion is Δ = f(0, u) and its covariance J_u M J_uᵀ at the identity, turned
  into the frame of the end pose (GTSAM perturbs Δ on the right), plus 0.1% of its own
  variance on the diagonal (:data:`REGULARIZER`), because a model with two noise channels
  (unicycle, paper step) leaves that covariance singular.
- One ``BearingRangeFactor2D`` per associated observation, σ_r and σ_b (with the beam
  quantization res²/12 added to σ_b², as the filters do), under a Huber kernel
  (:data:`HUBER`) by default: real bearings are heavy-tailed (MR.CLAM's robust spread is
  0.3-1.1° against a 2.5° standard deviation), and on MR.CLAM robots 4 and 5 the
  least-squares solution lost to filters (docs/datasets.md). A mounted sensor (its
  ``offset``) reads from its own pose s_k, held at x_k ⊕ offset by a ``BetweenFactorPose2``
  of σ 1e-4 (m, rad).
- Associations: the observations' true ids (known correspondences), or another
  estimator's (``associations``: a landmark number per observation, -1 for none).
- Initial values: EKF-SLAM's path (known correspondences) or dead reckoning, and each
  landmark where its first sighting from there puts it.

Marginal covariances (``gtsam.Marginals``) give the pose covariances for NEES.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _core
from .errors import InputError
from .runner import run

REGULARIZER = 1e-3
"""Each motion covariance gets this fraction of its own translation and rotation variance
added (isotropically in x, y), so that the channels a model leaves noise-free stay
well-conditioned: a lateral σ 3% of the step's positional σ (1e-2 let LM stop in a
local minimum on one of six paper seeds; 1e-3 converged on all six)."""

HUBER = 1.345
"""The Huber kernel's threshold on a factor's whitened residual norm (an outlier weighs
linearly): Huber's 95%-efficiency tuning in one dimension. GTSAM reweights a bearing-range
factor by the norm of its 2-D residual, where a Gaussian reading keeps full weight with
probability 1 - exp(-k²/2) = 60 %; the 2-D analogue of the 1-D tuning, 1.856
(:data:`ramf.HUBER_THRESHOLD_2D`), measured no better (docs/datasets.md)."""

INSTALL_HINT = "the gtsam reference needs GTSAM: pip install 'gtsam>=4.2' (the extra ramf[gtsam])"


def available() -> bool:
    """Whether GTSAM can be imported."""
    try:
        import gtsam  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass
class SmoothingResult:
    """A smoothed run, with the attributes of :class:`ramf.RunResult` that metrics read."""

    poses: np.ndarray
    pose_covs: np.ndarray
    landmark_ids: np.ndarray
    landmark_means: np.ndarray
    landmark_covs: np.ndarray
    associations: np.ndarray
    step_seconds: np.ndarray
    estimator: str = "gtsam"
    diagnostics: dict[str, Any] = field(default_factory=dict)


def smooth(
    scenario: _core.Scenario,
    *,
    associations: np.ndarray | None = None,
    initial_poses: np.ndarray | None = None,
    max_iterations: int = 100,
    marginals: bool = True,
    robust: bool = True,
    huber_threshold: float = HUBER,
) -> SmoothingResult:
    """The smoothing reference on ``scenario`` (see the module docs).

    Args:
        associations: a landmark number per observation row (-1: unassociated); default
            the observations' true ids (clutter, -1, left out), which the scenario must
            then have.
        initial_poses: (T+1, 3) poses to start from; default EKF-SLAM's estimate with
            known correspondences when the associations are the true ids, else dead
            reckoning. (From dead reckoning LM stops in a local minimum on MR.CLAM: final
            error 3.6e4 against 876 from EKF-SLAM's path, docs/datasets.md.)
        max_iterations: Levenberg-Marquardt iterations at most.
        marginals: compute pose and landmark covariances (the NEES needs them).
        robust: the measurements under a Huber kernel; False for plain least squares.
            Either way the diagnostics' ``chi2`` is the Gaussian one (the squared whitened
            residuals at the solution), beside its ``dof``.
        huber_threshold: the kernel's threshold on a reading's whitened residual norm
            (default :data:`HUBER`; :data:`ramf.HUBER_THRESHOLD_2D` is its 2-D analogue);
            positive and finite. Ignored when ``robust`` is False.
    """
    if not (math.isfinite(huber_threshold) and huber_threshold > 0):
        raise InputError(f"huber_threshold must be positive and finite, got {huber_threshold}")
    try:
        import gtsam
    except ImportError:
        raise InputError(INSTALL_HINT) from None
    X, L, S = gtsam.symbol_shorthand.X, gtsam.symbol_shorthand.L, gtsam.symbol_shorthand.S
    started = time.perf_counter()
    motion, sensor = scenario.motion, scenario.sensor
    if not (sensor.sigma_range > 0 and sensor.sigma_bearing > 0):
        raise InputError(
            "the gtsam reference weighs readings by their noise: sigma_range and "
            f"sigma_bearing must be > 0 (got {sensor.sigma_range}, {sensor.sigma_bearing})"
        )
    observations = scenario.observations
    labels = observations[:, 3].astype(int) if associations is None else np.asarray(associations)
    if len(labels) != len(observations):
        raise InputError(f"associations: {len(labels)} labels for {len(observations)} observations")
    # With the true ids a clutter reading (-1) is left out, as the filters leave it.
    if associations is None and len(labels) and labels.max() < 0:
        raise InputError("the scenario's observations lack true ids: pass associations")

    graph = gtsam.NonlinearFactorGraph()
    gaussian = gtsam.NonlinearFactorGraph()  # the same factors without the kernel, for χ²
    initial = gtsam.Values()
    x0 = np.asarray(scenario.initial_pose, float)
    graph.add(start_prior(x0))
    gaussian.add(start_prior(x0))
    controls = scenario.controls
    dead_reckoning = [np.asarray(x0, dtype=float)]
    initial.insert(X(0), gtsam.Pose2(*x0))
    for k, u in enumerate(controls, start=1):
        graph.add(odometry_factor(motion, u, k))
        gaussian.add(graph.at(graph.size() - 1))
        dead_reckoning.append(motion.apply(dead_reckoning[-1], u))
    if initial_poses is None and associations is None:
        initial_poses = run(scenario, "ekf", known_correspondences=True).poses
    start = dead_reckoning if initial_poses is None else np.asarray(initial_poses, float)
    if len(start) != len(controls) + 1:
        raise InputError(f"initial_poses: {len(start)} poses for {len(controls) + 1} steps")
    for k in range(1, len(controls) + 1):
        initial.insert(X(k), gtsam.Pose2(*start[k]))

    measurement = measurement_noise(sensor)
    kernel = gtsam.noiseModel.mEstimator.Huber.Create(huber_threshold)
    weighted = gtsam.noiseModel.Robust.Create(kernel, measurement) if robust else measurement
    # A mounted sensor reads from its own pose s_k = x_k ⊕ offset, held to x_k by a between
    # factor of σ 1e-4 (3 residuals for 3 unknowns: the χ²'s dof are unchanged; at the
    # start prior's 1e-6 the elimination found a car world's system indeterminate).
    offset = gtsam.Pose2(*sensor.offset)
    mounted = any(sensor.offset)
    rigid = gtsam.noiseModel.Isotropic.Sigma(3, 1e-4)
    seen: set[int] = set()
    for (step, r, b, _), j in zip(observations, labels, strict=True):
        if j < 0:
            continue
        k, j = int(step), int(j)
        reader = X(k)
        if mounted:
            reader = S(k)
            if not initial.exists(S(k)):
                initial.insert(S(k), gtsam.Pose2(*start[k]).compose(offset))
                for g in (graph, gaussian):
                    g.add(gtsam.BetweenFactorPose2(X(k), S(k), offset, rigid))
        graph.add(gtsam.BearingRangeFactor2D(reader, L(j), gtsam.Rot2(b), r, weighted))
        gaussian.add(gtsam.BearingRangeFactor2D(reader, L(j), gtsam.Rot2(b), r, measurement))
        if j not in seen:
            seen.add(j)
            initial.insert(L(j), gtsam.Point2(*sensor.inverse(list(start[k]), [r, b])))

    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(max_iterations)
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, initial, params)
    estimate = optimizer.optimize()
    steps = len(controls)
    poses = np.array([_pose(estimate.atPose2(X(k))) for k in range(steps + 1)])
    ids = np.array(sorted(seen), dtype=np.int64)
    means = np.array([estimate.atPoint2(L(j)) for j in ids]).reshape(-1, 2)
    pose_covs = np.full((steps + 1, 3, 3), np.nan)
    landmark_covs = np.full((len(ids), 2, 2), np.nan)
    if marginals:
        m = gtsam.Marginals(graph, estimate)
        pose_covs = np.array(
            [_world(m.marginalCovariance(X(k)), p[2]) for k, p in enumerate(poses)]
        )
        landmark_covs = np.array([m.marginalCovariance(L(j)) for j in ids]).reshape(-1, 2, 2)
    elapsed = time.perf_counter() - started
    return SmoothingResult(
        poses=poses,
        pose_covs=pose_covs,
        landmark_ids=ids,
        landmark_means=means,
        landmark_covs=landmark_covs,
        associations=labels.astype(np.int64),
        step_seconds=np.full(steps, elapsed / max(steps, 1)),
        diagnostics={
            "iterations": float(optimizer.iterations()),
            "final_error": float(graph.error(estimate)),
            "initial_error": float(graph.error(initial)),
            **goodness_of_fit(gaussian, estimate),
        },
    )


def final_map_associations(result: Any) -> np.ndarray:
    """An estimator's associations to the landmarks of its final map, -1 for the rest (the
    tentative landmarks it dropped): what the reference smooths on without true ids."""
    keep = np.isin(result.associations, result.landmark_ids)
    return np.where(keep, result.associations, -1)


def goodness_of_fit(graph: Any, estimate: Any) -> dict[str, float]:
    """χ² of the solution (2 × GTSAM's error, whitened residuals squared), its degrees of
    freedom (residual dimensions − unknowns) and their ratio: ≈ 1 when the noise models
    match the data, below 1 when they are too loose, above when too tight."""
    chi2 = 2.0 * float(graph.error(estimate))
    residuals = sum(graph.at(i).dim() for i in range(graph.size()) if graph.at(i) is not None)
    dof = float(residuals - estimate.dim())
    return {"chi2": chi2, "dof": dof, "chi2_per_dof": chi2 / dof if dof > 0 else math.nan}


def start_prior(x0: np.ndarray) -> Any:
    """The prior holding x₀ at the known start pose (σ 1e-6)."""
    import gtsam

    X = gtsam.symbol_shorthand.X
    return gtsam.PriorFactorPose2(X(0), gtsam.Pose2(*x0), gtsam.noiseModel.Isotropic.Sigma(3, 1e-6))


def odometry_factor(motion: _core.MotionModel, u: np.ndarray, k: int) -> Any:
    """The factor between x_{k-1} and x_k of control u (module docs)."""
    import gtsam

    X = gtsam.symbol_shorthand.X
    noise = np.diag(np.square(motion.control_sigmas))
    _, j_u = motion.jacobians([0.0, 0.0, 0.0], u)
    delta = motion.apply([0.0, 0.0, 0.0], u)
    to_end = _rotation(-delta[2])  # GTSAM's error is a perturbation of the end pose
    cov = _regularized(to_end @ (j_u @ noise @ j_u.T) @ to_end.T)
    return gtsam.BetweenFactorPose2(
        X(k - 1), X(k), gtsam.Pose2(*delta), gtsam.noiseModel.Gaussian.Covariance(cov)
    )


def measurement_noise(sensor: _core.RangeBearingSensor) -> Any:
    """The (bearing, range) noise of a BearingRangeFactor2D, quantization included."""
    import gtsam

    sigma_bearing = math.sqrt(sensor.sigma_bearing**2 + sensor.beam_resolution**2 / 12)
    return gtsam.noiseModel.Diagonal.Sigmas(np.array([sigma_bearing, sensor.sigma_range]))


def _regularized(cov: np.ndarray) -> np.ndarray:
    """cov + REGULARIZER · diag(tr C_xy, tr C_xy, C_θθ) + 1e-12 I (see REGULARIZER)."""
    translation = cov[0, 0] + cov[1, 1]
    floor = REGULARIZER * np.array([translation, translation, cov[2, 2]]) + 1e-12
    return cov + np.diag(floor)


def _rotation(theta: float) -> np.ndarray:
    """The (x, y, θ) transform of a rotation by θ: blockdiag(R(θ), 1)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _world(local: np.ndarray, theta: float) -> np.ndarray:
    """A Pose2 covariance from GTSAM's body-frame tangent space to world (x, y, θ)."""
    rotation = _rotation(theta)
    return rotation @ local @ rotation.T


def _pose(p: Any) -> list[float]:
    return [p.x(), p.y(), p.theta()]
