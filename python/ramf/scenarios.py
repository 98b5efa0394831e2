"""Scenarios: the paper's simulations and user worlds from TOML files.

A scenario file describes a world; ramf simulates it with a seed. Units are SI; a key
ending in ``_deg`` is in degrees, every other angle in radians. Example::

    name = "square"
    steps = 300                      # optional: truncate or repeat the path

    [landmarks]
    grid = { x = [-40, 40], y = [-40, 40], spacing = 20 }   # or: points = [[x, y], ...]

    [path]
    kind = "circle"                  # circle | waypoints | controls
    center = [0, 0]
    radius = 30
    step_length = 2
    laps = 2

    [motion]
    model = "paper_step"             # paper_step | unicycle | odometry | ackermann
    sigma_distance = 0.2
    sigma_turn_deg = 2

    [sensor]
    max_range = 25
    min_range = 2
    field_of_view_deg = 360
    beam_resolution_deg = 1
    sigma_range = 0.2
    sigma_bearing_deg = 1

Every key of every table, with its type, unit, default and bounds: docs/scenarios.md,
generated from :data:`SCHEMA` by :func:`reference` (``python -c "import ramf.scenarios as
s; print(s.reference(), end='')" > docs/scenarios.md``; a test keeps it current). An
unknown key, a value of the wrong type or out of range, and a missing required key are
refused with a
:class:`~ramf.errors.ScenarioError` naming the file and the key; cross-field rules
(min_range < max_range, a circle's step within its diameter, at most 10,000,000 steps)
are the core's, reported under the file's key.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import resources
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from . import _core
from .errors import InputError, ScenarioError

PAPER_SCENARIOS: dict[str, int] = {"paper-noiseless": 0, "paper-sim1": 1, "paper-sim2": 2}
"""The paper's simulations (RAMF.md §7) by command-line name and simulation number."""


def replaced(s: _core.Scenario, **changes: Any) -> _core.Scenario:
    """Scenario ``s`` with some of :meth:`Scenario.from_arrays`'s arguments replaced
    (``name``, ``initial_pose``, ``controls``, ``observations``, ``motion``, ``sensor``,
    ``landmarks``, ``true_poses``): a variant of a run, the rest kept."""
    fields: dict[str, Any] = {
        "name": s.name,
        "initial_pose": s.initial_pose,
        "controls": s.controls,
        "observations": s.observations,
        "motion": s.motion,
        "sensor": s.sensor,
        "landmarks": s.landmarks,
        "true_poses": s.true_poses,
    }
    unknown = set(changes) - set(fields)
    if unknown:
        raise InputError(f"replaced: no scenario field {', '.join(sorted(unknown))}")
    return _core.Scenario.from_arrays(**(fields | changes))


def paper_scenario(sim: int = 2, seed: int = 0) -> _core.Scenario:
    """The paper's world simulated with ``seed``.

    Args:
        sim: 0 for the noise-free run (Fig. 7), 1 for Sim I (σ_d = 0.5 m, σ_θ = 2°, Fig. 8),
            2 for Sim II (σ_d = 1 m, σ_θ = 10°, Fig. 9).
        seed: seeds the odometry and sensor noise.
    """
    return _core.paper_world(sim).simulate(seed)


# --- the schema -----------------------------------------------------------------------


@dataclass(frozen=True)
class Key:
    """One key of a scenario table: its type, whether required, its default and bound."""

    kind: str  # "number", "int", "bool", "str", "point", "pose", "points", "rows3", "range"
    required: bool = False
    default: Any = None
    minimum: float | None = None  # inclusive lower bound
    positive: bool = False  # strictly > 0
    doc: str = ""


def _num(doc: str, default: float | None = None, *, positive: bool = False) -> Key:
    required = default is None
    return Key("number", required, default, minimum=0.0, positive=positive, doc=doc)


