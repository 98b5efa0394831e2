"""Monte-Carlo sweeps: scenarios × estimators × parameters × seeds, on Dask.

A sweep file (TOML) names the grid; ``ramf sweep FILE`` runs it and stores one row per run
in ``OUT/results.parquet``. Example (the built-in ``noise-ladder``)::

    name = "noise-ladder"
    scenarios = ["paper-sim2"]           # paper-sim1 | paper-sim2 | paper-noiseless | *.toml
                                         # | a dataset: mrclam:DIR[:robotN] | victoria:DIR | ...
    filters = ["dr", "ukf", "ramf"]      # default: every estimator
    seeds = 50                           # seeds 0..49, or a list [3, 7, 11]
    runs_per_task = 16                   # runs batched into one Dask task (default 16)

    [parameters]                         # every combination of these lists
    particles = [100, 200]

    [ladder]                             # stepped together (equal lengths), crossed with
    sigma_turn_deg = [0, 7.5, 15]        # [parameters]
    sigma_distance = [0, 0.75, 1.5]

Parameters (:data:`PARAMETERS`): ``particles``, ``known_correspondences``,
``association`` (``"ml"`` or ``"jcbb"``), ``constellation``, ``landmark_existence``
(``"counts"`` or ``"evidence"``), ``existence_concentration`` (κ > 0; a sweep cannot set
None, a run that leaves it alone stores its estimator's default, None as null),
``gate_probability``, ``resample_threshold`` (passed to :func:`ramf.run`);
``sigma_distance`` [m] and ``sigma_turn_deg`` (the paper-step motion noise, simulated and
assumed by the filters); ``sigma_range`` [m], ``sigma_bearing_deg``,
``field_of_view_deg``, ``detection_probability`` and ``clutter_rate`` (the sensor). A value
given once (not as a list) is fixed.

The seed seeds the simulation and every estimator, as in ``ramf run``. A dataset
(``kind:DIR...``, :data:`ramf.datasets.DATASETS`) is read once per worker process and
scored as ``ramf run`` scores it (against its reference, e.g. Victoria Park's GPS); there
the seed seeds the estimators only, the sensor parameters set what the estimators assume
(the readings are the recording's), and the motion parameters, which set the paper-step
model, are refused. DIR, like a scenario file's path, is taken relative to the sweep file
unless absolute; on a cluster every worker must see it at the same path. A run that raises
is stored with its error message in the ``error`` column and the sweep goes on. Rows are
written in atomic batches (a temporary file renamed over ``results.parquet``), so an
interrupted sweep keeps every finished row and ``--resume`` runs only the missing ones.
Each row stores a digest of its estimator's defaults (``defaults_id``); ``--resume`` refuses
a file whose rows were made under other defaults than the installed version's.
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import itertools
import json
import math
import os
import re
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from . import __version__, _core, metrics
from .config import read_toml
from .datasets import Recording, is_dataset_name, recording_by_name
from .errors import InputError
from .metrics import evaluate
from .output import replacing
from .runner import check_options, option_defaults, ramf_defaults, run
from .scenarios import replaced, world_by_name

RESULTS = "results.parquet"
"""The file a sweep writes in its output folder."""


@dataclass(frozen=True)
class Parameter:
    """A sweepable parameter: its type, bounds and what it sets."""

    kind: type
    doc: str
    minimum: float | None = None  # inclusive
    maximum: float | None = None  # inclusive
    positive: bool = False  # strictly > 0
    below_one: bool = False  # strictly < 1

    def check(self, name: str, value: Any) -> Any:
        if self.kind is str:  # a named choice: the core checks the name
            if not isinstance(value, str):
                raise InputError(f"{name}: expected a name, got {value!r}")
            return value
        if self.kind is bool:
            if not isinstance(value, bool):
                raise InputError(f"{name}: expected true or false, got {value!r}")
            return value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(f"{name}: expected a number, got {value!r}")
        if self.kind is int and not isinstance(value, int):
            raise InputError(f"{name}: expected an integer, got {value!r}")
        if not math.isfinite(value):
            raise InputError(f"{name}: must be finite, got {value}")
        if self.positive and value <= 0:
            raise InputError(f"{name}: must be > 0, got {value}")
        if self.minimum is not None and value < self.minimum:
            raise InputError(f"{name}: must be >= {self.minimum}, got {value}")
        if self.maximum is not None and value > self.maximum:
            raise InputError(f"{name}: must be <= {self.maximum}, got {value}")
        if self.below_one and value >= 1:
            raise InputError(f"{name}: must be < 1, got {value}")
        return self.kind(value)


PARAMETERS: dict[str, Parameter] = {
    # Estimator options: their ranges are the core's (checked by check_options at load).
    "particles": Parameter(int, "particles of the particle filters"),
    "known_correspondences": Parameter(bool, "give the filters the true landmark ids"),
    "association": Parameter(str, "ml or jcbb: how readings are matched without ids"),
    "constellation": Parameter(bool, "match a scan far off its prediction as a whole"),
    "landmark_existence": Parameter(str, "counts or evidence: when landmarks are kept"),
    "existence_concentration": Parameter(
        float, "κ of each landmark's own detection rate (evidence)", positive=True
    ),
    "gate_probability": Parameter(float, "χ² gate mass of the association"),
    "resample_threshold": Parameter(float, "resample below this N_eff fraction"),
    "sigma_distance": Parameter(float, "σ of the distance per step [m] (paper-step)", minimum=0),
    "sigma_turn_deg": Parameter(float, "σ of the turn per step [deg] (paper-step)", minimum=0),
    "sigma_range": Parameter(float, "σ_r of the sensor [m]", positive=True),
    "sigma_bearing_deg": Parameter(float, "σ_b of the sensor [deg]", positive=True),
    "detection_probability": Parameter(
        float, "the chance a landmark in view is detected", positive=True, maximum=1
    ),
    "clutter_rate": Parameter(float, "false detections per scan", minimum=0, maximum=1e4),
    "field_of_view_deg": Parameter(
        float, "the sensor's field of view [deg]", positive=True, maximum=360
    ),
}
"""Every parameter a sweep may vary."""

RUN_PARAMETERS = (
    "particles",
    "known_correspondences",
    "association",
    "constellation",
    "landmark_existence",
    "existence_concentration",
    "gate_probability",
    "resample_threshold",
)


def run_defaults(estimator: str) -> dict[str, Any]:
    """What ramf.run uses for a parameter the sweep leaves alone (stored in its row)."""
    defaults = option_defaults(estimator)
    return {n: defaults[n] for n in RUN_PARAMETERS}


@functools.cache
def defaults_id(estimator: str) -> str:
    """A digest of every default ``estimator`` runs with: its options and, for a RAMF
    profile, its settings with and without ids. Stored in each row, so that ``--resume``
    refuses to complete a sweep with runs made under other defaults (a changed default
    leaves the run keys, which hold only the parameters the sweep sets, unchanged). Cached:
    the defaults are the installed build's."""
    defaults: dict[str, Any] = {"options": option_defaults(estimator)}
    if estimator in ("ramf", "ramf-paper"):
        defaults["ramf"] = [ramf_defaults(estimator, known) for known in (False, True)]
    text = json.dumps(defaults, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


MOTION_PARAMETERS = ("sigma_distance", "sigma_turn_deg")
SENSOR_PARAMETERS = (
    "sigma_range",
    "sigma_bearing_deg",
    "field_of_view_deg",
    "detection_probability",
    "clutter_rate",
)
WORLD_PARAMETERS = MOTION_PARAMETERS + SENSOR_PARAMETERS

METRICS: dict[str, str] = {m.key: m.arrow for m in metrics.METRICS}
"""The metric columns (the keys of summary.json) and their Arrow types."""

SWEEP_KEYS = ("name", "scenarios", "filters", "seeds", "runs_per_task", "parameters", "ladder")
BUILTIN = ("paper", "noise-ladder", "suite")


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep."""

    scenario: str
    estimator: str
    seed: int
    parameters: tuple[tuple[str, Any], ...]  # sorted by name

    @property
    def key(self) -> str:
        """A stable identity: what ``--resume`` compares."""
        params = json.dumps(dict(self.parameters), sort_keys=True)
        return f"{self.scenario}|{self.estimator}|{self.seed}|{params}"

    def world_key(self) -> tuple[Any, ...]:
        """What the scenario depends on (runs sharing it are batched together): a recording
        does not depend on the seed."""
        p = dict(self.parameters)
        seed = None if is_dataset_name(self.scenario) else self.seed
        return (self.scenario, tuple(p.get(n) for n in WORLD_PARAMETERS), seed)


@dataclass(frozen=True)
class Sweep:
    """A checked sweep file."""

    name: str
    scenarios: tuple[str, ...]
    filters: tuple[str, ...]
    seeds: tuple[int, ...]
    runs_per_task: int = 16
    grid: dict[str, list[Any]] = field(default_factory=dict)
    ladder: dict[str, list[Any]] = field(default_factory=dict)

    def parameter_sets(self) -> list[dict[str, Any]]:
        """The product of the grid's lists with the ladder's steps."""
        names = list(self.grid)
        combos = [
            dict(zip(names, values, strict=True))
            for values in itertools.product(*(self.grid[n] for n in names))
        ]
        if not self.ladder:
            return combos
        steps = len(next(iter(self.ladder.values())))
        rungs = [{n: v[i] for n, v in self.ladder.items()} for i in range(steps)]
        return [{**c, **r} for c in combos for r in rungs]

    def runs(self) -> list[RunSpec]:
        """Every run, ordered so that runs sharing a simulated scenario are adjacent."""
        specs = [
            RunSpec(s, f, seed, tuple(sorted(p.items())))
            for s in self.scenarios
            for p in self.parameter_sets()
            for seed in self.seeds
            for f in self.filters
        ]
        return specs


def builtin_path(name: str) -> Path:
    """The file of a built-in sweep (``paper``, ``noise-ladder``, ``suite``)."""
    return Path(str(resources.files("ramf") / "sweeps" / f"{name}.toml"))


def load_sweep(source: str | Path) -> Sweep:
    """Reads and checks a sweep file or a built-in name; every fault names file and key.

    Checks everything a run needs (estimators, scenario files, parameter bounds, that motion
    parameters meet a paper-step world) before any work starts.
    """
    if str(source) not in BUILTIN and not str(source).endswith(".toml"):
        raise InputError(
            f"unknown sweep '{source}' (built-ins: {', '.join(BUILTIN)}, or a sweep file *.toml)"
        )
    path = builtin_path(str(source)) if str(source) in BUILTIN else Path(source)
    where = str(source)
    data = read_toml(path, where)

    def fail(key: str, message: str) -> InputError:
        return InputError(f"{where}: {key}: {message}")

    for key in data:
        if key not in SWEEP_KEYS:
            raise fail(key, f"unknown key (known: {', '.join(SWEEP_KEYS)})")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9._-]*", name):
        # It names the default output folder sweeps/<name>: no separators, no "..".
        raise fail("name", f"expected letters, digits, '.', '_' or '-', got {name!r}")
    scenarios = _strings(data.get("scenarios"), "scenarios", fail)
    known = _core.estimators()
    filters = _strings(data.get("filters", list(known)), "filters", fail)
    for f in filters:
        if f not in known:
            raise fail("filters", f"unknown estimator '{f}' (available: {', '.join(known)})")
    if len(set(filters)) != len(filters):
        raise fail("filters", "an estimator is listed twice")
    seeds = _seeds(data.get("seeds"), fail)
    runs_per_task = data.get("runs_per_task", 16)
    if isinstance(runs_per_task, bool) or not isinstance(runs_per_task, int) or runs_per_task < 1:
        raise fail("runs_per_task", f"expected an integer >= 1, got {runs_per_task!r}")
    grid = _parameters(data.get("parameters", {}), "parameters", where)
    ladder = _parameters(data.get("ladder", {}), "ladder", where)
    if len({len(v) for v in ladder.values()}) > 1:
        raise fail("ladder", "every list must have the same length (they are stepped together)")
    both = set(grid) & set(ladder)
    if both:
        raise fail("ladder", f"{', '.join(sorted(both))} also in [parameters]")
    resolved = tuple(_relative_to(path.parent, s) for s in scenarios)
    for s in resolved:
        try:
            world = recording(s).scenario if is_dataset_name(s) else world_by_name(s)
        except InputError as e:
            raise fail("scenarios", str(e)) from None
        if set(MOTION_PARAMETERS) & (set(grid) | set(ladder)) and world.motion.kind != "paper_step":
            raise fail(
                "parameters",
                f"sigma_distance/sigma_turn_deg set the paper-step model, but {s} uses "
                f"{world.motion.kind}",
            )
    sweep = Sweep(name, resolved, tuple(filters), seeds, runs_per_task, grid, ladder)
    runs = len(sweep.scenarios) * len(sweep.filters) * len(seeds) * len(sweep.parameter_sets())
    if runs > MAX_RUNS:
        raise fail("seeds", f"{runs:,} runs; at most {MAX_RUNS:,} a sweep: split it into several")
    return sweep


def _relative_to(folder: Path, scenario: str) -> str:
    """A scenario file's path, or a dataset's folder (``kind:DIR[:...]``), taken relative to
    the sweep file's ``folder`` unless absolute; other names as they are."""
    if is_dataset_name(scenario):
        kind, _, rest = scenario.partition(":")
        directory, colon, tail = rest.partition(":")
        if directory and not Path(directory).is_absolute():
            return f"{kind}:{folder / directory}{colon}{tail}"
        return scenario
    if scenario.endswith(".toml") and not Path(scenario).is_absolute():
        return str(folder / scenario)
    return scenario


def _strings(value: Any, key: str, fail: Callable[[str, str], InputError]) -> list[str]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value):
        raise fail(key, "expected a non-empty list of names")
    return value


