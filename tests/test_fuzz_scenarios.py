"""Fuzzing the scenario-file loader (hypothesis): whatever the bytes, it either loads a
world or raises ScenarioError — never another exception, never a hang.

CI runs a short budget; for a long run:
    RAMF_FUZZ_EXAMPLES=100000 pytest tests/test_fuzz_scenarios.py
"""

from __future__ import annotations

import math
import os

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ramf
from ramf.errors import ScenarioError
from ramf.scenarios import SCHEMA

EXAMPLES = int(os.environ.get("RAMF_FUZZ_EXAMPLES", "300"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)

scalars = st.one_of(
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=8),
)
values = st.one_of(
    scalars,
    st.lists(st.floats(-1e3, 1e3), max_size=4),
    st.lists(st.lists(st.floats(-1e3, 1e3), min_size=0, max_size=4), max_size=5),
    st.dictionaries(
        st.sampled_from(["x", "y", "spacing", "z"]),
        st.one_of(st.floats(-1e3, 1e3), st.lists(st.floats(-1e3, 1e3), max_size=3)),
        max_size=4,
    ),
)
keys = st.sampled_from(sorted({k for table in SCHEMA.values() for k in table} | {"x", "kind"}))


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    return "[" + ", ".join(toml_value(x) for x in v) + "]"


tables = st.fixed_dictionaries(
    {},
    optional={
        name: st.dictionaries(keys, values, max_size=6)
        for name in ("landmarks", "path", "motion", "sensor", "extra")
    },
)


def document(top: dict, sections: dict) -> str:
    lines = [f"{k} = {toml_value(v)}" for k, v in top.items()]
    for name, body in sections.items():
        lines.append(f"[{name}]")
        lines += [f"{k} = {toml_value(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"


def load(tmp_path, text: str | bytes) -> None:
    path = tmp_path / "fuzz.toml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8", "surrogatepass"))
    try:
        ramf.load_world(path)
    except ScenarioError:
        pass


@FUZZ
@given(
    top=st.dictionaries(st.sampled_from(["name", "steps", "other"]), scalars, max_size=2),
    sections=tables,
)
def test_structured_documents(tmp_path, top, sections):
    load(tmp_path, document(top, sections))


@FUZZ
@given(raw=st.binary(max_size=300))
def test_arbitrary_bytes(tmp_path, raw):
    load(tmp_path, raw)


def test_the_serializer_writes_loadable_worlds(tmp_path):
    # The fuzzer's TOML writer round-trips a valid world, so its documents reach the
    # schema checks and not only the TOML parser.
    import tomllib

    from test_scenarios import VALID

    data = tomllib.loads(VALID)
    text = document(
        {k: v for k, v in data.items() if not isinstance(v, dict)},
        {k: v for k, v in data.items() if isinstance(v, dict)},
    )
    path = tmp_path / "round.toml"
    path.write_text(text)
    assert ramf.load_world(path).name == "ring"