SCHEMA: dict[str, dict[str, Key]] = {
    "": {
        "name": Key("str", doc="scenario name (default: the file's stem)"),
        "steps": Key("int", positive=True, doc="number of steps; the path repeats or is cut"),
        "scan_at_start": Key(
            "bool",
            default=False,
            doc="the sensor also scans at the start pose, before the first step (the paper's "
            "runs do not: the first step's heading error is then never observed)",
        ),
    },
    "landmarks": {
        "points": Key("points", doc="list of [x, y] landmark positions [m]"),
        "grid": Key("grid", doc="{ x = [min, max], y = [min, max], spacing = s } [m]"),
    },
    "path.circle": {
        "kind": Key("str", required=True),
        "center": Key("point", default=[0.0, 0.0], doc="circle centre [m]"),
        "radius": _num("radius [m]", positive=True),
        "step_length": _num("distance per step [m]", positive=True),
        "laps": _num("laps driven", 1.0, positive=True),
        "dt": _num("time per step [s]", 1.0, positive=True),
    },
    "path.waypoints": {
        "kind": Key("str", required=True),
        "points": Key("points", required=True, doc="waypoints [m], at least two"),
        "step_length": _num("distance per step [m]", positive=True),
        "max_turn_deg": _num("largest turn per step [deg]", 30.0, positive=True),
        "laps": Key("int", default=1, positive=True, doc="times the list is driven"),
        "dt": _num("time per step [s]", 1.0, positive=True),
    },
    "path.controls": {
        "kind": Key("str", required=True),
        "initial_pose": Key("pose", default=[0.0, 0.0, 0.0], doc="[x, y, θ_deg]"),
        "controls": Key("rows3", required=True, doc="commands u, SI units and radians"),
    },
    "motion.paper_step": {
        "model": Key("str", required=True),
        "sigma_distance": _num("σ of the distance per step [m]"),
        "sigma_turn_deg": _num("σ of the turn per step [deg]"),
    },
    "motion.unicycle": {
        "model": Key("str", required=True),
        "sigma_velocity": _num("σ_v [m/s]"),
        "sigma_angular_velocity_deg": _num("σ_ω [deg/s]"),
    },
    "motion.odometry": {
        "model": Key("str", required=True),
        "sigma_rotation_deg": _num("σ of each rotation [deg]"),
        "sigma_translation": _num("σ of the translation [m]"),
    },
    "motion.ackermann": {
        "model": Key("str", required=True),
        "sigma_speed": _num("σ of the encoder speed [m/s]"),
        "sigma_steering_deg": _num("σ of the steering angle [deg]"),
        "wheelbase": Key("number", positive=True, doc="L [m] (default: the Victoria Park car's)"),
        "encoder_offset": Key("number", minimum=0.0, doc="H [m] (default: the car's)"),
        "laser_forward": Key("number", doc="a, laser ahead of the rear axle [m] (the car's)"),
        "laser_left": Key("number", doc="b, laser left of the centre line [m] (the car's)"),
    },
    "sensor": {
        "max_range": _num("farthest range [m]", positive=True),
        "min_range": _num("nearest range [m]", 0.0),
        "field_of_view_deg": _num("full field of view [deg]", 360.0, positive=True),
        "beam_resolution_deg": _num("angle between beams [deg], 0 = continuous", 0.0),
        "sigma_range": _num("σ_r [m] (0: exact ranges, which only dead reckoning can run on)"),
        "sigma_bearing_deg": _num("σ_b [deg] (0: exact bearings, likewise)"),
        "offset": Key("pose", default=[0.0, 0.0, 0.0], doc="mounting [x, y, θ_deg]"),
        "detection_probability": _num(
            "P_D, the chance a landmark in view is detected at a scan (0 < P_D <= 1)",
            1.0,
            positive=True,
        ),
        "clutter_rate": _num("false detections per scan (Poisson mean, uniform in view)", 0.0),
        "huber_threshold": Key(
            "number",
            positive=True,
            doc="k: the estimators weigh a reading whose innovation's Mahalanobis norm d "
            "exceeds k as if its innovation covariance were S d/k (Huber's weight); unset: "
            "Gaussian. The simulated noise stays Gaussian",
        ),
        "landmark_radius": _num(
            "ρ [m]: landmarks are disks of this radius (tree trunks) that hide what lies "
            "behind them, in the simulated scans and in the misses the filters count; 0 = points",
            0.0,
        ),
    },
}


_DEGREE_KEYS = {"max_turn", "field_of_view", "beam_resolution", "sigma_bearing"}
"""Core parameters (radians) that scenario files give in degrees, as ``<key>_deg``."""


