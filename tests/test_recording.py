"""A Rerun recording of a run (#16): read back with the SDK, it holds the entities the
module doc names on the timeline of steps; without the SDK, --rerun is refused first."""

from __future__ import annotations

import pytest

import ramf
from ramf import recording
from ramf.cli import main


def test_without_the_sdk_rerun_is_refused_before_any_work(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(recording, "available", lambda: False)
    out = tmp_path / "run"
    argv = [
        "run",
        "paper-sim1",
        "--filters",
        "dr",
        "--out",
        str(out),
        "--rerun",
        str(tmp_path / "r.rrd"),
    ]
    assert main(argv) == 2
    assert "pip install 'rerun-sdk>=0.24'" in capsys.readouterr().err
    assert not out.exists()


def test_the_recording_reads_back_with_every_entity_and_step(tmp_path):
    pytest.importorskip("rerun")
    from rerun.chunk import RrdReader

    path = tmp_path / "run.rrd"
    argv = ["run", "paper-sim1", "--filters", "dr,ukf", "--no-plot", "--out", str(tmp_path / "o")]
    assert main([*argv, "--rerun", str(path)]) == 0
    steps: dict[str, set[int]] = {}
    rows: dict[str, int] = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        times = batch.column("step").to_pylist() if "step" in names else []
        steps.setdefault(chunk.entity_path, set()).update(times)
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    s = ramf.paper_scenario(1, 1)
    every = set(range(s.steps + 1))
    for entity in ("/truth/pose", "/ukf/pose", "/ukf/pose_ellipse", "/dr/pose"):
        assert steps[entity] == every, entity
    scans = {int(k) for k in s.observations[:, 0]}
    assert steps["/ukf/readings"] == scans
    assert steps["/ukf/map"] == {s.steps} and "/ukf/map_ellipses" in steps
    for static in ("/truth/landmarks", "/truth/path", "/ukf/path", "/dr/path"):
        assert rows[static] >= 1 and not steps[static], static
