"""Files a run writes: summary.json, TUM trajectories, map CSVs, the metrics table.

Every file is written to a temporary name and renamed into place, so a killed run never
leaves a half-written file behind.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from . import _core
from .metrics import METRICS


def write_atomic(path: Path, text: str) -> None:
    """Writes ``text`` to ``path`` through a temporary file and an atomic rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def summary_json(summary: Mapping[str, Any]) -> str:
    """summary.json's text; NaN and infinity become null (strict JSON has neither)."""

    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, Mapping):
            return {k: clean(x) for k, x in v.items()}
        return v

    return json.dumps(clean(summary), indent=2, allow_nan=False) + "\n"


def tum_text(result: _core.RunResult, timestamps: np.ndarray | None = None) -> str:
    """The trajectory as TUM lines ``t x y z qx qy qz qw`` (z = 0, yaw as a quaternion).

    Without timestamps the step index k is the time.
    """
    poses = result.poses
    t = np.arange(len(poses), dtype=float) if timestamps is None else timestamps
    half = 0.5 * poses[:, 2]
    lines = [
        f"{tk:.6f} {x:.9f} {y:.9f} 0 0 0 {math.sin(h):.12f} {math.cos(h):.12f}"
        for tk, (x, y, _), h in zip(t, poses, half, strict=True)
    ]
    return "\n".join(lines) + "\n"


def map_csv_text(result: _core.RunResult) -> str:
    """The final map as CSV ``id,x,y,cov_xx,cov_xy,cov_yy``."""
    rows = ["id,x,y,cov_xx,cov_xy,cov_yy"]
    for i, m, c in zip(
        result.landmark_ids, result.landmark_means, result.landmark_covs, strict=True
    ):
        rows.append(f"{i},{m[0]:.9g},{m[1]:.9g},{c[0, 0]:.9g},{c[0, 1]:.9g},{c[1, 1]:.9g}")
    return "\n".join(rows) + "\n"


COLUMNS: list[tuple[str, str, str]] = [(m.key, m.column, m.fmt) for m in METRICS if m.column]
"""The stdout table: (summary key, column header, format)."""


def table(filters: Mapping[str, Mapping[str, Any]]) -> str:
    """A plain-text table with one row per filter; ``–`` where a metric does not apply."""
    header = ["filter"] + [h for _, h, _ in COLUMNS]
    body = [
        [name] + ["–" if m.get(k) is None else fmt.format(m[k]) for k, _, fmt in COLUMNS]
        for name, m in filters.items()
    ]
    widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]
    lines = [
        "  ".join(
            c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in [header, *body]
    ]
    return "\n".join(lines)
