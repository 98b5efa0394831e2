"""Random valid worlds × every estimator: where a filter stops, or ends far behind dead reckoning.

    python experiments/random_worlds.py --worlds 300 [--first 0] [--jobs 2] [--out rows.jsonl]
    python experiments/random_worlds.py --show 157 > world.toml   # one world's scenario file

World w is drawn by numpy's generator seeded with w: a layout (uniform, clusters 0.3-3 m
across, a grid 2-20 m apart, a line; 3-60 landmarks in a 20-100 m box), a path (a circle
or 2-5 waypoints), odometry or unicycle noise, a sensor (range 5-30 m, minimum range 0-2
m, view 60-360°, σ_r 0.05-0.5 m, σ_b 0.5-5°, P_D 0.7-1, clutter 0-2 a scan) and 40-200
steps; the scenario and the runs use seed w. Every estimator runs with the true ids and
with its default association. Printed: the runs that stopped, by estimator and message,
and the runs whose ATE exceeds twice dead reckoning's and lies 0.5 m or more above it.
A run that stops on a valid world is a defect unless its message says why the filter
cannot go on; a run behind dead reckoning is worth a look with more seeds (one seed's
dead reckoning can be lucky).
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import ramf
from ramf.errors import RamfError

ESTIMATORS = ("ekf", "ukf", "fastslam1", "fastslam2", "ramf", "ramf-paper")


def world(w: int) -> str:
    """World w's scenario file."""
    rng = np.random.default_rng(w)
    kind = str(rng.choice(["uniform", "clusters", "grid", "line"]))
    n = int(rng.integers(3, 60))
    half = float(rng.choice([10, 25, 50]))
    if kind == "uniform":
        pts = rng.uniform(-half, half, (n, 2))
    elif kind == "clusters":
        centres = rng.uniform(-half, half, (max(1, n // 4), 2))
        members = centres[rng.integers(0, len(centres), n)]
        pts = members + rng.normal(0, float(rng.choice([0.3, 1.0, 3.0])), (n, 2))
    elif kind == "grid":
        spacing = float(rng.choice([2.0, 5.0, 10.0, 20.0]))
        k = math.ceil(math.sqrt(n))
        g = (np.arange(k) - (k - 1) / 2) * spacing
        pts = np.array([(x, y) for x in g for y in g])
    else:
        pts = np.stack([np.linspace(-half, half, n), np.full(n, rng.uniform(-3, 3))], 1)
    path: dict[str, object]
    if rng.random() < 0.5:
        path = {
            "kind": "circle",
            "radius": float(rng.choice([3.0, 10.0, 20.0, 40.0])),
            "step_length": float(rng.choice([0.5, 1.0, 2.0])),
            "laps": float(rng.choice([1.0, 2.0])),
        }
    else:
        points = np.round(rng.uniform(-half, half, (int(rng.integers(2, 6)), 2)), 3)
        path = {
            "kind": "waypoints",
            "points": points.tolist(),
            "step_length": float(rng.choice([0.5, 1.0, 2.0])),
            "max_turn_deg": float(rng.choice([10.0, 30.0, 90.0])),
        }
    motion: dict[str, object]
    if rng.random() < 0.5:
        motion = {
            "model": "odometry",
            "sigma_rotation_deg": float(rng.choice([0.5, 2.0, 5.0, 10.0])),
            "sigma_translation": float(rng.choice([0.02, 0.1, 0.5])),
        }
    else:
        motion = {
            "model": "unicycle",
            "sigma_velocity": float(rng.choice([0.02, 0.1, 0.3])),
            "sigma_angular_velocity_deg": float(rng.choice([0.5, 2.0, 5.0])),
        }
    sensor = {
        "max_range": float(rng.choice([5.0, 10.0, 20.0, 30.0])),
        "min_range": float(rng.choice([0.0, 0.5, 2.0])),
        "field_of_view_deg": float(rng.choice([60.0, 120.0, 180.0, 360.0])),
        "sigma_range": float(rng.choice([0.05, 0.2, 0.5])),
        "sigma_bearing_deg": float(rng.choice([0.5, 2.0, 5.0])),
        "detection_probability": float(rng.choice([0.7, 0.9, 1.0])),
        "clutter_rate": float(rng.choice([0.0, 0.0, 0.5, 2.0])),
    }
    steps = int(rng.integers(40, 200))

    def table(name: str, body: dict) -> str:
        return f"[{name}]\n" + "".join(f"{k} = {json.dumps(v)}\n" for k, v in body.items())

    return (
        f"# random_worlds.py world {w}: {kind} layout, {path['kind']} path\n"
        f'name = "random-{w}"\nsteps = {steps}\n'
        + table("landmarks", {"points": np.round(pts, 3).tolist()})
        + table("path", path)
        + table("motion", motion)
        + table("sensor", sensor)
    )


def run_world(w: int) -> dict:
    with tempfile.TemporaryDirectory() as d:
        file = Path(d) / f"random-{w}.toml"
        file.write_text(world(w))
        scenario = ramf.load_scenario(file, seed=w)
    row: dict = {"world": w, "dr": ramf.evaluate(ramf.run(scenario, "dr", seed=w), scenario)}
    for estimator in ESTIMATORS:
        for mode, options in (("known", {"known_correspondences": True}), ("default", {})):
            try:
                result = ramf.run(scenario, estimator, seed=w, **options)
                row[f"{estimator}/{mode}"] = ramf.evaluate(result, scenario)
            except RamfError as e:
                row[f"{estimator}/{mode}"] = str(e)
    return row


def report(rows: list[dict]) -> None:
    stopped: collections.Counter = collections.Counter()
    behind = collections.defaultdict(list)
    for row in rows:
        dr = row["dr"]["ate_rmse_m"]
        for key, value in row.items():
            if "/" not in key:
                continue
            if isinstance(value, str):
                message = value.split(": ", 1)[-1]
                stopped[(key, message[:90])] += 1
                continue
            ate = value["ate_rmse_m"]
            if ate > 2 * dr and ate - dr >= 0.5:
                behind[key].append(f"{row['world']} ({ate:.1f} m, dead reckoning {dr:.1f})")
    print(f"{len(rows)} worlds")
    print("runs that stopped:" if stopped else "runs that stopped: none")
    for (key, message), n in stopped.most_common():
        print(f"  {key}: {n} × {message}")
    print("runs with ATE > 2× dead reckoning's (world, ATE):")
    for key in sorted(behind):
        print(f"  {key}: {len(behind[key])}  {', '.join(behind[key][:6])}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--worlds", type=int, default=300)
    p.add_argument("--first", type=int, default=0)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", type=Path, help="also write each world's row here (JSON lines)")
    p.add_argument("--show", type=int, metavar="W", help="print world W's scenario file")
    args = p.parse_args()
    if args.show is not None:
        sys.stdout.write(world(args.show))
        return
    worlds = range(args.first, args.first + args.worlds)
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(run_world, worlds))
    if args.out:
        args.out.write_text("".join(json.dumps(r) + "\n" for r in rows))
    report(rows)


if __name__ == "__main__":
    main()
