"""The README reproduces itself (#16): its Python snippet runs as written and its metrics
are the row the CLI prints for the same scenario and seed."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from ramf.experiment import run_experiment
from ramf.sources import load

README = Path(__file__).resolve().parent.parent / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_the_python_snippet_gives_the_cli_row():
    (snippet,) = python_blocks()
    scope: dict = {}
    exec(compile(snippet, "README.md", "exec"), scope)  # noqa: S102 - the README's own code
    cli = run_experiment(load("paper-sim2", 1), ["ramf"], seed=1)["filters"]["ramf"]
    for key, value in scope["metrics"].items():
        if key not in ("runtime_s", "step_mean_us"):
            assert cli[key] == value, key
    assert scope["mean"].shape == (3,) and scope["cov"].shape == (3, 3)
    assert len(scope["ids"]) == (scope["obs"][:, 0] == scope["scenario"].steps).sum()


def test_the_table_row_is_the_readme_s():
    cli = run_experiment(load("paper-sim2", 1), ["ramf"], seed=1)["filters"]["ramf"]
    row = next(line for line in README.read_text().splitlines() if line.startswith("| ramf |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == f"{cli['ate_rmse_m']:.1f}"
    assert cells[2] == f"{cli['ate_rmse_aligned_m']:.2f}"
    assert cells[3] == f"{cli['map_rmse_aligned_m']:.3f}"
    assert cells[4] == f"{cli['landmarks_estimated']} / {cli['landmarks_matched']}"


@pytest.mark.parametrize("block", range(len(python_blocks())))
def test_every_snippet_is_valid_python(block):
    compile(python_blocks()[block], "README.md", "exec")
