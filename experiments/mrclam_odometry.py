"""MR.CLAM's model varied: velocities scaled, σ_v changed, a robust update — every estimator.

`calibrate_datasets.py` measures the loader's motion noise per 0.1 s step; over longer
windows the robots move 8-11 % less and turn 3-8 % less than commanded (the same on
every robot) and the along-track error grows faster than white noise of that σ_v. Each
`--arm name=speed_scale,turn_scale,sigma_v[,huber]` runs the six SLAM estimators on dataset
7's robots 1-5 with the controls scaled, σ_v set (σ_ω unchanged) and, given a fourth value
k > 0, the sensor's Huber threshold (`huber_threshold`; 0 or none: Gaussian), with the true
ids and with each filter's default association (particle filters averaged over seeds 1-4,
as datasets_association.py), and the smoother with ids; then, against the loader
(1, 1, 0.02), the geometric mean and the worst cell of the ratios — the keys of the rules
in docs/datasets.md ("The odometry model over longer windows"). The score is the aligned
ATE against Vicon; on a recording without it (`--dataset 1`) the aligned map RMSE
against the survey (no smoother row then).

    RAMF_DATA=DIR python experiments/mrclam_odometry.py --arm scaled=0.909,0.951,0.02
    (≈ 8 minutes an arm on 2 cores)
    RAMF_DATA=DIR python experiments/mrclam_odometry.py --dataset 1 --filters ekf,ukf,ramf \
        --arm H=1,1,0.02,1.856
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import ramf
from ramf.datasets import load_mrclam
from ramf.scenarios import replaced
from ramf.smoothing import smooth

FILTERS = ("ekf", "ukf", "fastslam1", "fastslam2", "ramf", "ramf-paper")
DETERMINISTIC = ("ekf", "ukf")
SEEDS = (1, 2, 3, 4)
LOADER = (1.0, 1.0, 0.02, 0.0)


def varied(
    s: ramf.Scenario, speed: float, turn: float, sigma_v: float, huber: float
) -> ramf.Scenario:
    """The recording with its commanded (v, ω) scaled, σ_v replaced and the sensor's Huber
    threshold set (0: none)."""
    controls = s.controls * np.array([speed, turn, 1.0])
    sigma_w = float(s.motion.control_sigmas[1])
    motion = ramf.MotionModel.unicycle(sigma_v, sigma_w)
    sensor = s.sensor.with_huber_threshold(huber or None)
    return replaced(s, controls=controls, motion=motion, sensor=sensor)


@functools.cache
def recording(data: Path, robot: int) -> ramf.Scenario:
    """A robot's recording, parsed once per worker process (dataset 1's survey corrected by
    the loader, ramf.datasets.MRCLAM_SURVEY_ERRATA)."""
    return load_mrclam(data, robot).scenario


def has_vicon(s: ramf.Scenario) -> bool:
    return len(s.true_poses) == len(s.controls) + 1


def score(job: tuple) -> float:
    """One run's aligned ATE against Vicon, or without Vicon its aligned map RMSE against
    the survey: (data, robot, arm, filter, seed, known ids)."""
    data, robot, arm, name, seed, known = job
    s = recording(data, robot)
    v = varied(s, *arm)
    if name == "gtsam":
        poses = smooth(v, marginals=False).poses
        return ramf.metrics.aligned_rmse(poses[:, :2], s.true_poses[:, :2])
    result = ramf.run(v, name, seed=seed, known_correspondences=known)
    if has_vicon(s):
        return ramf.metrics.aligned_rmse(result.poses[:, :2], s.true_poses[:, :2])
    return ramf.metrics.evaluate(result, v)["map_rmse_aligned_m"]


def measure(data: Path, filters: tuple[str, ...], arm: tuple[float, ...], pool) -> dict:
    """The score per (filter, robot, known ids), seed-averaged; the smoother's per robot
    where there is Vicon."""
    keys, jobs = [], []
    smoother = has_vicon(recording(data, 1))
    for robot in range(1, 6):
        for name in filters:
            for known in (True, False):
                for seed in SEEDS[:1] if name in DETERMINISTIC else SEEDS:
                    keys.append((name, robot, known))
                    jobs.append((data, robot, arm, name, seed, known))
        if smoother:
            keys.append(("gtsam", robot, True))
            jobs.append((data, robot, arm, "gtsam", 0, True))
    runs: dict = {}
    for key, ate in zip(keys, pool.map(score, jobs), strict=True):
        runs.setdefault(key, []).append(ate)
    return {key: float(np.mean(v)) for key, v in runs.items()}


def arm(text: str) -> tuple[str, tuple[float, float, float, float]]:
    name, _, values = text.partition("=")
    numbers = tuple(float(x) for x in values.split(","))
    if not name or len(numbers) not in (3, 4) or min(numbers[:3]) <= 0 or min(numbers) < 0:
        raise argparse.ArgumentTypeError(
            "expected NAME=SPEED_SCALE,TURN_SCALE,SIGMA_V[,HUBER] (positive; HUBER 0: none)"
        )
    return name, (*numbers, 0.0)[:4]  # type: ignore[return-value]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arm", type=arm, action="append", required=True)
    parser.add_argument("--dataset", type=int, default=7, help="MR.CLAM dataset (default 7)")
    parser.add_argument("--filters", default=",".join(FILTERS), help="comma-separated")
    args = parser.parse_args()
    if not os.environ.get("RAMF_DATA"):
        sys.exit(__doc__)
    data = Path(os.environ["RAMF_DATA"]) / f"mrclam-dataset{args.dataset}"
    filters = tuple(args.filters.split(","))
    arms = [("loader", LOADER), *args.arm]
    with ProcessPoolExecutor(max_workers=os.cpu_count()) as pool:
        results = {name: measure(data, filters, values, pool) for name, values in arms}
    base = results["loader"]
    print("| arm | ids or default | " + " | ".join(filters) + " | geomean ÷ loader | worst |")
    print("| --- " * (len(filters) + 4) + "|")
    for name, values in arms:
        r = results[name]
        label = f"{name} {values}"
        for known in (True, False):
            cells = [" ".join(f"{r[(f, k, known)]:.3f}" for k in range(1, 6)) for f in filters]
            ratios = np.array(
                [r[(f, k, known)] / base[(f, k, known)] for f in filters for k in range(1, 6)]
            )
            keys = f"{np.exp(np.mean(np.log(ratios))):.3f} | {ratios.max():.2f}"
            print(
                f"| {label} | {'ids' if known else 'default'} | "
                + " | ".join(cells)
                + f" | {keys} |"
            )
        if ("gtsam", 1, True) in r:
            smoother = " ".join(f"{r[('gtsam', k, True)]:.3f}" for k in range(1, 6))
            print(f"| {label} | gtsam (ids), robots 1-5 | {smoother} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