class _Reader:
    """Checks one table of a scenario file against its schema."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(message, source=self.source, key=key)

    def table(self, data: dict[str, Any], section: str, schema_name: str) -> dict[str, Any]:
        schema = SCHEMA[schema_name]
        prefix = f"[{section}] " if section else ""
        for key in data:
            if key not in schema:
                known = ", ".join(schema)
                raise self.fail(f"{prefix}{key}", f"unknown key (known: {known})")
        out: dict[str, Any] = {}
        for key, spec in schema.items():
            name = f"{prefix}{key}"
            if key not in data:
                if spec.required:
                    raise self.fail(name, "missing required key")
                out[key] = spec.default
                continue
            out[key] = self.value(name, data[key], spec)
        return out

    def value(self, name: str, v: Any, spec: Key) -> Any:
        if spec.kind == "bool":
            if not isinstance(v, bool):
                raise self.fail(name, f"expected true or false, got {v!r}")
            return v
        if spec.kind == "str":
            if not isinstance(v, str):
                raise self.fail(name, f"expected a string, got {type(v).__name__}")
            return v
        if spec.kind in ("number", "int"):
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise self.fail(name, f"expected a number, got {type(v).__name__}")
            if spec.kind == "int" and not isinstance(v, int):
                raise self.fail(name, f"expected an integer, got {v}")
            if not math.isfinite(v):
                raise self.fail(name, f"must be finite, got {v}")
            if spec.positive and v <= 0:
                raise self.fail(name, f"must be > 0, got {v}")
            if spec.minimum is not None and v < spec.minimum:
                raise self.fail(name, f"must be >= {spec.minimum:g}, got {v}")
            return v
        if spec.kind == "point":
            return self.array(name, v, 2)[0]
        if spec.kind == "pose":
            return self.array(name, v, 3)[0]
        if spec.kind == "points":
            return self.array(name, v, 2, many=True)
        if spec.kind == "rows3":
            return self.array(name, v, 3, many=True)
        if spec.kind == "grid":
            return self.grid(name, v)
        raise AssertionError(spec.kind)

    def array(self, name: str, v: Any, width: int, many: bool = False) -> np.ndarray:
        rows = v if many else [v]
        shape = f"a non-empty list of [{width} numbers]" if many else f"[{width} numbers]"
        if not isinstance(rows, list) or (many and not rows):
            raise self.fail(name, f"expected {shape}")
        for row in rows:
            if (
                not isinstance(row, list)
                or len(row) != width
                or any(isinstance(x, bool) or not isinstance(x, int | float) for x in row)
            ):
                raise self.fail(name, f"expected {shape}, got {row!r}")
        a = np.asarray(rows, dtype=np.float64)
        if not np.all(np.isfinite(a)):
            raise self.fail(name, "must be finite")
        return a

    def grid(self, name: str, v: Any) -> np.ndarray:
        if not isinstance(v, dict) or set(v) != {"x", "y", "spacing"}:
            raise self.fail(name, "expected { x = [min, max], y = [min, max], spacing = s }")
        (x0, x1), (y0, y1) = (
            self.array(f"{name}.x", v["x"], 2)[0],
            self.array(f"{name}.y", v["y"], 2)[0],
        )
        s = self.value(f"{name}.spacing", v["spacing"], Key("number", positive=True))
        if x1 < x0 or y1 < y0:
            raise self.fail(name, "each range must be [min, max] with min <= max")
        # Counted before anything is built: a 1e12 m grid must not allocate first.
        count = (math.floor((x1 - x0) / s + 1e-9) + 1) * (math.floor((y1 - y0) / s + 1e-9) + 1)
        if count > 1_000_000:
            raise self.fail(name, f"{count:.3g} landmarks; at most 1,000,000")
        xs = np.arange(x0, x1 + 1e-9 * s, s)
        ys = np.arange(y0, y1 + 1e-9 * s, s)
        return np.array([[x, y] for x in xs for y in ys], dtype=np.float64)

    @contextmanager
    def core_checks(self, section: str) -> Iterator[None]:
        """The core's checks of what is built inside (one place for every cross-field
        rule: min < max range, a circle's step within its diameter, ...), reported under the
        file's key: "[section] key", with degrees where the file gives degrees."""
        try:
            yield
        except InputError as e:
            name, colon, message = str(e).partition(": ")
            if not colon:
                raise self.fail(f"[{section}]", str(e)) from None
            key = name.removeprefix(f"{section} ")
            if key in _DEGREE_KEYS:
                key = f"{key}_deg"
                got = re.search(r"\(got (\S+)\)$", message)
                if got:
                    degrees = math.degrees(float(got.group(1)))
                    message = message[: got.start()] + f"(got {degrees:g})"
            raise self.fail(f"[{section}] {key}", message) from None

    def variant(self, data: Any, section: str, selector: str, kinds: tuple[str, ...]) -> str:
        if not isinstance(data, dict):
            raise self.fail(f"[{section}]", "expected a table")
        kind = data.get(selector)
        if kind not in kinds:
            raise self.fail(
                f"[{section}] {selector}", f"must be one of {', '.join(kinds)}, got {kind!r}"
            )
        return kind