MAX_RUNS = 1_000_000
"""The most runs a sweep may have: its rows are held in memory (about 1 kB each) and
rewritten to results.parquet as they arrive."""

MAX_SEED = 2**63 - 1
"""Seeds are stored as int64 in results.parquet."""


def _seeds(value: Any, fail: Callable[[str, str], InputError]) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
        if not 1 <= value <= MAX_RUNS:
            raise fail("seeds", f"expected a count in 1..{MAX_RUNS:,}, got {value}")
        return tuple(range(value))
    if (
        isinstance(value, list)
        and 0 < len(value) <= MAX_RUNS
        and all(
            isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= MAX_SEED for s in value
        )
    ):
        if len(set(value)) != len(value):
            raise fail("seeds", "a seed is listed twice")
        return tuple(value)
    raise fail("seeds", f"expected a count or a list of seeds in 0..2^63-1, got {value!r}")


def _parameters(table: Any, section: str, where: str) -> dict[str, list[Any]]:
    if not isinstance(table, dict):
        raise InputError(f"{where}: {section}: expected a table")
    out: dict[str, list[Any]] = {}
    for name, values in table.items():
        label = f"{where}: {section}.{name}"
        if name not in PARAMETERS:
            raise InputError(f"{label}: unknown parameter (known: {', '.join(PARAMETERS)})")
        values = values if isinstance(values, list) else [values]
        if not values:
            raise InputError(f"{label}: empty list")
        out[name] = [PARAMETERS[name].check(label, v) for v in values]
        if name in RUN_PARAMETERS:
            for v in out[name]:
                try:
                    check_options("dr", **{name: v})
                except InputError as e:
                    raise InputError(f"{where}: {section}.{e}") from None
    return out


