"""A long RAMF run: resident memory must stay flat once the map is built.

    python benchmarks/long_run.py [--steps 1000000] [--estimator ramf] [--fusion-model distances]

The paper's Sim I world, maximum-likelihood association. The filter is driven through the
step interface (a batch run would keep every step's result), the same 144 simulated steps
fed over and over (the true path is a closed circle). Prints resident memory, map size
and time per step every 10% of the run (each report also fuses the whole map once).
"""

from __future__ import annotations

import argparse
import time

import ramf


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * 4096 / 2**20


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--estimator", default="ramf")
    p.add_argument(
        "--fusion",
        default="loop",
        help="RAMF's fusion schedule",
    )
    p.add_argument(
        "--fusion-model",
        default="distances",
        choices=["distances", "scans"],
        help="RAMF's fusion model: distances (default here: the relative map's memory is "
        "O(pairs), flat once the map is built) or scans (ramf's default: every scan is "
        "kept, so memory and whole-map fusion time grow with the run)",
    )
    args = p.parse_args()
    # The paper's world and noise (Sim I), its 2-lap scenario repeated: a long run whose
    # map must stop growing once the circle has been driven. (On a 20 m lattice a larger
    # loop drifts past half a cell before it closes, and association aliases.)
    world = ramf.paper_world(1)
    chunk = world.simulate(0)
    scans = [
        chunk.observations[chunk.observations[:, 0] == k + 1][:, 1:3] for k in range(chunk.steps)
    ]
    ramf_options = {"fusion": args.fusion, "fusion_model": args.fusion_model}
    options = {"ramf_options": ramf_options} if args.estimator.startswith("ramf") else {}
    f = ramf.Filter(
        args.estimator, chunk.motion, chunk.sensor, chunk.initial_pose, seed=1, **options
    )
    print(f"{args.estimator}: paper-sim1 world, {chunk.steps} steps repeated, {args.steps} steps")
    print(f"{'steps':>9} {'RSS MB':>8} {'landmarks':>9} {'µs/step':>8}")
    report_every = max(args.steps // 10, 1)
    start = time.perf_counter()
    last = start
    for k in range(args.steps):
        i = k % chunk.steps
        f.predict(chunk.controls[i])
        f.update(scans[i])
        if (k + 1) % report_every == 0:
            now = time.perf_counter()
            n = len(f.estimate()["landmark_ids"])
            print(
                f"{k + 1:>9} {rss_mb():8.1f} {n:>9} {(now - last) / report_every * 1e6:8.1f}",
                flush=True,
            )
            last = now
    print(f"total {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
