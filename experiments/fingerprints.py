"""Bit-level fingerprints of every estimator's output, to show a refactoring changed nothing.

    RAMF_DATA=DIR python experiments/fingerprints.py --write experiments/fingerprints.json  # before
    RAMF_DATA=DIR python experiments/fingerprints.py --check experiments/fingerprints.json  # after

Each fingerprint is the SHA-256 of a run's poses, pose covariances, final map (ids, means,
covariances) and associations, as raw float64/int64 bytes: equal hashes mean equal bits.
Runs: paper-sim1 and paper-sim2 (seed 1; known ids, ML and JCBB association), MR.CLAM
dataset 7 robot 1 and Freiburg (the same three, where $RAMF_DATA has them).
A change that is meant to alter results rewrites the file, and its commit says so.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
from pathlib import Path

import numpy as np

import ramf
from ramf.datasets import load_freiburg, load_mrclam


def fingerprint(result: ramf.RunResult) -> str:
    h = hashlib.sha256()
    for a in (
        result.poses,
        result.pose_covs,
        result.landmark_ids,
        result.landmark_means,
        result.landmark_covs,
        result.associations,
    ):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def data_folder() -> Path | None:
    data = os.environ.get("RAMF_DATA")
    return Path(data) if data and Path(data).is_dir() else None


def sources() -> dict[str, ramf.Scenario]:
    out = {f"paper-sim{s}": ramf.paper_scenario(sim=s, seed=1) for s in (1, 2)}
    data = data_folder()
    if data is not None:
        out["mrclam7-robot1"] = load_mrclam(data / "mrclam-dataset7", 1).scenario
        out["freiburg"] = load_freiburg(data / "freiburg-course").scenario
    return out


def fingerprints() -> dict[str, str]:
    prints = {}
    for name, scenario in sources().items():
        for mode in ("known", "ml", "jcbb"):
            options = {"known_correspondences": True} if mode == "known" else {"association": mode}
            for estimator in ramf.estimators():
                key = f"{name}/{mode}/{estimator}"
                result = ramf.run(scenario, estimator, seed=1, **options)
                prints[key] = fingerprint(result)
                print(key, prints[key], flush=True)
    return prints


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", type=Path)
    g.add_argument("--check", type=Path)
    args = p.parse_args()
    prints = fingerprints()
    if args.write:
        args.write.write_text(json.dumps(prints, indent=1) + "\n")
        return 0
    stored = json.loads(args.check.read_text())
    differ = [k for k in stored if prints.get(k) != stored[k]]
    missing = [k for k in stored if k not in prints]
    print(f"{len(stored) - len(differ)} of {len(stored)} identical; differ: {differ or 'none'}")
    if missing:
        print(f"not run here: {missing}")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