# --- running -------------------------------------------------------------------------------


def world_for(spec: RunSpec) -> _core.World:
    """The spec's world with its noise and sensor parameters applied."""
    p = dict(spec.parameters)
    world = world_by_name(spec.scenario)
    motion = None
    if any(n in p for n in MOTION_PARAMETERS):
        sigma_distance, sigma_turn, _ = world.motion.control_sigmas
        motion = _core.MotionModel.paper_step(
            p.get("sigma_distance", sigma_distance),
            math.radians(p["sigma_turn_deg"]) if "sigma_turn_deg" in p else sigma_turn,
        )
    return world.replace(motion=motion, sensor=_sensor_for(world.sensor, p))


def _sensor_for(sensor: _core.RangeBearingSensor, p: dict[str, Any]) -> Any:
    """``sensor`` with the sweep's sensor parameters in ``p`` applied (None: none given)."""
    if not any(n in p for n in SENSOR_PARAMETERS):
        return None
    degrees = {"sigma_bearing_deg": "sigma_bearing", "field_of_view_deg": "field_of_view"}
    changes: dict[str, Any] = {
        degrees.get(n, n): math.radians(v) if n in degrees else v
        for n, v in p.items()
        if n in SENSOR_PARAMETERS
    }
    return sensor.replace(**changes)


