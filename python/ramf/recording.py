"""A Rerun recording of a run (the optional extra ``ramf[viz]``; ``rerun FILE.rrd`` opens it).

On the timeline ``step`` (0 … T): the true pose (where known), and per filter its pose with
its 95% covariance ellipse and the readings of that step's scan, drawn from the estimated
pose to where they place their landmark and coloured by the map landmark they were
associated with (grey: not used). Static: the true landmarks and path, each filter's whole
estimated path; at the last step each filter's final map with its ellipses. Entities:
``truth/{landmarks,path,pose}`` and ``<filter>/{path,pose,pose_ellipse,readings,map,
map_ellipses}``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from . import _core
from .errors import InputError
from .plot import CHI2_2DOF_95, ellipse_points

INSTALL_HINT = "--rerun needs the Rerun SDK: pip install 'rerun-sdk>=0.24' (the extra ramf[viz])"


def available() -> bool:
    """Whether the Rerun SDK can be imported."""
    try:
        import rerun  # noqa: F401
    except ImportError:
        return False
    return True


def check(path: Path) -> None:
    """Refuses, before any work, a recording that cannot be written: no SDK, or a path
    whose folder cannot take it."""
    if not available():
        raise InputError(INSTALL_HINT)
    if path.is_dir() or not path.parent.is_dir():
        raise InputError(f"--rerun: {path} is a folder or its folder does not exist")


def record(
    path: str | Path,
    scenario: _core.Scenario,
    results: Sequence[_core.RunResult],
) -> None:
    """Writes the recording of ``results`` (runs on ``scenario``) to ``path`` (.rrd)."""
    import rerun as rr

    rec = rr.RecordingStream("ramf", recording_id=f"{scenario.name}")
    rec.save(str(path))
    truth = scenario.true_poses
    if len(scenario.landmarks):
        rec.log("truth/landmarks", rr.Points2D(scenario.landmarks, radii=0.4), static=True)
    if len(truth) > 1:
        rec.log("truth/path", rr.LineStrips2D([truth[:, :2]]), static=True)
    for r in results:
        rec.log(f"{r.estimator}/path", rr.LineStrips2D([r.poses[:, :2]]), static=True)
    obs = scenario.observations
    sensor = scenario.sensor
    steps = len(results[0].poses) if results else len(truth)
    for k in range(steps):
        rec.set_time("step", sequence=k)
        if len(truth) > 1:
            rec.log("truth/pose", rr.Points2D(truth[k : k + 1, :2], radii=0.5))
        scan = np.flatnonzero(obs[:, 0] == k)
        for r in results:
            x, p = r.poses[k], r.pose_covs[k]
            rec.log(f"{r.estimator}/pose", rr.Points2D(x[None, :2], radii=0.5))
            if np.isfinite(p).all():
                rec.log(
                    f"{r.estimator}/pose_ellipse",
                    rr.LineStrips2D([ellipse_points(x[:2], p[:2, :2], CHI2_2DOF_95)]),
                )
            if scan.size:
                ends = [sensor.inverse(x, obs[i, 1:3]) for i in scan]
                ids = r.associations[scan]
                rec.log(
                    f"{r.estimator}/readings",
                    rr.LineStrips2D(
                        [[x[:2], e] for e in ends],
                        class_ids=np.where(ids >= 0, ids % 2**16, 0).astype(np.uint16),
                        colors=[(128, 128, 128) if i < 0 else (220, 60, 40) for i in ids],
                    ),
                )
    for r in results:
        if len(r.landmark_means):
            rec.log(f"{r.estimator}/map", rr.Points2D(r.landmark_means, radii=0.4))
            rec.log(
                f"{r.estimator}/map_ellipses",
                rr.LineStrips2D(
                    [
                        ellipse_points(m, c)
                        for m, c in zip(r.landmark_means, r.landmark_covs, strict=True)
                    ]
                ),
            )
    rec.flush()
