"""MR.CLAM's odometry model varied: commanded velocities scaled, σ_v changed — every estimator.

`calibrate_datasets.py` measures the loader's motion noise per 0.1 s step; over longer
windows the robots move 8-11 % less and turn 3-8 % less than commanded (the same on
every robot) and the along-track error grows faster than white noise of that σ_v. Each
`--arm name=speed_scale,turn_scale,sigma_v` runs the six SLAM estimators on dataset 7's
robots 1-5 with the controls scaled and σ_v set (σ_ω and the sensor unchanged), with the
true ids and with each filter's default association (particle filters averaged over seeds
1-4, as datasets_association.py), and the smoother with ids; then, against the loader
(1, 1, 0.02), the geometric mean and the worst cell of the aligned-ATE ratios — the keys of
the rule in docs/datasets.md ("The odometry model over longer windows").

    RAMF_DATA=DIR python experiments/mrclam_odometry.py --arm scaled=0.909,0.951,0.02
    (≈ 8 minutes an arm on 2 cores)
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
from ramf.smoothing import smooth

FILTERS = ("ekf", "ukf", "fastslam1", "fastslam2", "ramf", "ramf-paper")
DETERMINISTIC = ("ekf", "ukf")
SEEDS = (1, 2, 3, 4)
LOADER = (1.0, 1.0, 0.02)


def varied(s: ramf.Scenario, speed: float, turn: float, sigma_v: float) -> ramf.Scenario:
    """The recording with its commanded (v, ω) scaled and σ_v replaced."""
    controls = s.controls * np.array([speed, turn, 1.0])
    sigma_w = float(s.motion.control_sigmas[1])
    motion = ramf.MotionModel.unicycle(sigma_v, sigma_w)
    return ramf.Scenario.from_arrays(
        s.name,
        s.initial_pose,
        controls,
        s.observations,
        motion,
        s.sensor,
        s.landmarks,
        s.true_poses,
    )


@functools.cache
def recording(data: Path, robot: int) -> ramf.Scenario:
    """A robot's recording, parsed once per worker process."""
    return load_mrclam(data, robot).scenario


def aligned_ate(job: tuple) -> float:
    """One run's aligned ATE against Vicon: (data, robot, arm, filter, seed, known ids)."""
    data, robot, arm, name, seed, known = job
    s = recording(data, robot)
    v = varied(s, *arm)
    if name == "gtsam":
        poses = smooth(v, marginals=False).poses
    else:
        poses = ramf.run(v, name, seed=seed, known_correspondences=known).poses
    return ramf.metrics.aligned_rmse(poses[:, :2], s.true_poses[:, :2])


def measure(data: Path, arm: tuple[float, float, float], pool) -> dict:
    """Aligned ATE per (filter, robot, known ids), seed-averaged; the smoother's per robot."""
    keys, jobs = [], []
    for robot in range(1, 6):
        for name in FILTERS:
            for known in (True, False):
                for seed in SEEDS[:1] if name in DETERMINISTIC else SEEDS:
                    keys.append((name, robot, known))
                    jobs.append((data, robot, arm, name, seed, known))
        keys.append(("gtsam", robot, True))
        jobs.append((data, robot, arm, "gtsam", 0, True))
    runs: dict = {}
    for key, ate in zip(keys, pool.map(aligned_ate, jobs), strict=True):
        runs.setdefault(key, []).append(ate)
    return {key: float(np.mean(v)) for key, v in runs.items()}


def arm(text: str) -> tuple[str, tuple[float, float, float]]:
    name, _, values = text.partition("=")
    numbers = tuple(float(x) for x in values.split(","))
    if not name or len(numbers) != 3 or min(numbers) <= 0:
        raise argparse.ArgumentTypeError("expected NAME=SPEED_SCALE,TURN_SCALE,SIGMA_V (positive)")
    return name, numbers  # type: ignore[return-value]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arm", type=arm, action="append", required=True)
    args = parser.parse_args()
    if not os.environ.get("RAMF_DATA"):
        sys.exit(__doc__)
    data = Path(os.environ["RAMF_DATA"]) / "mrclam-dataset7"
    arms = [("loader", LOADER), *args.arm]
    with ProcessPoolExecutor(max_workers=os.cpu_count()) as pool:
        results = {name: measure(data, values, pool) for name, values in arms}
    base = results["loader"]
    print("| arm | ids or default | " + " | ".join(FILTERS) + " | geomean ÷ loader | worst |")
    print("| --- " * (len(FILTERS) + 4) + "|")
    for name, values in arms:
        r = results[name]
        label = f"{name} {values}"
        for known in (True, False):
            cells = [" ".join(f"{r[(f, k, known)]:.3f}" for k in range(1, 6)) for f in FILTERS]
            ratios = np.array(
                [r[(f, k, known)] / base[(f, k, known)] for f in FILTERS for k in range(1, 6)]
            )
            keys = f"{np.exp(np.mean(np.log(ratios))):.3f} | {ratios.max():.2f}"
            print(
                f"| {label} | {'ids' if known else 'default'} | "
                + " | ".join(cells)
                + f" | {keys} |"
            )
        smoother = " ".join(f"{r[('gtsam', k, True)]:.3f}" for k in range(1, 6))
        print(f"| {label} | gtsam (ids), robots 1-5 | {smoother} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