@functools.lru_cache(maxsize=8)
def recording(name: str) -> Recording:
    """A dataset by name, read once per process (a worker runs many seeds of it)."""
    return recording_by_name(name)


@dataclass(frozen=True)
class Prepared:
    """What the runs of one world key share: the scenario (or the exception making it
    raised), the models it was made with (for the noise columns), and for a recording the
    time of every estimate and its position reference."""

    scenario: _core.Scenario | Exception
    models: Any  # a World or a Scenario (its .motion and .sensor); None if unknown
    times: Any = None
    reference: Any = None


def prepare(spec: RunSpec, error: Exception | None = None) -> Prepared:
    """The spec's scenario: a simulation of its world with its seed, or its recording with
    the sweep's sensor parameters as the estimators' assumptions. With ``error`` only the
    models, and the error in place of the scenario."""
    if is_dataset_name(spec.scenario):
        try:
            rec = recording(spec.scenario)
        except Exception as e:
            return Prepared(error or e, None)
        sensor = _sensor_for(rec.scenario.sensor, dict(spec.parameters))
        s = rec.scenario if sensor is None else replaced(rec.scenario, sensor=sensor)
        return Prepared(error or s, s, rec.times, rec.reference)
    world = world_for(spec)
    if error is not None:
        return Prepared(error, world)
    try:
        return Prepared(world.simulate(spec.seed), world)
    except Exception as e:
        return Prepared(e, world)


