"""Victoria Park's motion noise for every filter (session 24, docs/datasets.md "The motion
noise for every filter"): each SLAM filter's aligned ATE against GPS and its landmarks at a
list of (σ_speed, σ_steering) settings, the particle filters over particle seeds.

    RAMF_DATA=DIR python experiments/victoria_steering.py                    # the probe, seeds 1-8
    RAMF_DATA=DIR python experiments/victoria_steering.py --seeds 9-24 \\
        --settings 0.5/1,0.5/2                                               # the rule's runs

EKF/UKF-SLAM draw nothing at random and run once a setting; the others once a seed. The
sensor, the association and every other default are the loader's and the filters'.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import ramf
from ramf.datasets import load_victoria
from ramf.scenarios import replaced

PARTICLE_FILTERS = ("fastslam1", "fastslam2", "ramf")
JOINT_FILTERS = ("ekf", "ukf")


def one(job: tuple[str, float, float, str, int]) -> tuple[float, float, str, int, float, int]:
    data, speed, steering, name, seed = job
    rec = load_victoria(Path(data) / "victoria-park")
    motion = ramf.MotionModel.ackermann(speed, math.radians(steering))
    s = replaced(rec.scenario, motion=motion)
    e = ramf.evaluate(ramf.run(s, name, seed=seed), s, times=rec.times, reference=rec.reference)
    return speed, steering, name, seed, e["ate_rmse_aligned_m"], e["landmarks_estimated"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1-8", help="particle seeds, FIRST-LAST")
    parser.add_argument(
        "--settings",
        default="0.5/1,1/1,0.5/2,1/2,1/3",
        help="comma list of SPEED/STEERING: σ_speed [m/s] / σ_steering [deg]",
    )
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    data = os.environ["RAMF_DATA"]
    first, last = (int(x) for x in args.seeds.split("-"))
    settings = [tuple(float(x) for x in s.split("/")) for s in args.settings.split(",")]
    jobs = [(data, v, st, f, 1) for v, st in settings for f in JOINT_FILTERS]
    jobs += [
        (data, v, st, f, k)
        for v, st in settings
        for f in PARTICLE_FILTERS
        for k in range(first, last + 1)
    ]
    os.environ.setdefault("RAYON_NUM_THREADS", "1")
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(one, jobs))
    print(f"aligned ATE against GPS, m: mean (worst) · landmarks; particle seeds {args.seeds}")
    print("| filter | " + " | ".join(f"{v:g} m/s, {st:g}°" for v, st in settings) + " |")
    print("| --- |" + " --- |" * len(settings))
    means: dict[tuple[float, float], list[float]] = {s: [] for s in settings}
    for name in JOINT_FILTERS + PARTICLE_FILTERS:
        cells = []
        for v, st in settings:
            runs = [r for r in rows if r[:3] == (v, st, name)]
            ate = [r[4] for r in runs]
            landmarks = statistics.mean(r[5] for r in runs)
            means[(v, st)].append(statistics.mean(ate))
            worst = f" ({max(ate):.1f})" if len(ate) > 1 else ""
            cells.append(f"{statistics.mean(ate):.2f}{worst} · {landmarks:.0f}")
        print(f"| {name} | " + " | ".join(cells) + " |")
    geometric = [math.exp(statistics.mean(math.log(a) for a in means[s])) for s in settings]
    print("| geometric mean of the five | " + " | ".join(f"{g:.2f}" for g in geometric) + " |")


if __name__ == "__main__":
    main()
