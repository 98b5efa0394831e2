"""Writes the association suite's worlds (python/ramf/sweeps/suite/*.toml).

The random and clustered layouts are drawn once here, from a fixed generator, and stored
as point lists, so a world file is the whole world and needs no code to be read.

    python experiments/suite_worlds.py   # rewrites the files (the same bytes each time)
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parents[1] / "python" / "ramf" / "sweeps" / "suite"

# The paper's circle (RAMF.md §7): 5 m steps turning 5°, two laps of 72 steps.
CIRCLE = f"""[path]
kind = "circle"
center = [0, 0]
radius = {5 / (2 * math.sin(math.radians(2.5))):.6f}
step_length = 5
laps = 2
"""

SIM1 = """[motion]
model = "paper_step"
sigma_distance = 0.5
sigma_turn_deg = 2
"""

SIM2 = """[motion]
model = "paper_step"
sigma_distance = 1
sigma_turn_deg = 10
"""


def sensor(fov_deg: float = 360, extra: str = "") -> str:
    """The paper's sensor (25 m, σ_r 0.2 m, σ_b 1°, 1° beams), with ``fov_deg``."""
    return f"""[sensor]
max_range = 25
min_range = 2
field_of_view_deg = {fov_deg:g}
beam_resolution_deg = 1
sigma_range = 0.2
sigma_bearing_deg = 1
{extra}"""


def points(xy: np.ndarray) -> str:
    rows = ",\n".join(f"  [{x:.2f}, {y:.2f}]" for x, y in xy)
    return f"[landmarks]\npoints = [\n{rows},\n]\n"


def paper_grid() -> str:
    return "[landmarks]\ngrid = { x = [-80, 80], y = [-80, 80], spacing = 20 }\n"


def random_layout(rng: np.random.Generator) -> np.ndarray:
    """70 landmarks uniform over the paper's 160 m square, none closer than 4 m to another
    (so that every one is resolvable: 4 m is 20 σ_r and, at 25 m, 9 σ of the bearing)."""
    out: list[np.ndarray] = []
    while len(out) < 70:
        p = rng.uniform(-80, 80, 2)
        if all(np.linalg.norm(p - q) >= 4 for q in out):
            out.append(p)
    return np.array(out)


def clustered_layout(rng: np.random.Generator) -> np.ndarray:
    """20 clusters of 3 landmarks, 1-3 m from each other inside a cluster, the clusters
    at least 15 m apart, within 30 m of the circle so the sensor sees them."""
    radius = 5 / (2 * math.sin(math.radians(2.5)))
    centres: list[np.ndarray] = []
    while len(centres) < 20:
        a, r = rng.uniform(0, 2 * math.pi), radius + rng.uniform(-25, 25)
        c = np.array([r * math.cos(a), r * math.sin(a)])
        if all(np.linalg.norm(c - q) >= 15 for q in centres):
            centres.append(c)
    out = []
    for c in centres:
        members: list[np.ndarray] = [c]
        while len(members) < 3:
            p = c + rng.uniform(-3, 3, 2)
            gaps = [np.linalg.norm(p - q) for q in members]
            if min(gaps) >= 1 and max(gaps) <= 3:
                members.append(p)
        out.extend(members)
    return np.array(out)


def long_loop(rng: np.random.Generator) -> tuple[str, np.ndarray]:
    """A 400 m × 100 m rectangle driven once, back past the start for 60 m so the loop
    closes only at the end; 80 landmarks within 15 m of the path."""
    corners = [(0, 0), (400, 0), (400, 100), (0, 100), (0, 0), (60, 0)]
    path = f"""[path]
kind = "waypoints"
points = {[list(c) for c in corners]}
step_length = 2
max_turn_deg = 15
laps = 1
"""
    perimeter = np.array([0, 400, 500, 900, 1000])
    out = []
    while len(out) < 80:
        s = rng.uniform(0, 1000)
        k = int(np.searchsorted(perimeter, s, side="right")) - 1
        a, b = np.array(corners[k], float), np.array(corners[k + 1], float)
        t = (s - perimeter[k]) / np.linalg.norm(b - a)
        normal = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
        p = a + t * (b - a) + normal * rng.uniform(-15, 15)
        if np.linalg.norm(p - (a + t * (b - a))) >= 3 and all(
            np.linalg.norm(p - q) >= 4 for q in out
        ):
            out.append(p)
    return path, np.array(out)


def main() -> None:
    rng = np.random.default_rng(20261215)
    OUT.mkdir(parents=True, exist_ok=True)
    loop_path, loop_points = long_loop(rng)
    worlds = {
        "random": (
            "70 landmarks placed at random (>= 4 m apart) over the paper's square, the\n"
            "paper's circle, sensor and Sim I noise: association without a lattice's regularity.",
            points(random_layout(rng)) + CIRCLE + SIM1 + sensor(),
        ),
        "clustered": (
            "20 clusters of 3 landmarks 1-3 m apart (5-15 sigma_r: resolvable, but within\n"
            "the pose error of a few steps of Sim I noise): the neighbour inside a cluster is\n"
            "the tempting wrong match.",
            points(clustered_layout(rng)) + CIRCLE + SIM1 + sensor(),
        ),
        "sparse-grid-180": (
            "A 35 m grid (25 landmarks) seen by a forward 180-degree sensor of 25 m: few\n"
            "landmarks a scan, often one or none, so a wrong match is hard to outvote.",
            "[landmarks]\ngrid = { x = [-70, 70], y = [-70, 70], spacing = 35 }\n"
            + CIRCLE
            + SIM1
            + sensor(180),
        ),
        "long-loop": (
            "A 1 km rectangular loop closed once at the end (2 m steps, odometry-like noise,\n"
            "80 landmarks along the path): the drift at the closure is metres, and the\n"
            "first landmarks must be recognised, not started again.",
            points(loop_points)
            + loop_path
            + '[motion]\nmodel = "paper_step"\nsigma_distance = 0.1\nsigma_turn_deg = 1\n'
            + sensor(180),
        ),
        "clutter": (
            "The paper's world and Sim I noise with a sensor that misses 20% of the landmarks\n"
            "in view and reports 2 false detections a scan: what landmark bookkeeping must\n"
            "survive.",
            paper_grid()
            + CIRCLE
            + SIM1
            + sensor(360, "detection_probability = 0.8\nclutter_rate = 2\n"),
        ),
        "paper-180": (
            "The paper's Sim II (its grid, circle and noise) with a forward 180-degree sensor:\n"
            "half the landmarks a scan under the paper's heavy motion noise.",
            paper_grid() + CIRCLE + SIM2 + sensor(180),
        ),
    }
    for name, (what, body) in worlds.items():
        header = "".join(f"# {line}\n" for line in what.splitlines())
        text = f'{header}# Written by experiments/suite_worlds.py.\nname = "suite-{name}"\n\n'
        (OUT / f"{name}.toml").write_text(text + body.replace("\n[", "\n\n["))
        print(OUT / f"{name}.toml")


if __name__ == "__main__":
    main()
