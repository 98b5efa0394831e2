"""RAMF against GTSAM's iSAM2 on the same data, side by side (a benchmark, not a test).

    python benchmarks/isam2.py [--seeds 5]

paper-sim2 (Sim II) with known correspondences, seeds 1…N: iSAM2 (Kaess et al. 2012) gets
each step's odometry factor and bearing-range factors and one ``update`` per step, with
the noise models of ``ramf.smoothing`` (relinearizing every step, RELINEARIZE_THRESHOLD);
``ramf`` runs with its defaults and 200 particles.
Prints the per-step time of each (median over seeds), their ratio, and the accuracy both
reach (ATE, aligned ATE, aligned map RMSE, means over seeds). One core.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("RAYON_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import ramf  # noqa: E402
from ramf.smoothing import (  # noqa: E402
    SmoothingResult,
    measurement_noise,
    odometry_factor,
    start_prior,
)

RELINEARIZE_THRESHOLD = 0.01
"""Relinearize every step where a variable moved by more than this (GTSAM's default 0.1,
every 10th step, leaves Sim II's 10° headings badly linearized: map RMSE 6.8 m)."""


def isam2(scenario: ramf.Scenario) -> tuple[SmoothingResult, float]:
    """iSAM2 over the scenario, one update per step; (result, seconds per step)."""
    import gtsam

    X, L = gtsam.symbol_shorthand.X, gtsam.symbol_shorthand.L
    motion, sensor = scenario.motion, scenario.sensor
    measurement = measurement_noise(sensor)
    params = gtsam.ISAM2Params()
    params.setRelinearizeThreshold(RELINEARIZE_THRESHOLD)
    params.relinearizeSkip = 1
    solver = gtsam.ISAM2(params)
    by_step: dict[int, list] = {}
    for row in scenario.observations:
        by_step.setdefault(int(row[0]), []).append(row)
    x0 = np.asarray(scenario.initial_pose, float)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(start_prior(x0))
    values.insert(X(0), gtsam.Pose2(*x0))
    solver.update(graph, values)
    estimate = x0
    seen: set[int] = set()
    started = time.perf_counter()
    for k, u in enumerate(scenario.controls, start=1):
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        graph.add(odometry_factor(motion, u, k))
        estimate = motion.apply(list(estimate), u)
        values.insert(X(k), gtsam.Pose2(*estimate))
        for _, r, b, j in by_step.get(k, []):
            j = int(j)
            graph.add(gtsam.BearingRangeFactor2D(X(k), L(j), gtsam.Rot2(b), r, measurement))
            if j not in seen:
                seen.add(j)
                values.insert(L(j), gtsam.Point2(*sensor.inverse(list(estimate), [r, b])))
        solver.update(graph, values)
        current = solver.calculateEstimate()
        p = current.atPose2(X(k))
        estimate = [p.x(), p.y(), p.theta()]
    per_step = (time.perf_counter() - started) / scenario.steps
    final = solver.calculateEstimate()
    pose_list = [final.atPose2(X(k)) for k in range(scenario.steps + 1)]
    poses = np.array([[p.x(), p.y(), p.theta()] for p in pose_list])
    ids = np.array(sorted(seen), dtype=np.int64)
    result = SmoothingResult(
        poses=poses,
        pose_covs=np.full((len(poses), 3, 3), np.nan),
        landmark_ids=ids,
        landmark_means=np.array([final.atPoint2(L(j)) for j in ids]).reshape(-1, 2),
        landmark_covs=np.full((len(ids), 2, 2), np.nan),
        associations=scenario.observations[:, 3].astype(np.int64),
        step_seconds=np.full(scenario.steps, per_step),
        estimator="isam2",
    )
    return result, per_step


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args()
    keys = ("ate_rmse_m", "ate_rmse_aligned_m", "map_rmse_aligned_m")
    rows: dict[str, list] = {"ramf": [], "isam2": []}
    times: dict[str, list] = {"ramf": [], "isam2": []}
    for seed in range(1, args.seeds + 1):
        s = ramf.paper_scenario(2, seed)
        started = time.perf_counter()
        r = ramf.run(s, "ramf", seed=seed, known_correspondences=True)
        times["ramf"].append((time.perf_counter() - started) / s.steps)
        rows["ramf"].append(ramf.evaluate(r, s))
        i, per_step = isam2(s)
        times["isam2"].append(per_step)
        rows["isam2"].append(ramf.evaluate(i, s))
    print(f"paper-sim2, known ids, seeds 1-{args.seeds}, one core")
    print(f"{'':8} {'µs/step':>10} {'ATE m':>8} {'ATE al. m':>10} {'map al. m':>10}")
    for name in ("ramf", "isam2"):
        step = statistics.median(times[name]) * 1e6
        means = [np.mean([m[k] for m in rows[name]]) for k in keys]
        print(f"{name:8} {step:10.1f} " + " ".join(f"{v:>9.3f}" for v in means))
    ratio = statistics.median(times["isam2"]) / statistics.median(times["ramf"])
    print(f"iSAM2 / ramf per step: {ratio:.1f}x (target ≥ 10x)")


if __name__ == "__main__":
    main()
