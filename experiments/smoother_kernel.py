"""The smoothing reference's Huber threshold, measured where a reference is known.

GTSAM's Huber kernel reweights a factor by the norm of its whole whitened residual, so on a
bearing-range factor the threshold k acts on a 2-D norm: a Gaussian reading keeps full
weight with probability P(χ²₂ ≤ k²) = 1 − exp(−k²/2), 59.6 % at Huber's 1-D tuning 1.345
and 82.1 % — what 1.345 keeps in 1-D — at 1.856 (ramf.HUBER_THRESHOLD_2D). Each threshold,
and plain least squares, on: MR.CLAM dataset 7 robots 1-5 (known ids, Vicon), Victoria Park
(EKF-SLAM's associations, GPS), the paper's Sim II (known ids, seeds 0-9). Aligned ATE.

    RAMF_DATA=DIR python experiments/smoother_kernel.py [--seeds 10]
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

import numpy as np

import ramf
from ramf import smoothing
from ramf.datasets import load_mrclam, load_victoria
from ramf.metrics import evaluate

ARMS = {"1.345": (True, 1.345), "1.856": (True, ramf.HUBER_THRESHOLD_2D), "none": (False, None)}


def smoothed(scenario, arm: str, **kw) -> object:
    robust, k = ARMS[arm]
    threshold = smoothing.HUBER if k is None else k
    return smoothing.smooth(
        scenario, marginals=False, robust=robust, huber_threshold=threshold, **kw
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    data = Path(os.environ["RAMF_DATA"])
    rows: list[tuple[str, dict[str, float]]] = []

    for robot in range(1, 6):
        s = load_mrclam(data / "mrclam-dataset7", robot).scenario
        ate = {a: evaluate(smoothed(s, a), s)["ate_rmse_aligned_m"] for a in ARMS}
        rows.append((f"MR.CLAM 7 robot {robot}", ate))
        print(rows[-1], flush=True)

    rec = load_victoria(data / "victoria-park")
    ekf = ramf.run(rec.scenario, "ekf")
    labels = smoothing.final_map_associations(ekf)
    ate = {}
    for a in ARMS:
        r = smoothed(rec.scenario, a, associations=labels, initial_poses=ekf.poses)
        ate[a] = evaluate(r, rec.scenario, times=rec.times, reference=rec.reference)[
            "ate_rmse_aligned_m"
        ]
    rows.append(("Victoria Park", ate))
    print(rows[-1], flush=True)

    sims = {a: [] for a in ARMS}
    for seed in range(args.seeds):
        s = ramf.paper_scenario(sim=2, seed=seed)
        for a in ARMS:
            sims[a].append(evaluate(smoothed(s, a), s)["ate_rmse_aligned_m"])
    d = np.array(sims["1.856"]) - np.array(sims["1.345"])
    rows.append(
        (f"Sim II, {args.seeds} seeds (mean)", {a: float(np.mean(v)) for a, v in sims.items()})
    )
    print(
        rows[-1],
        f"paired diff 1.856 - 1.345: {d.mean():+.4f} ± {d.std(ddof=1) / math.sqrt(len(d)):.4f}",
    )

    print("\n| run | k = 1.345 | k = 1.856 | least squares | 1.856 ÷ 1.345 |")
    print("| --- | --- | --- | --- | --- |")
    for name, ate in rows:
        print(
            f"| {name} | {ate['1.345']:.4f} | {ate['1.856']:.4f} | {ate['none']:.4f} | "
            f"{ate['1.856'] / ate['1.345']:.3f} |"
        )
    mr = [ate["1.856"] / ate["1.345"] for name, ate in rows[:5]]
    print(
        f"MR.CLAM geomean 1.856 ÷ 1.345: {math.exp(np.mean(np.log(mr))):.3f}, worst {max(mr):.3f}"
    )


if __name__ == "__main__":
    main()
