"""Figures in the paper's style: true landmarks ``o``, estimated landmarks ``+`` with 95%
ellipses, estimated path ``•``, true path as a line; panels lettered (a), (b), ... and one
legend for the whole figure. The only module importing matplotlib.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import _core

if TYPE_CHECKING:
    from matplotlib.artist import Artist

TITLES = {
    "dr": "path without correction",
    "ekf": "EKF-SLAM",
    "ukf": "UKF-SLAM",
    "fastslam1": "FastSLAM 1.0",
    "fastslam2": "FastSLAM 2.0",
    "ramf": "RAMF",
    "ramf-paper": "RAMF (as printed)",
    "gtsam": "smoothing (GTSAM)",
}

CHI2_2DOF_95 = 5.991  # the 2σ-equivalent ellipse of a 2-D Gaussian holds 95%


def ellipse_points(mean: np.ndarray, cov: np.ndarray, scale2: float = CHI2_2DOF_95) -> np.ndarray:
    """Points of the ellipse (x - μ)ᵀ P⁻¹ (x - μ) = scale2."""
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    t = np.linspace(0, 2 * np.pi, 40)
    circle = np.stack([np.cos(t), np.sin(t)])
    return (vecs @ (np.sqrt(np.maximum(vals, 0) * scale2)[:, None] * circle)).T + mean


def figure(
    scenario: _core.Scenario,
    results: Sequence[_core.RunResult],
    metrics: Mapping[str, Mapping[str, object]] | None = None,
    path: str | Path | None = None,
    *,
    reference: np.ndarray | None = None,
    times: np.ndarray | None = None,
):
    """One panel per result (two columns, as the paper's Fig. 9); saved to ``path`` if given.

    ``reference`` (rows t, x, y: GPS) is drawn aligned onto each estimated path, as the
    aligned ATE compares them, using the poses' ``times``.

    Returns the matplotlib figure.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = max(len(results), 1)
    cols = 1 if n == 1 else 2
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(
        rows, cols, figsize=(5.2 * cols, 5.0 * rows + 0.8), squeeze=False, layout="constrained"
    )
    truth = scenario.true_poses
    landmarks = scenario.landmarks
    for index, (ax, result) in enumerate(zip(axes.flat, results, strict=False)):
        if len(landmarks):
            ax.plot(
                landmarks[:, 0],
                landmarks[:, 1],
                "o",
                mfc="none",
                mec="k",
                ms=6,
                label="true landmarks",
            )
        if len(truth) > 1:
            ax.plot(truth[:, 0], truth[:, 1], "-", color="0.6", lw=1, label="true path")
        poses = result.poses
        if reference is not None and times is not None and len(truth) <= 1:
            gps = _aligned_reference(poses, times, reference)
            ax.plot(gps[:, 0], gps[:, 1], ".", color="0.6", ms=1, label="GPS (aligned)")
        dot = 4 if len(poses) < 2000 else 1
        ax.plot(poses[:, 0], poses[:, 1], ".", color="tab:blue", ms=dot, label="estimated path")
        means = result.landmark_means
        if len(means):
            label: str | None = "95% ellipses (χ²₂ = 5.99)"
            for m, c in zip(means, result.landmark_covs, strict=True):
                if not np.all(np.isfinite(c)):
                    continue
                e = ellipse_points(m, c)
                ax.plot(e[:, 0], e[:, 1], "-", color="tab:red", lw=0.6, label=label)
                label = None
            ax.plot(
                means[:, 0], means[:, 1], "+", color="tab:red", ms=7, label="estimated landmarks"
            )
        title = f"({chr(ord('a') + index)}) {TITLES.get(result.estimator, result.estimator)}"
        m = (metrics or {}).get(result.estimator, {})
        if m.get("ate_rmse_m") is not None:
            title += f"\nATE (unaligned) {m['ate_rmse_m']:.2f} m"
        elif m.get("ate_rmse_aligned_m") is not None:
            title += f"\nATE (aligned to GPS) {m['ate_rmse_aligned_m']:.1f} m"
        ax.set_title(title, fontsize=10)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, lw=0.3)
    for ax in list(axes.flat)[len(results) :]:
        ax.set_visible(False)
    marks: dict[str, Artist] = {}
    for ax in list(axes.flat)[: len(results)]:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            marks.setdefault(label, handle)
    if marks:
        fig.legend(marks.values(), marks.keys(), loc="outside lower center", ncols=3, fontsize=8)
    fig.suptitle(scenario.name)
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def _aligned_reference(poses: np.ndarray, times: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """The reference positions moved by the SE(2) transform that best fits them onto the
    estimate interpolated at the reference times."""
    from .metrics import align_se2

    ref = reference[(reference[:, 0] >= times[0]) & (reference[:, 0] <= times[-1])]
    at = np.column_stack(
        [np.interp(ref[:, 0], times, poses[:, 0]), np.interp(ref[:, 0], times, poses[:, 1])]
    )
    rotation, shift = align_se2(ref[:, 1:3], at)
    return ref[:, 1:3] @ rotation.T + shift