def _effective_noise(world: Any) -> dict[str, float | None]:
    """The motion and sensor noise a run used (a World's or a Scenario's models), for the
    report's plots."""
    out: dict[str, float | None] = dict.fromkeys(WORLD_PARAMETERS)
    if world is None:
        return out
    if world.motion.kind == "paper_step":
        sigma_distance, sigma_turn, _ = world.motion.control_sigmas
        out["sigma_distance"] = sigma_distance
        out["sigma_turn_deg"] = _degrees(sigma_turn)
    s = world.sensor
    out["sigma_range"] = s.sigma_range
    out["sigma_bearing_deg"] = _degrees(s.sigma_bearing)
    out["field_of_view_deg"] = _degrees(s.field_of_view)
    out["detection_probability"] = s.detection_probability
    out["clutter_rate"] = s.clutter_rate
    return out


def _degrees(radians: float) -> float:
    """Degrees rounded to 1e-9, so that 1.5° survives the round trip through radians."""
    return round(math.degrees(radians), 9)


def run_one(spec: RunSpec, prepared: Prepared) -> dict[str, Any]:
    """One run's row: identity, effective parameters, metrics or the error it raised
    (``prepared.scenario`` is the exception making the scenario raised, if it did)."""
    scenario = prepared.scenario
    p = dict(spec.parameters)
    started = time.perf_counter()
    row: dict[str, Any] = {
        "run_key": spec.key,
        "scenario": spec.scenario,
        "estimator": spec.estimator,
        "seed": spec.seed,
        **{n: p.get(n, d) for n, d in run_defaults(spec.estimator).items()},
        **_effective_noise(prepared.models),
        **dict.fromkeys(METRICS),
        "error": None,
        "ramf_version": __version__,
        "defaults_id": defaults_id(spec.estimator),
        "host": os.uname().nodename,
    }
    try:
        if isinstance(scenario, Exception):
            raise scenario
        result = run(
            scenario,
            spec.estimator,
            seed=spec.seed,
            **{n: p[n] for n in RUN_PARAMETERS if n in p},
        )
        metrics = evaluate(result, scenario, times=prepared.times, reference=prepared.reference)
        row.update({k: metrics[k] for k in METRICS})
    except Exception as e:  # stored in the row; the sweep goes on
        row["error"] = f"{type(e).__name__}: {e}"
    row["wall_s"] = time.perf_counter() - started
    return row


