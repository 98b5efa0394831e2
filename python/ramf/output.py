"""Files a run writes: summary.json, TUM trajectories, map CSVs, the metrics table.

Every file is written to a temporary name and renamed into place, so a killed run never
leaves a half-written file behind; a run's folder is written whole beside its target and
renamed into place (:func:`write_run_folder`), so it never mixes two runs. Files and
folders get the modes the umask gives.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from . import _core
from .metrics import METRICS


def umask() -> int:
    """The process's umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextmanager
def replacing(path: Path) -> Iterator[Path]:
    """A temporary file beside ``path`` to write, renamed onto ``path`` when the block
    ends and removed if it raises: readers see the old file or the new one, never half of
    one. The file gets mode 0666 less the umask, as an ordinary ``open`` would give it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    tmp = Path(name)
    try:
        os.fchmod(fd, 0o666 & ~umask())
        os.close(fd)
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomic(path: Path, text: str) -> None:
    """Writes ``text`` to ``path`` through :func:`replacing`."""
    with replacing(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="\n")


RUN_MARKER = "summary.json"
"""The file that makes a folder a ramf run's (one a new run may replace)."""


def check_run_folder(out: Path) -> None:
    """Refuses, before any work, an ``out`` that cannot take a run: a file, a folder of
    other files (never deleted), or a place that cannot be written. Raises OSError's
    message as :class:`~ramf.errors.InputError` naming ``out``."""
    from .errors import InputError

    try:
        if out.exists() and not out.is_dir():
            raise InputError(f"--out: {out} exists and is not a folder")
        if out.is_dir() and any(out.iterdir()) and not (out / RUN_MARKER).is_file():
            raise InputError(
                f"--out: {out} holds files that are not a ramf run's; choose an empty or new folder"
            )
        out.parent.mkdir(parents=True, exist_ok=True)
        os.rmdir(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}."))
    except OSError as e:
        raise InputError(f"--out: cannot write {out} ({e.strerror or e})") from None


def write_run_folder(out: Path, write: Callable[[Path], None]) -> None:
    """Calls ``write(folder)`` on a new folder beside ``out`` and renames it into place,
    replacing a previous run's folder whole: ``out`` holds one run's files or the last
    complete run's, never a mix or a partial set (a full disk fails before the rename)."""
    stage = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.new."))
    try:
        os.chmod(stage, 0o777 & ~umask())
        write(stage)
        old = None
        if out.exists():
            old = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.old."))
            os.replace(out, old / out.name)
        os.replace(stage, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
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
