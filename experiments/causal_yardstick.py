"""How close a filter can come to the smoother on MR.CLAM: the smoother from the past only.

The RAMF issue (#15) asks for `ramf`'s aligned ATE within 1.5× of the GTSAM smoother's
on each of MR.CLAM dataset 7's robots (known ids). A filter's pose at step k uses the
data up to k only; the smoother's uses the whole run. This solves the reference itself
(ramf.smoothing.smooth: the same factors, noise and Huber kernel, Levenberg-Marquardt)
on the run cut at step k and keeps its pose k, every `--every` steps, and scores it and
the filters (known ids, seed 1) on the same poses. Read with docs/datasets.md: each cut's
solution takes its own frame, which one rigid alignment cannot undo, so this is not a
lower bound on a filter's aligned ATE (filters beat it on robots 1 and 4).

    RAMF_DATA=DIR python experiments/causal_yardstick.py [--robots 1,2,3,4,5] [--every 200]
    (≈ 10 minutes on 2 cores)
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

import ramf
from ramf.datasets import load_mrclam
from ramf.scenarios import replaced
from ramf.smoothing import smooth

FILTERS = ("ekf", "ukf", "fastslam2", "ramf")


def prefix(s: ramf.Scenario, k: int) -> ramf.Scenario:
    """The run up to step k: what a filter has seen when it reports pose k."""
    seen = s.observations[s.observations[:, 0] <= k]
    return replaced(s, controls=s.controls[:k], observations=seen, true_poses=s.true_poses[: k + 1])


def causal_poses(s: ramf.Scenario, steps: np.ndarray) -> np.ndarray:
    """Pose k as the smoother estimates it from the data up to k, for each k in `steps`."""
    return np.array([smooth(prefix(s, int(k)), marginals=False).poses[-1] for k in steps])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default="1,2,3,4,5")
    parser.add_argument("--every", type=int, default=200, help="steps between causal solves")
    args = parser.parse_args()
    if not os.environ.get("RAMF_DATA"):
        sys.exit(__doc__)
    data = Path(os.environ["RAMF_DATA"]) / "mrclam-dataset7"
    print(
        "| robot | poses compared | smoother | smoother, past only (÷ smoother) | "
        + " | ".join(f"{f} (÷ smoother, ÷ past only)" for f in FILTERS)
        + " |"
    )
    print("| --- " * (4 + len(FILTERS)) + "|")
    for robot in map(int, args.robots.split(",")):
        s = load_mrclam(data, robot).scenario
        steps = np.arange(args.every, len(s.controls) + 1, args.every)
        truth = s.true_poses[steps, :2]
        batch = smooth(s, marginals=False).poses[steps, :2]
        causal = causal_poses(s, steps)[:, :2]
        a, c = (ramf.metrics.aligned_rmse(p, truth) for p in (batch, causal))
        cells = [f"{robot}", f"{len(steps)}", f"{a:.3f}", f"{c:.3f} ({c / a:.2f})"]
        for name in FILTERS:
            poses = ramf.run(s, name, seed=1, known_correspondences=True).poses[steps, :2]
            e = ramf.metrics.aligned_rmse(poses, truth)
            cells.append(f"{e:.3f} ({e / a:.2f}, {e / c:.2f})")
        print("| " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
