"""Every estimator on the real recordings with ML, JCBB and (where there are ids) the true
ids: MR.CLAM dataset 7 robots 1-5 (aligned ATE against Vicon, GTSAM's smoother on the true
ids beside it) and Victoria Park (aligned ATE against GPS, landmark count); each run's mean
step time. Particle filters (FastSLAM, RAMF's UGPF) are averaged over estimator seeds 1-4:
on Victoria Park one seed's ATE ranges over 5-26 m.

Ends with the real-data half of the association rule (docs/results.md, "Association"):
per filter, the geometric mean over the six recordings of JCBB's ATE over ML's; JCBB can
be the default only where it is at most 1.

    RAMF_DATA=DIR python experiments/datasets_association.py [--seeds 4] [--filters ramf,...]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

import ramf
from ramf.datasets import Recording, load_mrclam, load_victoria

FILTERS = ("dr", "ekf", "ukf", "fastslam1", "fastslam2", "ramf-paper", "ramf")
DETERMINISTIC = ("dr", "ekf", "ukf")
MODES = {
    "ml": {"association": "ml"},
    "jcbb": {"association": "jcbb"},
    "ids": {"known_correspondences": True},
}


def measure(rec: Recording, name: str, options: dict, seeds: int) -> dict[str, float]:
    """Means over the estimator seeds of aligned ATE, landmarks and step time."""
    s = rec.scenario
    runs = []
    for seed in range(1, 2 if name in DETERMINISTIC else seeds + 1):
        r = ramf.run(s, name, seed=seed, **options)
        runs.append(ramf.evaluate(r, s, times=rec.times, reference=rec.reference))
    keys = ("ate_rmse_aligned_m", "landmarks_estimated", "step_mean_us")
    return {k: sum(m[k] for m in runs) / len(runs) for k in keys}


def table(
    recordings: dict[str, Recording], seeds: int, has_ids: bool, filters: tuple[str, ...]
) -> dict:
    """Prints one row per recording and filter; returns (recording, filter) -> mode -> means."""
    modes = [m for m in MODES if has_ids or m != "ids"]
    smooth = None
    if has_ids:
        try:
            from ramf.smoothing import smooth
        except ImportError:
            pass
    print(
        "\n| recording | filter | aligned ATE m: " + " / ".join(modes)
        + " | landmarks: ML / JCBB | step µs: ML / JCBB |"
        + (" GTSAM (ids) m |" if smooth else "")
    )  # fmt: skip
    print("| --- " * (5 + bool(smooth)) + "|")
    out = {}
    for label, rec in recordings.items():
        reference = "–"
        if smooth is not None:
            smoothed = smooth(rec.scenario)
            g = ramf.evaluate(smoothed, rec.scenario)
            fit = smoothed.diagnostics["chi2_per_dof"]
            reference = f"{g['ate_rmse_aligned_m']:.3f} (χ²/dof {fit:.2f})"
        for name in filters:
            runs = {m: measure(rec, name, MODES[m], seeds) for m in modes}
            out[(label, name)] = runs
            ate = " / ".join(f"{runs[m]['ate_rmse_aligned_m']:.3g}" for m in modes)
            lms = " / ".join(f"{runs[m]['landmarks_estimated']:.0f}" for m in ("ml", "jcbb"))
            us = " / ".join(f"{runs[m]['step_mean_us']:.0f}" for m in ("ml", "jcbb"))
            tail = f" {reference} |" if smooth else ""
            print(f"| {label} | {name} | {ate} | {lms} | {us} |{tail}", flush=True)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=4, help="estimator seeds of particle filters")
    p.add_argument(
        "--filters", default=",".join(FILTERS), help="comma-separated, default every filter"
    )
    args = p.parse_args()
    filters = tuple(args.filters.split(","))
    if unknown := set(filters) - set(FILTERS):
        p.error(
            f"--filters: unknown {', '.join(sorted(unknown))}; choose from {', '.join(FILTERS)}"
        )
    data = os.environ.get("RAMF_DATA")
    if not data:
        sys.exit(__doc__)
    root = Path(data)
    mrclam = {f"MR.CLAM 7 robot {k}": load_mrclam(root / "mrclam-dataset7", k) for k in range(1, 6)}
    results = table(mrclam, args.seeds, True, filters)
    victoria = {"Victoria Park": load_victoria(root / "victoria-park")}
    results |= table(victoria, args.seeds, False, filters)
    print("\nJCBB / ML aligned ATE, geometric mean over the recordings:")
    for name in (f for f in filters if f != "dr"):
        logs = [
            math.log(r["jcbb"]["ate_rmse_aligned_m"] / r["ml"]["ate_rmse_aligned_m"])
            for (_, n), r in results.items()
            if n == name
        ]
        ratio = math.exp(sum(logs) / len(logs))
        print(f"  {name}: {ratio:.3f} ({'JCBB may be' if ratio <= 1 else 'ML stays'} the default)")


if __name__ == "__main__":
    main()