def run_batch(specs: Sequence[RunSpec]) -> list[dict[str, Any]]:
    """The rows of a batch (one Dask task); each scenario is made once per batch."""
    cache: dict[tuple[Any, ...], Prepared] = {}
    rows = []
    for spec in specs:
        key = spec.world_key()
        if key not in cache:
            cache[key] = prepare(spec)
        rows.append(run_one(spec, cache[key]))
    return rows


def run_batch_on_worker(specs: Sequence[RunSpec]) -> list[dict[str, Any]]:
    """:func:`run_batch` in a Dask worker process: one rayon thread, since the cluster
    already runs one single-threaded worker per core (set before the pool first starts)."""
    os.environ.setdefault("RAYON_NUM_THREADS", "1")
    return run_batch(specs)


def batches(specs: Sequence[RunSpec], size: int) -> list[list[RunSpec]]:
    """Consecutive chunks of ``size`` runs (the specs are ordered by simulated scenario)."""
    return [list(specs[i : i + size]) for i in range(0, len(specs), size)]


# --- storing -------------------------------------------------------------------------------


def schema() -> Any:
    """The Arrow schema of results.parquet; each metric column carries its unit and
    description as field metadata (``unit``, ``description``)."""
    import pyarrow as pa

    types = {"double": pa.float64(), "int64": pa.int64()}
    fields = [
        ("run_key", pa.string()),
        ("scenario", pa.string()),
        ("estimator", pa.string()),
        ("seed", pa.int64()),
        ("particles", pa.int64()),
        ("known_correspondences", pa.bool_()),
        ("association", pa.string()),
        ("constellation", pa.bool_()),
        ("landmark_existence", pa.string()),
        ("existence_concentration", pa.float64()),
        ("gate_probability", pa.float64()),
        ("resample_threshold", pa.float64()),
        *((n, pa.float64()) for n in WORLD_PARAMETERS),
        *(
            pa.field(m.key, types[m.arrow], metadata={"unit": m.unit, "description": m.description})
            for m in metrics.METRICS
        ),
        ("error", pa.string()),
        ("ramf_version", pa.string()),
        ("defaults_id", pa.string()),
        ("host", pa.string()),
        ("wall_s", pa.float64()),
    ]
    return pa.schema(fields)


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of a results.parquet (none if it does not exist); a file that cannot be
    read raises :class:`InputError` naming it and the way on."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    if not path.exists():
        return []
    if not path.is_file():
        raise InputError(f"{path}: not a file; move it away or choose another --out")
    try:
        return pq.read_table(path).to_pylist()
    except (OSError, pa.ArrowException) as e:
        raise InputError(
            f"{path}: cannot be read ({e}); it is damaged: move it away to start the sweep "
            "over (its runs are lost), or restore it"
        ) from None


