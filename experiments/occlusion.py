"""How much the recordings' landmarks hide each other, and the radius `landmark_radius` the
loaders declare for it (docs/datasets.md, "Landmarks that hide each other").

MR.CLAM dataset 7, robots 1-5 pooled, from Vicon, the survey and the readings' own labels:
the detection rate of the landmark-steps in view (points: `landmark_radius = 0`), binned by
the lateral offset of the nearest nearer landmark from the line of sight (its range times
the sine of the bearing gap, within ±90°). Its radius: the offset at which the rate, in
1 cm bins from 0 to 20 cm, first reaches half the rate beyond 20 cm (linear between the bin
centres; the rule written before the loader declared it). Victoria Park, which has no
landmark truth: half the median diameter of the detections its loader keeps.

    RAMF_DATA=DIR python experiments/occlusion.py
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from ramf import _core
from ramf.datasets import VICTORIA_DIAMETER, VICTORIA_RANGE, load_mrclam, read_table

EDGES = np.r_[np.arange(0.0, 0.2001, 0.01), 0.4, np.inf]


def lateral_offsets(s: _core.Scenario) -> np.ndarray:
    """(steps, landmarks): each landmark's line of sight to the nearest nearer landmark."""
    x, landmarks = s.true_poses, s.landmarks
    ox, oy, _ = s.sensor.offset
    c, sn = np.cos(x[:, 2]), np.sin(x[:, 2])
    d = (
        landmarks[None, :, :]
        - np.stack([x[:, 0] + c * ox - sn * oy, x[:, 1] + sn * ox + c * oy], 1)[:, None, :]
    )
    r, b = np.hypot(d[..., 0], d[..., 1]), np.arctan2(d[..., 1], d[..., 0])
    gap = np.abs(np.angle(np.exp(1j * (b[:, None, :] - b[:, :, None]))))  # [step, i, j]
    nearer = (r[:, :, None] < r[:, None, :]) & (gap < np.pi / 2)
    offset = np.where(nearer, r[:, :, None] * np.sin(gap), np.inf)
    return offset.min(axis=1)


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    data = Path(os.environ.get("RAMF_DATA", "."))
    hits, steps = np.zeros(len(EDGES) - 1), np.zeros(len(EDGES) - 1)
    for robot in range(1, 6):
        s = load_mrclam(data / "mrclam-dataset7", robot).scenario
        if s.sensor.landmark_radius != 0:  # the steps in view must include the hidden ones
            raise SystemExit("MR.CLAM's loader declares a radius: measure with points")
        view = s.sensor.in_view(s.true_poses, s.landmarks)
        seen = np.zeros_like(view)
        labelled = s.observations[:, 3] >= 0
        seen[s.observations[labelled, 0].astype(int), s.observations[labelled, 3].astype(int)] = (
            True
        )
        k = np.digitize(lateral_offsets(s)[view], EDGES[1:-1])  # bin index, inf in the last
        np.add.at(hits, k, seen[view])
        np.add.at(steps, k, 1)
    rate = hits / np.maximum(steps, 1)
    print("| offset of the nearest nearer landmark | landmark-steps in view | detection rate |")
    print("| --- | --- | --- |")
    for a, b, n, p in zip(EDGES[:-1], EDGES[1:], steps, rate, strict=True):
        print(f"| {a:.2f}-{b:.2f} m | {int(n)} | {p:.4f} |")
    plateau = hits[-2:].sum() / steps[-2:].sum()
    centres, inner = EDGES[:20] + 0.005, rate[:20]
    first = int(np.argmax(inner >= plateau / 2))
    rho = (
        centres[first - 1]
        + (plateau / 2 - inner[first - 1]) / (inner[first] - inner[first - 1]) * 0.01
    )
    print(f"MR.CLAM: rate beyond 0.2 m {plateau:.4f}; half of it reached at {rho:.4f} m")
    detections = read_table(data / "victoria-park" / "rfsslam_preprocessed" / "measurements.dat", 4)
    r, diameter = detections[:, 1], detections[:, 3]
    kept = (r >= VICTORIA_RANGE[0]) & (r <= VICTORIA_RANGE[1])
    kept &= (diameter >= VICTORIA_DIAMETER[0]) & (diameter <= VICTORIA_DIAMETER[1])
    print(f"Victoria Park: median kept diameter {np.median(diameter[kept]):.4f} m")


if __name__ == "__main__":
    main()
