"""Where MR.CLAM's maps break without ids: per robot of dataset 7 and estimator, with its
default association, the aligned ATE, the landmarks in the map, the duplicate clusters and
the share of readings on the right cluster (the resolvable level: the six clusters).

    RAMF_DATA=DIR python experiments/mrclam_duplicates.py [--estimators ukf,ramf-paper,...]
        [--variant NAME=JSON ...] [--new-landmark-probability P] [--sensor SIGMA_R,SIGMA_B_DEG]

A variant is `ramf` with those `ramf_options` (the keys `association` and `constellation`
go to the estimator's options: variants.py); `--sensor` replaces the calibrated
reading noise (ramf.datasets.MRCLAM_SENSOR) for every run. Particle filters at seed 1.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

import variants

import ramf
import ramf.datasets


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--estimators", default="ekf,ukf,ramf-paper,ramf")
    p.add_argument("--variant", action="append", default=[], metavar="NAME=JSON")
    p.add_argument("--new-landmark-probability", type=float)
    p.add_argument("--sensor", metavar="SIGMA_R,SIGMA_B_DEG")
    args = p.parse_args()
    if args.sensor:
        sigma_r, sigma_b = (float(v) for v in args.sensor.split(","))
        ramf.datasets.MRCLAM_SENSOR = (sigma_r, math.radians(sigma_b))
    runs = {name: (name, {}, None) for name in args.estimators.split(",")}
    for name, options in variants.parse(args.variant).items():
        runs[name] = ("ramf", *variants.split(options))
    common = {}
    if args.new_landmark_probability is not None:
        common["new_landmark_probability"] = args.new_landmark_probability
    data = Path(os.environ["RAMF_DATA"]) / "mrclam-dataset7"
    print("| robot | estimator | ATE aligned m | landmarks | duplicate clusters | right cluster |")
    print("| --- | --- | --- | --- | --- | --- |")
    for robot in range(1, 6):
        rec = ramf.datasets.load_mrclam(data, robot)
        s = rec.scenario
        for label, (estimator, options, ramf_options) in runs.items():
            r = ramf.run(s, estimator, seed=1, ramf_options=ramf_options, **common, **options)
            m = ramf.evaluate(r, s, times=rec.times, reference=rec.reference)
            print(
                f"| {robot} | {label} | {m['ate_rmse_aligned_m']:.3f} | {m['landmarks_estimated']} "
                f"| {m['landmarks_duplicate_resolvable']} "
                f"| {m['association_precision_resolvable']:.1%} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