class ResultStore:
    """results.parquet, rewritten atomically (temporary file + rename) at each flush."""

    def __init__(self, path: Path, rows: Iterable[dict[str, Any]] = ()):
        self.path = path
        self.rows: dict[str, dict[str, Any]] = {r["run_key"]: r for r in rows}
        self.dirty = False
        self.last_flush = time.monotonic()

    def add(self, rows: Iterable[dict[str, Any]]) -> None:
        for r in rows:
            self.rows[r["run_key"]] = _finite(r)
            self.dirty = True

    def flush(self, every_s: float = 0.0) -> None:
        """Writes the rows if any are new and ``every_s`` has passed since the last write."""
        if not self.dirty or time.monotonic() - self.last_flush < every_s:
            return
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pylist(list(self.rows.values()), schema=schema())
        with replacing(self.path) as tmp:
            pq.write_table(table, tmp)
        self.dirty = False
        self.last_flush = time.monotonic()


def _finite(row: dict[str, Any]) -> dict[str, Any]:
    return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in row.items()}


# --- the sweep -------------------------------------------------------------------------------


@dataclass
class SweepReport:
    """What a sweep did."""

    runs: int  # in the grid
    stored: int  # already in results.parquet (skipped with resume)
    new: int  # run now
    failed: int  # new rows with an error
    lost: int  # runs whose task could not be completed (worker failures); not stored
    wall_s: float
    run_s: float  # Σ of the new runs' wall time (simulation, estimation, metrics)
    estimation_s: float  # Σ of the estimators' own step time
    results: str

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def run_sweep(
    sweep: Sweep,
    out: Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    progress: bool | None = None,
    on_rows: Callable[[list[dict[str, Any]]], None] | None = None,
) -> SweepReport:
    """Runs ``sweep`` and stores its rows in ``out/results.parquet``.

    Args:
        scheduler: address of a running Dask scheduler (``tcp://host:port``); default: a
            LocalCluster on 127.0.0.1.
        workers: worker processes of the local cluster (default: one per core); 0 runs
            in this process without Dask.
        resume: keep the stored rows and run only the missing ones (without it an existing
            results.parquet is refused).
        progress: show a progress bar with ETA; ``None``: only on a terminal.
        on_rows: called with each finished batch's rows (after they are stored).
    """
    if scheduler is not None and workers is not None:
        raise InputError("--scheduler and --workers exclude each other")
    if workers is not None and workers < 0:
        raise InputError(f"--workers: must be >= 0, got {workers}")
    path = out / RESULTS
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock = open(out / LOCK, "a")  # noqa: SIM115 - held for the whole sweep
    except OSError as e:
        raise InputError(f"--out: cannot write {out} ({e.strerror or e})") from None
    with lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(
                f"--out: another sweep is writing {out} (it holds {out / LOCK}); wait for it "
                "or choose another --out"
            ) from None
        return _run_locked(sweep, path, scheduler, workers, resume, progress, on_rows)


LOCK = ".lock"
"""The lock file of a sweep folder (fcntl.flock: released when its holder exits)."""


def _check_defaults(path: Path, rows: Iterable[dict[str, Any]]) -> None:
    """Refuses stored rows made under other defaults than today's (rows written before
    the digest was stored carry none and are not checked)."""
    stale: dict[str, int] = {}
    for r in rows:
        stored, name = r.get("defaults_id"), r["estimator"]
        if stored is not None and stored != defaults_id(name):
            stale[name] = stale.get(name, 0) + 1
    if stale:
        which = ", ".join(f"{n} ({k} runs)" for n, k in sorted(stale.items()))
        raise InputError(
            f"{path}: runs of {which} were made with other defaults than this version's; "
            "resuming would mix the two: write the sweep to another --out"
        )