def _world(data: dict[str, Any], source: str, default_name: str) -> _core.World:
    r = _Reader(source)
    tables = ("landmarks", "path", "motion", "sensor")
    for key, value in data.items():
        if isinstance(value, dict) and key not in tables:
            raise r.fail(f"[{key}]", f"unknown table (known: {', '.join(tables)})")
    for section in tables:
        if section not in data:
            raise r.fail(f"[{section}]", "missing required table")
    top = r.table({k: v for k, v in data.items() if k not in tables}, "", "")

    if not isinstance(data["landmarks"], dict):
        raise r.fail("[landmarks]", "expected a table")
    lm = r.table(data["landmarks"], "landmarks", "landmarks")
    if (lm["points"] is None) == (lm["grid"] is None):
        raise r.fail("[landmarks]", "give exactly one of 'points' or 'grid'")
    landmarks = lm["points"] if lm["points"] is not None else lm["grid"]

    kind = r.variant(data["path"], "path", "kind", ("circle", "waypoints", "controls"))
    p = r.table(data["path"], "path", f"path.{kind}")
    with r.core_checks("path"):
        if kind == "circle":
            path = _core.Path.circle(p["center"], p["radius"], p["step_length"], p["laps"], p["dt"])
        elif kind == "waypoints":
            if len(p["points"]) < 2:
                raise r.fail("[path] points", "need at least two waypoints")
            path = _core.Path.waypoints(
                p["points"], p["step_length"], math.radians(p["max_turn_deg"]), p["laps"], p["dt"]
            )
        else:
            x, y, heading = p["initial_pose"]
            path = _core.Path.controls([x, y, math.radians(heading)], p["controls"])

    model = r.variant(
        data["motion"], "motion", "model", ("paper_step", "unicycle", "odometry", "ackermann")
    )
    m = r.table(data["motion"], "motion", f"motion.{model}")
    if model == "paper_step":
        motion = _core.MotionModel.paper_step(
            m["sigma_distance"], math.radians(m["sigma_turn_deg"])
        )
    elif model == "unicycle":
        motion = _core.MotionModel.unicycle(
            m["sigma_velocity"], math.radians(m["sigma_angular_velocity_deg"])
        )
    elif model == "odometry":
        motion = _core.MotionModel.odometry(
            math.radians(m["sigma_rotation_deg"]), m["sigma_translation"]
        )
    else:
        motion = _core.MotionModel.ackermann(
            m["sigma_speed"],
            math.radians(m["sigma_steering_deg"]),
            wheelbase=m["wheelbase"],
            encoder_offset=m["encoder_offset"],
            laser_forward=m["laser_forward"],
            laser_left=m["laser_left"],
        )

    if not isinstance(data["sensor"], dict):
        raise r.fail("[sensor]", "expected a table")
    s = r.table(data["sensor"], "sensor", "sensor")
    offset = s["offset"]
    with r.core_checks("sensor"):
        sensor = _core.RangeBearingSensor(
            max_range=s["max_range"],
            min_range=s["min_range"],
            field_of_view=math.radians(s["field_of_view_deg"]),
            beam_resolution=math.radians(s["beam_resolution_deg"]),
            sigma_range=s["sigma_range"],
            sigma_bearing=math.radians(s["sigma_bearing_deg"]),
            offset=[offset[0], offset[1], math.radians(offset[2])],
            detection_probability=s["detection_probability"],
            clutter_rate=s["clutter_rate"],
            huber_threshold=s["huber_threshold"],
            landmark_radius=s["landmark_radius"],
        )
    name = top["name"] or default_name
    return _core.World(
        name, landmarks, path, motion, sensor, top["steps"], scan_at_start=top["scan_at_start"]
    )


def load_world(path: str | FilePath) -> _core.World:
    """Reads and checks a scenario file; raises :class:`ScenarioError` naming file and key."""
    path = FilePath(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise ScenarioError(f"cannot read file ({e.strerror})", source=source) from None
    except UnicodeDecodeError:
        raise ScenarioError("not a UTF-8 text file", source=source) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"invalid TOML: {e}", source=source) from None
    try:
        return _world(data, source, path.stem)
    except InputError as e:
        if isinstance(e, ScenarioError) and e.source:
            raise
        raise ScenarioError(str(e), source=source) from None


def load_scenario(path: str | FilePath, seed: int = 0) -> _core.Scenario:
    """Reads a scenario file (see the module docs) and simulates it with ``seed``."""
    world = load_world(path)
    try:
        return world.simulate(seed)
    except InputError as e:
        raise ScenarioError(str(e), source=str(path)) from None


