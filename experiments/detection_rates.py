"""The recordings' detection probability per step, the rate landmark existence by evidence
(`landmark_existence = "evidence"`, docs/results.md) weighs a miss by.

A loader's step is not one scan of the whole view: MR.CLAM's camera reports a landmark in
a few of the 0.1 s steps it is in view, Victoria Park's steps end at each tree detection
and at least every 0.2 s. P_D per step (`ramf.datasets.detection_rate`) = the landmark-steps
in view with a reading ÷ all landmark-steps in view, in view as the loader's sensor defines
it (range, field of view, and not hidden behind a nearer landmark of the loader's
`landmark_radius`). MR.CLAM dataset 7: from Vicon and the
survey with the readings' own labels. Victoria Park (no landmark truth): from EKF-SLAM's
own path, map and associations with the default settings (3.2 m from GPS, 156 landmarks);
Freiburg (no pose truth) from EKF-SLAM's with the known ids.

    RAMF_DATA=DIR python experiments/detection_rates.py
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import ramf
from ramf.datasets import detection_rate, load_freiburg, load_mrclam, load_victoria


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    data = Path(os.environ.get("RAMF_DATA", "."))
    print("| recording | P_D per step | readings in view | landmark-steps in view |")
    print("| --- | --- | --- | --- |")
    pooled = [0, 0]
    for robot in range(1, 6):
        rec = load_mrclam(data / "mrclam-dataset7", robot)
        p, hits, total = detection_rate(rec.scenario)
        pooled[0] += hits
        pooled[1] += total
        print(f"| MR.CLAM 7 robot {robot} | {p:.4f} | {hits} | {total} |")
    hits, total = pooled
    print(f"| MR.CLAM 7, robots 1-5 pooled | {hits / total:.4f} | {hits} | {total} |")
    s = load_victoria(data / "victoria-park").scenario
    p, hits, total = detection_rate(s, ramf.run(s, "ekf"))
    print(f"| Victoria Park (EKF-SLAM's estimate) | {p:.4f} | {hits} | {total} |")
    s = load_freiburg(data / "freiburg-course").scenario
    p, hits, total = detection_rate(s, ramf.run(s, "ekf", known_correspondences=True))
    print(f"| Freiburg (EKF-SLAM's estimate, known ids) | {p:.4f} | {hits} | {total} |")


if __name__ == "__main__":
    main()
