"""The noise defaults of the MR.CLAM loader, measured against Vicon and the landmark survey.

Motion: over each step of the loader's grid (0.1 s) the true body-frame velocities (from the
interpolated Vicon poses) minus the step's averaged commanded ones; sensor: each sighting's
range and bearing minus those predicted from the interpolated Vicon pose and the surveyed
landmark. Prints the standard deviation and the robust (1.4826 MAD) one per robot.

Then the motion over longer windows, which the per-step figures do not see: per robot, the
scale of the commanded velocities (Vicon's forward displacement and heading change over
10 s windows against the commanded integrals, least squares through the origin) and the
along-track error's RMS over 1, 5 and 10 s beside what white noise of the loader's σ_v
gives (docs/datasets.md, "The odometry model over longer windows").

    python experiments/calibrate_datasets.py [DATASET_DIR]
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

import numpy as np

from ramf.datasets import load_mrclam


def spread(x: np.ndarray) -> tuple[float, float]:
    return float(np.std(x)), float(1.4826 * np.median(np.abs(x - np.median(x))))


def forward_steps(poses: np.ndarray) -> np.ndarray:
    """Each step's displacement along the heading it started from (Vicon)."""
    d = np.diff(poses[:, :2], axis=0)
    return d[:, 0] * np.cos(poses[:-1, 2]) + d[:, 1] * np.sin(poses[:-1, 2])


def main(directory: str) -> None:
    scenarios = {robot: load_mrclam(directory, robot).scenario for robot in range(1, 6)}
    print("robot | σ_v m/s (std, MAD) | σ_ω deg/s | σ_r m | σ_b deg")
    for robot, s in scenarios.items():
        poses, controls = s.true_poses, s.controls
        dt = controls[:, 2]
        forward = forward_steps(poses)
        turn = np.mod(np.diff(poses[:, 2]) + math.pi, 2 * math.pi) - math.pi
        full = dt > 0.05  # the regular steps (short ones end at a sighting)
        ev = spread((forward / dt - controls[:, 0])[full])
        ew = spread(np.degrees(turn / dt - controls[:, 1])[full])
        obs = s.observations
        k = obs[:, 0].astype(int)
        lm = s.landmarks[obs[:, 3].astype(int)]
        p = poses[k]
        delta = lm - p[:, :2]
        er = spread(obs[:, 1] - np.hypot(delta[:, 0], delta[:, 1]))
        b = np.arctan2(delta[:, 1], delta[:, 0]) - p[:, 2]
        eb = spread(np.degrees(np.mod(obs[:, 2] - b + math.pi, 2 * math.pi) - math.pi))
        cells = [f"{a:.3g}, {m:.3g}" for a, m in (ev, ew, er, eb)]
        print(f"{robot} | " + " | ".join(cells))
    print("robot | speed scale | turn scale | along-track RMS m over 1, 5, 10 s (white σ_v)")
    for robot, s in scenarios.items():
        print(f"{robot} | " + windows(s))


def windows(s) -> str:
    """The commanded motion against Vicon over windows of 1-10 s (module docs)."""
    poses, u = s.true_poses, s.controls
    t = np.concatenate([[0.0], np.cumsum(u[:, 2])])
    along = np.concatenate([[0.0], np.cumsum(forward_steps(poses))])
    along_commanded = np.concatenate([[0.0], np.cumsum(u[:, 0] * u[:, 2])])
    heading = np.unwrap(poses[:, 2])
    heading_commanded = np.concatenate([[0.0], np.cumsum(u[:, 1] * u[:, 2])])

    def spans(length: float) -> tuple[np.ndarray, np.ndarray]:
        start = np.searchsorted(t, np.arange(0.0, t[-1] - length, length))
        return start, np.minimum(np.searchsorted(t, t[start] + length), len(t) - 1)

    def scale(true: np.ndarray, commanded: np.ndarray) -> float:
        i, j = spans(10.0)
        c, v = commanded[j] - commanded[i], true[j] - true[i]
        return float(c @ v / (c @ c))

    sigma_v = s.motion.control_sigmas[0]
    cells = [f"{scale(along, along_commanded):.3f}", f"{scale(heading, heading_commanded):.3f}"]
    rms = []
    for length in (1.0, 5.0, 10.0):
        i, j = spans(length)
        e = (along[j] - along[i]) - (along_commanded[j] - along_commanded[i])
        white = sigma_v * np.sqrt(np.mean(t[j] - t[i]) * np.median(u[:, 2]))
        rms.append(f"{np.sqrt(np.mean(e**2)):.3f} ({white:.3f})")
    return " | ".join([*cells, ", ".join(rms)])


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "directory",
        nargs="?",
        help="an MR.CLAM dataset folder (default: $RAMF_DATA/mrclam-dataset7)",
    )
    args = p.parse_args()
    data = os.environ.get("RAMF_DATA")
    if args.directory is None and not data:
        p.error("give MRCLAM_DIR or set RAMF_DATA")
    main(args.directory or str(Path(data) / "mrclam-dataset7"))