def suite_worlds() -> dict[str, _core.World]:
    """The association suite's worlds (``ramf sweep suite``, ``sweeps/suite.toml`` in the
    package) by name, the file's stem (``"random"``, ``"clustered"``, ...), in the sweep's
    order."""
    sweeps = resources.files("ramf") / "sweeps"
    listed = tomllib.loads((sweeps / "suite.toml").read_text())["scenarios"]
    return {FilePath(p).stem: load_world(str(sweeps / p)) for p in listed}


def world_by_name(name: str) -> _core.World:
    """A world from its command-line name: a paper simulation or a ``.toml`` file."""
    if name in PAPER_SCENARIOS:
        return _core.paper_world(PAPER_SCENARIOS[name])
    if name.endswith(".toml"):
        return load_world(name)
    known = ", ".join(PAPER_SCENARIOS)
    raise InputError(f"unknown scenario '{name}' (known: {known}, or a scenario file *.toml)")


def scenario_by_name(name: str, seed: int = 0) -> _core.Scenario:
    """A scenario from its command-line name, simulated with ``seed``."""
    world = world_by_name(name)
    try:
        return world.simulate(seed)
    except InputError as e:
        raise ScenarioError(str(e), source=name) from None


def grid_world(
    landmarks: int,
    *,
    spacing: float = 20.0,
    step_length: float = 5.0,
    sim: int = 1,
    laps: int = 1,
) -> _core.World:
    """A large world for scale studies: ``landmarks`` on a square grid of ``spacing`` m
    and a lawnmower path over it (rows 2 × spacing apart, so the paper's 25 m sensor sees
    every landmark), with the paper's sensor and Sim ``sim``'s motion noise (0, 1 or 2).
    """
    if landmarks < 1:
        raise InputError(f"landmarks: must be >= 1, got {landmarks}")
    side = math.ceil(math.sqrt(landmarks))
    ij = np.array([(i, j) for j in range(side) for i in range(side)][:landmarks], float)
    points = ij * spacing
    rows = max(1, math.ceil(side / 2))
    x_low, x_high = -spacing / 2, (side - 0.5) * spacing
    waypoints = []
    for r in range(rows):
        y = (2 * r + 0.5) * spacing
        xs = (x_low, x_high) if r % 2 == 0 else (x_high, x_low)
        waypoints += [(xs[0], y), (xs[1], y)]
    paper = _core.paper_world(sim)
    path = _core.Path.waypoints(np.array(waypoints), step_length, math.radians(30), laps=laps)
    return _core.World(f"grid-{landmarks}", points, path, paper.motion, paper.sensor)


_KINDS = {
    "number": "number",
    "int": "integer",
    "bool": "true / false",
    "str": "string",
    "point": "[x, y]",
    "pose": "[x, y, θ_deg]",
    "points": "[[x, y], ...]",
    "rows3": "[[u0, u1, u2], ...]",
    "grid": "table",
}


def reference() -> str:
    """docs/scenarios.md: every key of every table of :data:`SCHEMA` (type, default or
    "required", bounds, meaning), as Markdown."""
    lines = [
        "# Scenario files: every key",
        "",
        'Generated from `ramf.scenarios.SCHEMA` by `python -c "import ramf.scenarios as s; '
        "print(s.reference(), end='')\" > docs/scenarios.md`; a test fails when this page and "
        "the schema differ. Units are "
        "SI; keys ending in `_deg` are degrees. `[path]` and `[motion]` take the keys of "
        "their `kind` / `model`. An example: `examples/square.toml`.",
    ]
    for table, keys in SCHEMA.items():
        title = f"[{table.split('.')[0]}]" if table else "top level"
        if "." in table:
            selector = "kind" if table.startswith("path") else "model"
            title += f' with {selector} = "{table.split(".")[1]}"'
        lines += ["", f"## {title}", "", "| key | type | default | bounds | meaning |"]
        lines.append("| --- | --- | --- | --- | --- |")
        for key, spec in keys.items():
            if key in ("kind", "model"):
                continue
            shown = str(spec.default).lower() if spec.kind == "bool" else spec.default
            default = "required" if spec.required else f"`{shown}`"
            if spec.default is None and not spec.required:
                default = "–"
            bounds = (
                "> 0"
                if spec.positive
                else (f">= {spec.minimum:g}" if spec.minimum is not None else "")
            )
            lines.append(f"| `{key}` | {_KINDS[spec.kind]} | {default} | {bounds} | {spec.doc} |")
    return "\n".join(lines) + "\n"
