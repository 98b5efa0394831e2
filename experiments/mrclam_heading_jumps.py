"""Where MR.CLAM's odometry turns beyond its model, and which estimators recover.

For each robot of dataset 7: the 10 s windows in which dead reckoning's heading error
(against Vicon) changes by more than 3.5 σ of the model's growth over the window, merged
into events, with the readings inside each; then each estimator's heading error after the
last event (median over the rest of the run, in the frame of the SE(2) alignment that
the aligned ATE uses), with the true ids and with its default association (particle
filters at seed 1).

    RAMF_DATA=DIR python experiments/mrclam_heading_jumps.py [--robots 1,2,3,4,5]
        [--estimators ekf,ukf,fastslam1,fastslam2,ramf-paper,ramf]   (≈ 2 minutes)
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

import ramf
from ramf.datasets import load_mrclam
from ramf.metrics import align_se2, wrap_angle

WINDOW_S = 10.0
Z_JUMP = 3.5


def heading_error(result: ramf.RunResult, truth: np.ndarray) -> np.ndarray:
    return np.unwrap(result.poses[:, 2] - truth[:, 2])


def aligned_heading_error(result: ramf.RunResult, truth: np.ndarray) -> np.ndarray:
    rotation, _ = align_se2(result.poses[:, :2], truth[:, :2])
    turn = np.arctan2(rotation[1, 0], rotation[0, 0])
    return wrap_angle(result.poses[:, 2] + turn - truth[:, 2])


def jumps(
    times: np.ndarray, error: np.ndarray, variance: np.ndarray
) -> tuple[list[list[float]], float]:
    """[start, end, largest |z|] of the merged windows where the error moves > Z_JUMP σ,
    and the share of all windows beyond 3 σ (0.27 % for Gaussian noise)."""
    ends = np.searchsorted(times, times + WINDOW_S)
    starts = np.nonzero(ends < len(times))[0]
    ends = ends[starts]
    growth = np.sqrt(np.maximum(variance[ends] - variance[starts], 1e-12))
    z = np.abs(error[ends] - error[starts]) / growth
    events: list[list[float]] = []
    for k, zk in zip(starts[z > Z_JUMP], z[z > Z_JUMP], strict=True):
        if events and times[k] - events[-1][1] < WINDOW_S:
            events[-1][1:] = [times[k] + WINDOW_S, max(events[-1][2], zk)]
        else:
            events.append([times[k], times[k] + WINDOW_S, zk])
    return events, float(np.mean(z > 3.0))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", default="1,2,3,4,5")
    p.add_argument("--estimators", default="ekf,ukf,fastslam1,fastslam2,ramf-paper,ramf")
    args = p.parse_args()
    data = Path(os.environ["RAMF_DATA"]) / "mrclam-dataset7"
    estimators = args.estimators.split(",")
    print("| robot | windows beyond 3 σ | heading jumps (s, largest z, readings in view) |", end="")
    print(" " + " | ".join(f"{e}: ids / default" for e in estimators) + " |")
    print("| --- | --- | --- |" + " --- |" * len(estimators))
    for robot in (int(r) for r in args.robots.split(",")):
        rec = load_mrclam(data, robot)
        s, times = rec.scenario, rec.times - rec.times[0]
        dr = ramf.run(s, "dr")
        events, beyond = jumps(times, heading_error(dr, s.true_poses), dr.pose_covs[:, 2, 2])
        seen = times[s.observations[:, 0].astype(int)]
        listed = "; ".join(
            f"{a:.0f}-{b:.0f} ({z:.1f}, {int(((seen >= a) & (seen < b)).sum())})"
            for a, b, z in events
        )
        after = times >= (events[-1][1] if events else 0.0)
        cells = []
        for name in estimators:
            pair = []
            for known in (True, False):
                r = ramf.run(s, name, seed=1, known_correspondences=known)
                error = aligned_heading_error(r, s.true_poses)[after]
                pair.append(f"{np.degrees(np.median(np.abs(error))):.0f}°")
            cells.append(" / ".join(pair))
        print(f"| {robot} | {beyond:.1%} | {listed or '–'} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