def _run_locked(
    sweep: Sweep,
    path: Path,
    scheduler: str | None,
    workers: int | None,
    resume: bool,
    progress: bool | None,
    on_rows: Callable[[list[dict[str, Any]]], None] | None,
) -> SweepReport:
    if path.exists() and not resume:
        raise InputError(f"{path} exists: pass --resume to complete it, or another --out")
    store = ResultStore(path, read_rows(path) if resume else ())
    specs = sweep.runs()
    _check_defaults(path, store.rows.values())
    todo = [s for s in specs if s.key not in store.rows]
    started = time.perf_counter()
    new_rows: list[dict[str, Any]] = []
    lost = 0

    from tqdm import tqdm

    bar = tqdm(total=len(todo), unit="run", disable=None if progress is None else not progress)
    try:
        for rows in _execute(batches(todo, sweep.runs_per_task), scheduler, workers):
            if isinstance(rows, int):
                lost += rows
                continue
            store.add(rows)
            new_rows.extend(rows)
            store.flush(every_s=1.0)
            bar.update(len(rows))
            if on_rows is not None:
                on_rows(rows)
    finally:
        store.flush()
        bar.close()
    return SweepReport(
        runs=len(specs),
        stored=len(specs) - len(todo),
        new=len(new_rows),
        failed=sum(r["error"] is not None for r in new_rows),
        lost=lost,
        wall_s=time.perf_counter() - started,
        run_s=sum(r["wall_s"] for r in new_rows),
        estimation_s=sum(r["runtime_s"] or 0.0 for r in new_rows),
        results=str(path),
    )


def local_cluster(workers: int, **kwargs: Any) -> Any:
    """A Dask LocalCluster of ``workers`` one-thread processes with every endpoint on
    loopback: the scheduler, the workers, and the HTTP servers (dashboard, /health,
    metrics) that Dask starts even without a dashboard, on ephemeral loopback ports."""
    from dask.distributed import LocalCluster

    return LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        worker_dashboard_address="127.0.0.1:0",
        **kwargs,
    )


def _execute(
    work: list[list[RunSpec]], scheduler: str | None, workers: int | None
) -> Iterator[list[dict[str, Any]] | int]:
    """Each finished batch's rows, in completion order; an int counts a lost batch's runs.

    A batch whose task killed its worker every time Dask retried it (``KilledWorker``: a
    crash of the process, not an exception) is stored as error rows, so that ``--resume``
    does not crash the workers again; its runs can be retried alone with ``--workers 0``.
    """
    if workers == 0:
        for batch in work:
            yield run_batch(batch)
        return
    if not work:
        return
    import logging

    from dask.distributed import Client, as_completed
    from distributed.scheduler import KilledWorker

    # A lost worker makes the client log a traceback per task; the count is reported.
    dask_log = logging.getLogger("distributed")
    with ExitStack() as stack:
        stack.callback(dask_log.setLevel, dask_log.level)
        dask_log.setLevel(logging.CRITICAL)
        if scheduler is None:
            cluster = stack.enter_context(
                local_cluster(workers or os.cpu_count() or 1, silence_logs=logging.ERROR)
            )
            client = stack.enter_context(Client(cluster))
        else:
            try:
                client = stack.enter_context(Client(scheduler, timeout=10))
            except OSError as e:
                raise InputError(f"--scheduler: cannot reach {scheduler} ({e})") from None
        futures = {client.submit(run_batch_on_worker, b, pure=False): b for b in work}
        for future in as_completed(futures):
            try:
                yield future.result()
            except KilledWorker as e:
                yield [crashed_row(spec, e) for spec in futures[future]]
            except Exception:  # the task itself never raises: a worker was lost for good
                yield len(futures[future])


def crashed_row(spec: RunSpec, error: BaseException) -> dict[str, Any]:
    """The error row of a run whose task crashed its worker process."""
    message = f"its task crashed the worker process each time it ran ({error})"
    return run_one(spec, prepare(spec, WorkerCrash(message)))


class WorkerCrash(Exception):
    """A run's task took its worker process down (an abort or a kill, not an exception)."""
