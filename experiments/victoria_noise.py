"""The Victoria Park noise defaults (``ramf.datasets.VICTORIA_MOTION`` / ``VICTORIA_SENSOR``),
re-measured with the corrected laser offset (3.78 m ahead of the rear axle).

Victoria Park has no landmark truth and GPS as its only pose reference, so its noise is
chosen against GPS: this recording calibrates, it does not test. The grid: σ_speed ∈
{0.25, 0.5, 1} m/s × σ_steering ∈ {1, 3, 5}° × σ_r ∈ {0.25, 0.5, 1} m × σ_b ∈ {0.5, 1, 2,
3}° (108 settings), EKF-SLAM with its default association (deterministic: no seed), then
the smoother on EKF-SLAM's associations.

The rule, written before the grid was run: EKF-SLAM's aligned ATE against GPS is bimodal in
the noise (3-4 m where association holds, 11-30 m where it breaks), so a setting is scored
by the WORST ATE over itself and its one-step neighbours on each of the four axes, and the
lowest score wins. A default that sits on the edge of the cliff is not chosen, however
well it does alone.

Also printed: the smoother's Gaussian χ²/dof at each setting. It is 0.04-0.3 everywhere
on the grid (every setting is looser than the data), so χ²/dof ≈ 1, the rule used for
the Freiburg data, would pick noise below the grid, where the filters' association breaks
(σ 0.25 m/s, 1°, 0.25 m, 0.5°: 8.8 m).

    RAMF_DATA=DIR python experiments/victoria_noise.py [--workers 2]
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import ramf
from ramf import datasets as D
from ramf.smoothing import final_map_associations, smooth

AXES = {
    "σ_speed m/s": (0.25, 0.5, 1.0),
    "σ_steering °": (1.0, 3.0, 5.0),
    "σ_r m": (0.25, 0.5, 1.0),
    "σ_b °": (0.5, 1.0, 2.0, 3.0),
}

Setting = tuple[float, float, float, float]


def measure(directory: str, setting: Setting) -> dict[str, float]:
    """EKF-SLAM and the smoother on its associations at one noise setting."""
    speed, steering, sigma_r, sigma_b = setting
    D.VICTORIA_MOTION = (speed, math.radians(steering))
    D.VICTORIA_SENSOR = (sigma_r, math.radians(sigma_b))
    rec = D.load_victoria(directory)
    s = rec.scenario
    ekf = ramf.run(s, "ekf")
    labels = final_map_associations(ekf)
    g = smooth(s, associations=labels, initial_poses=ekf.poses, marginals=False)

    def ate(r: object) -> float:
        return ramf.evaluate(r, s, times=rec.times, reference=rec.reference)["ate_rmse_aligned_m"]

    return {
        "ekf": ate(ekf),
        "landmarks": float(len(ekf.landmark_ids)),
        "gtsam": ate(g),
        "chi2_per_dof": g.diagnostics["chi2_per_dof"],
    }


def neighbours(setting: Setting) -> list[Setting]:
    """The setting and those one grid step from it on one axis."""
    out = [setting]
    for axis, values in enumerate(AXES.values()):
        i = values.index(setting[axis])
        for j in (i - 1, i + 1):
            if 0 <= j < len(values):
                out.append(setting[:axis] + (values[j],) + setting[axis + 1 :])
    return out


def main(directory: str, workers: int) -> None:
    grid: list[Setting] = list(itertools.product(*AXES.values()))
    with ProcessPoolExecutor(workers) as pool:
        rows = dict(zip(grid, pool.map(measure, [directory] * len(grid), grid), strict=True))
    score = {k: max(rows[n]["ekf"] for n in neighbours(k)) for k in grid}
    columns = ["EKF ATE m", "worst neighbour m", "landmarks", "gtsam ATE m", "χ²/dof"]
    print(" | ".join([*AXES, *columns]))
    for k in sorted(grid, key=score.__getitem__):
        r = rows[k]
        cells = [f"{v:g}" for v in k] + [
            f"{r['ekf']:.2f}",
            f"{score[k]:.2f}",
            f"{r['landmarks']:.0f}",
            f"{r['gtsam']:.2f}",
            f"{r['chi2_per_dof']:.3f}",
        ]
        print(" | ".join(cells))
    best = min(grid, key=score.__getitem__)
    share = sum(r["ekf"] <= 6 for r in rows.values()) / len(rows)
    chosen = dict(zip(AXES, best, strict=True))
    print(f"chosen: {chosen}; EKF-SLAM ≤ 6 m on {share:.0%} of the grid")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("directory", nargs="?", help="the victoria-park folder")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    data = os.environ.get("RAMF_DATA")
    if args.directory is None and not data:
        sys.exit("usage: victoria_noise.py VICTORIA_DIR (or set RAMF_DATA)")
    main(args.directory or str(Path(str(data)) / "victoria-park"), args.workers)
