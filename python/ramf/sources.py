"""Where a run's data come from: one name, one :func:`load`.

A name is a paper simulation (``paper-sim1``, ``paper-sim2``, ``paper-noiseless``), a
scenario file (``*.toml``, :mod:`ramf.scenarios`) or a dataset (``kind:DIR...``,
:data:`ramf.datasets.DATASETS`).
"""

from __future__ import annotations

from pathlib import Path

from . import _core
from .datasets import DATASETS, Recording, is_dataset_name, recording_by_name
from .scenarios import PAPER_SCENARIOS, scenario_by_name


def load(name: str, seed: int = 0) -> Recording | _core.Scenario:
    """The recording a dataset name gives, or the scenario a simulation name gives,
    simulated with ``seed`` (datasets ignore it)."""
    return recording_by_name(name) if is_dataset_name(name) else scenario_by_name(name, seed)


def scenario_of(source: Recording | _core.Scenario) -> _core.Scenario:
    """What the estimators run on."""
    return source.scenario if isinstance(source, Recording) else source


def stem(name: str, source: Recording | _core.Scenario) -> str:
    """A short name for output folders: the scenario's own name for datasets, the name
    (a file's stem) otherwise."""
    return source.scenario.name if isinstance(source, Recording) else Path(name).stem


def names_help() -> str:
    """The accepted names, for help texts: ``paper-noiseless | ... | victoria:DIR | ...``."""
    return " | ".join([*PAPER_SCENARIOS, "FILE.toml", *(d.usage for d in DATASETS.values())])
