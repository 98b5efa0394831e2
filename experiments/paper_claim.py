"""The paper's claim over many seeds: every estimator on paper-sim1 and paper-sim2.

    python experiments/paper_claim.py [--seeds 50] [--fov 360] [--known | --association ml]
        [--out FILE.md]

Prints (and writes, with --out) a Markdown table per scenario: mean ATE, mean aligned
map RMSE, median pose NEES, and the count of runs whose NEES exceeds 1e6 (collapses).
Without --known every estimator associates by `--association`: `ml`, the paper's setting
(the default here, as in `ramf sweep paper`), `jcbb`, or `default` (each filter's own).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

import ramf
from ramf.scenarios import replaced

ESTIMATORS = ["dr", "ekf", "ukf", "fastslam1", "fastslam2", "ramf-paper", "ramf"]
COLLAPSE_NEES = 1e6


def scenario(sim: int, seed: int, fov_deg: float) -> ramf.Scenario:
    if fov_deg == 360:
        return ramf.paper_scenario(sim, seed)
    world = ramf.paper_world(sim)
    s = world.simulate(seed)
    narrow = s.sensor.replace(field_of_view=math.radians(fov_deg))
    # Keep only the readings inside the narrower field of view.
    obs = s.observations
    keep = abs(obs[:, 2]) <= math.radians(fov_deg) / 2
    return replaced(s, name=f"{s.name}-fov{fov_deg:g}", observations=obs[keep], sensor=narrow)


def mean(xs):
    xs = [x for x in xs if x is not None]
    return statistics.fmean(xs) if xs else float("nan")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=50)
    p.add_argument("--fov", type=float, default=360)
    p.add_argument("--known", action="store_true", help="known correspondences")
    p.add_argument(
        "--association",
        choices=("ml", "jcbb", "default"),
        default="ml",
        help="without --known: every estimator's association (default: ml, the paper's)",
    )
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args()
    lines = [
        f"ramf {ramf.__version__}: {args.seeds} seeds, field of view {args.fov:g}°, "
        f"{'known correspondences' if args.known else f'association {args.association}'}, "
        "200 particles",
        "",
    ]
    association = (
        {} if args.known or args.association == "default" else {"association": args.association}
    )
    for sim in (1, 2):
        rows = {e: [] for e in ESTIMATORS}
        start = time.perf_counter()
        for seed in range(args.seeds):
            s = scenario(sim, seed, args.fov)
            for e in ESTIMATORS:
                r = ramf.run(s, e, seed=seed, known_correspondences=args.known, **association)
                rows[e].append(ramf.evaluate(r, s))
        lines += [
            f"### paper-sim{sim} ({time.perf_counter() - start:.0f} s)",
            "",
            "| estimator | mean ATE m | median ATE m | mean map aligned m | median NEES | "
            "NEES > 1e6 | spurious landmarks (mean) |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for e, ms in rows.items():
            nees = [m["nees_pose_median"] for m in ms if m["nees_pose_median"] is not None]
            lines.append(
                f"| {e} | {mean(m['ate_rmse_m'] for m in ms):.2f} "
                f"| {statistics.median(m['ate_rmse_m'] for m in ms):.2f} "
                f"| {mean(m['map_rmse_aligned_m'] for m in ms):.3f} "
                f"| {statistics.median(nees):.3g} "
                f"| {sum(n > COLLAPSE_NEES for n in nees)} "
                f"| {mean(m['landmarks_spurious'] for m in ms):.1f} |"
            )
        lines.append("")
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
