"""Sweeps: config checking, the grid, stored rows, resume, error rows, Dask clusters."""

from __future__ import annotations

import math
import os
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

import ramf
from ramf import sweep as S
from ramf.cli import main
from ramf.errors import InputError
from ramf.report import mean_ci, paired

TIMING = {"runtime_s", "step_mean_us", "wall_s", "host"}

SMALL = """
name = "small"
scenarios = ["paper-sim1"]
filters = ["dr", "ekf", "fastslam1"]
seeds = 4
runs_per_task = 2

[parameters]
particles = [20]
"""


def write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def comparable(rows: list[dict]) -> dict[str, dict]:
    return {r["run_key"]: {k: v for k, v in r.items() if k not in TIMING} for r in rows}


def serial_rows(sweep: S.Sweep) -> list[dict]:
    return [row for b in S.batches(sweep.runs(), sweep.runs_per_task) for row in S.run_batch(b)]


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ('filters = ["ekf", "nope"]', "filters: unknown estimator 'nope'"),
        ('filters = ["ekf", "ekf"]', "filters: an estimator is listed twice"),
        ("[parameters]\nparticles = [0]", "parameters.particles: must be at least 1"),
        ("[parameters]\nsigma_turn_deg = [-1.0]", "parameters.sigma_turn_deg: must be >= 0"),
        ("[parameters]\ngate_probability = 1.0", "parameters.gate_probability: must be in"),
        ("[parameters]\nparticles = [1.5]", "parameters.particles: expected an integer"),
        ("[parameters]\nbogus = [1]", "parameters.bogus: unknown parameter"),
        ("[ladder]\nsigma_distance = [0.1, 0.2]\nsigma_turn_deg = [1.0]", "ladder: every list"),
        ("seeds_ = 3", "seeds_: unknown key"),
        ('runs_per_task = "a"', "runs_per_task: expected an integer"),
    ],
)
def test_a_broken_config_is_refused_naming_the_key(tmp_path, text, key):
    base = 'name = "x"\nscenarios = ["paper-sim1"]\nseeds = 2\n'
    if text.startswith("filters") or text.startswith("runs_per_task") or text.startswith("seeds_"):
        body = base + text + "\n"
    else:
        body = base + 'filters = ["dr"]\n' + text + "\n"
    path = write(tmp_path, body)
    with pytest.raises(InputError, match=key.replace("[", r"\[").replace("(", r"\(")):
        S.load_sweep(path)


def test_a_bad_config_stops_the_cli_before_any_work(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sweep", str(tmp_path / "missing.toml"), "--out", str(out)]) == 2
    assert "missing.toml: cannot read file" in capsys.readouterr().err
    bad = write(tmp_path, 'scenarios = ["paper-sim1"]\nseeds = 2\nfilters = ["dr", "x"]\n')
    assert main(["sweep", str(bad), "--out", str(out)]) == 2
    assert "filters: unknown estimator 'x'" in capsys.readouterr().err
    bad = write(tmp_path, 'scenarios = ["nowhere.toml"]\nseeds = 2\n')
    assert main(["sweep", str(bad), "--out", str(out)]) == 2
    assert "scenarios:" in capsys.readouterr().err
    assert not out.exists()


def test_motion_noise_parameters_need_a_paper_step_world(tmp_path):
    square = Path(__file__).parents[1] / "examples" / "square.toml"
    path = write(tmp_path, f'scenarios = ["{square}"]\nseeds = 1\n[ladder]\nsigma_distance = 1.0\n')
    with pytest.raises(InputError, match="uses unicycle"):
        S.load_sweep(path)


def test_a_swept_sensor_keeps_what_the_sweep_leaves_alone(tmp_path):
    # A mounted 180° sensor with beams and a Huber threshold, swept over its noise and P_D.
    square = (Path(__file__).parents[1] / "examples" / "square.toml").read_text()
    world = tmp_path / "mounted.toml"
    world.write_text(
        square.replace("[sensor]", "[sensor]\nhuber_threshold = 1.856\noffset = [0.5, 0.0, 0.1]")
    )
    path = write(
        tmp_path,
        f'scenarios = ["{world}"]\nfilters = ["ekf"]\nseeds = 1\n[parameters]\n'
        "sigma_range = [0.3]\nsigma_bearing_deg = [2.0]\ndetection_probability = [0.9]\n",
    )
    (spec,) = S.load_sweep(path).runs()
    before = ramf.load_world(world).sensor
    after = S.world_for(spec).sensor
    assert (after.sigma_range, after.detection_probability) == (0.3, 0.9)
    assert after.sigma_bearing == pytest.approx(math.radians(2.0))
    for kept in ("huber_threshold", "max_range", "min_range", "field_of_view", "beam_resolution"):
        assert getattr(after, kept) == getattr(before, kept), kept
    np.testing.assert_array_equal(after.offset, before.offset)
    assert after.huber_threshold == 1.856


def test_the_grid_is_the_product_of_parameters_and_the_ladder(tmp_path):
    path = write(
        tmp_path,
        'scenarios = ["paper-sim1", "paper-sim2"]\nfilters = ["dr", "ekf"]\nseeds = [3, 5, 8]\n'
        "[parameters]\nparticles = [10, 20]\nknown_correspondences = [true, false]\n"
        "[ladder]\nsigma_distance = [0.0, 0.5, 1.0]\nsigma_turn_deg = [0.0, 5.0, 10.0]\n",
    )
    sweep = S.load_sweep(path)
    runs = sweep.runs()
    assert len(runs) == 2 * 2 * 2 * 3 * 3 * 2
    assert len({r.key for r in runs}) == len(runs)
    rungs = {
        (dict(r.parameters)["sigma_distance"], dict(r.parameters)["sigma_turn_deg"]) for r in runs
    }
    assert rungs == {(0.0, 0.0), (0.5, 5.0), (1.0, 10.0)}


def test_the_builtin_sweeps_are_as_documented():
    paper = S.load_sweep("paper")
    assert set(paper.scenarios) == {"paper-sim1", "paper-sim2"}
    assert set(paper.filters) == set(ramf.estimators())
    assert len(paper.seeds) >= 100
    ladder = S.load_sweep("noise-ladder")
    assert ladder.ladder["sigma_turn_deg"][0] == 0 and ladder.ladder["sigma_turn_deg"][-1] == 15
    assert ladder.ladder["sigma_distance"][0] == 0 and ladder.ladder["sigma_distance"][-1] == 1.5


def test_noise_parameters_reach_the_simulation(tmp_path):
    # Without motion noise the odometry is exact, so dead reckoning follows the true path
    # to rounding; with Sim II's noise it drifts by metres.
    path = write(
        tmp_path,
        'scenarios = ["paper-sim2"]\nfilters = ["dr"]\nseeds = 2\n'
        "[ladder]\nsigma_distance = [0.0, 1.0]\nsigma_turn_deg = [0.0, 10.0]\n",
    )
    rows = serial_rows(S.load_sweep(path))
    quiet = [r["ate_rmse_m"] for r in rows if r["sigma_turn_deg"] == 0.0]
    noisy = [r["ate_rmse_m"] for r in rows if r["sigma_turn_deg"] == 10.0]
    assert max(quiet) < 1e-9
    assert min(noisy) > 1.0


def test_a_row_holds_what_ramf_run_gives(tmp_path):
    sweep = S.load_sweep(write(tmp_path, SMALL))
    rows = {r["run_key"]: r for r in serial_rows(sweep)}
    spec = next(s for s in sweep.runs() if s.estimator == "fastslam1" and s.seed == 2)
    scenario = ramf.paper_scenario(sim=1, seed=2)
    metrics = ramf.evaluate(ramf.run(scenario, "fastslam1", particles=20, seed=2), scenario)
    row = rows[spec.key]
    for key in S.METRICS:
        if key not in TIMING:
            assert row[key] == metrics[key], key
    assert row["error"] is None and row["ramf_version"] == ramf.__version__
    assert row["sigma_distance"] == 0.5 and row["sigma_turn_deg"] == pytest.approx(2.0)


def test_a_run_that_raises_is_stored_with_its_error(tmp_path, monkeypatch):
    real = S.run

    def flaky(scenario, estimator, **kw):
        if estimator == "ekf":
            raise ramf.NumericalError("covariance lost definiteness")
        return real(scenario, estimator, **kw)

    monkeypatch.setattr(S, "run", flaky)
    sweep = S.load_sweep(write(tmp_path, SMALL))
    done = S.run_sweep(sweep, tmp_path / "out", workers=0, progress=False)
    rows = S.read_rows(tmp_path / "out" / S.RESULTS)
    assert done.new == len(rows) == 12 and done.failed == 4
    bad = [r for r in rows if r["error"]]
    assert {r["estimator"] for r in bad} == {"ekf"}
    assert all(
        "covariance lost definiteness" in r["error"] and r["ate_rmse_m"] is None for r in bad
    )


def test_results_carry_each_metrics_unit_and_description(tmp_path):
    import pyarrow.parquet as pq

    from ramf.metrics import METRICS

    S.run_sweep(S.load_sweep(write(tmp_path, SMALL)), tmp_path / "out", workers=0, progress=False)
    schema = pq.read_schema(tmp_path / "out" / S.RESULTS)
    for m in METRICS:
        meta = schema.field(m.key).metadata
        assert meta == {b"unit": m.unit.encode(), b"description": m.description.encode()}


def test_an_existing_result_needs_resume(tmp_path):
    sweep = S.load_sweep(write(tmp_path, SMALL))
    S.run_sweep(sweep, tmp_path / "out", workers=0, progress=False)
    with pytest.raises(InputError, match="--resume"):
        S.run_sweep(sweep, tmp_path / "out", workers=0, progress=False)


def test_resume_refuses_runs_made_under_other_defaults(tmp_path):
    # A run key holds only the parameters the sweep sets: after a default changed, resuming
    # would silently mix rows of the old and the new defaults. Each row stores a digest
    # of its estimator's defaults, and a resume with another one stored is refused.
    sweep = S.load_sweep(write(tmp_path, SMALL))
    out = tmp_path / "out"
    S.run_sweep(sweep, out, workers=0, progress=False)
    rows = S.read_rows(out / S.RESULTS)
    assert all(r["defaults_id"] == S.defaults_id(r["estimator"]) for r in rows)
    # The digest sees RAMF's own settings, not only the estimator options.
    assert S.defaults_id("ramf") != S.defaults_id("ramf-paper")
    rows[0]["defaults_id"] = "0" * 16  # as if written before a default changed
    store = S.ResultStore(out / S.RESULTS, rows)
    store.dirty = True
    store.flush()
    with pytest.raises(InputError, match="other defaults"):
        S.run_sweep(sweep, out, workers=0, resume=True, progress=False)
    # Rows from before the digest was stored carry none and are not checked.
    for r in rows:
        r["defaults_id"] = None
    store = S.ResultStore(out / S.RESULTS, rows)
    store.dirty = True
    store.flush()
    assert S.run_sweep(sweep, out, workers=0, resume=True, progress=False).new == 0


def test_resume_after_an_interruption_adds_only_the_missing_rows(tmp_path):
    sweep = S.load_sweep(write(tmp_path, SMALL))
    out = tmp_path / "out"
    seen: list[dict] = []

    def interrupt(rows):
        seen.extend(rows)
        if len(seen) >= 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        S.run_sweep(sweep, out, workers=0, progress=False, on_rows=interrupt)
    kept = S.read_rows(out / S.RESULTS)
    assert comparable(kept) == comparable(seen)  # every finished row survived, nothing else
    again: list[dict] = []
    done = S.run_sweep(sweep, out, workers=0, resume=True, progress=False, on_rows=again.extend)
    assert done.stored == len(kept) and done.new == 12 - len(kept)
    assert not {r["run_key"] for r in again} & {r["run_key"] for r in kept}
    final = S.read_rows(out / S.RESULTS)
    assert len(final) == 12
    assert comparable(final) == comparable(serial_rows(sweep))


def test_a_local_cluster_gives_the_serial_rows(tmp_path):
    sweep = S.load_sweep(write(tmp_path, SMALL))
    done = S.run_sweep(sweep, tmp_path / "out", workers=2, progress=False)
    assert done.new == 12 and done.lost == 0
    rows = S.read_rows(tmp_path / "out" / S.RESULTS)
    assert comparable(rows) == comparable(serial_rows(sweep))


@pytest.mark.skipif(
    "RAMF_TEST_SCHEDULER" not in os.environ,
    reason="needs the Dask scheduler and workers that .ci/run starts",
)
def test_a_real_cluster_survives_a_killed_worker(tmp_path):
    sweep = S.load_sweep(
        write(tmp_path, SMALL.replace("seeds = 4", "seeds = 8").replace('"dr", ', '"dr", "ukf", '))
    )
    pids = [int(p) for p in os.environ["RAMF_TEST_WORKER_PIDS"].split(",")]
    killed: list[int] = []

    def kill_one(rows):
        if not killed:
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])

    done = S.run_sweep(
        sweep,
        tmp_path / "out",
        scheduler=os.environ["RAMF_TEST_SCHEDULER"],
        progress=False,
        on_rows=kill_one,
    )
    assert killed and done.lost == 0
    rows = S.read_rows(tmp_path / "out" / S.RESULTS)
    keys = [r["run_key"] for r in rows]
    assert len(keys) == len(set(keys)) == len(sweep.runs()) == 32
    assert comparable(rows) == comparable(serial_rows(sweep))


def test_confidence_intervals_are_student_t():
    values = [1.0, 2.0, 4.0, 7.0]
    mean, half, n = mean_ci(values)
    low, high = stats.t.interval(0.95, 3, loc=np.mean(values), scale=stats.sem(values))
    assert (mean, n) == (3.5, 4)
    assert math.isclose(mean - half, low) and math.isclose(mean + half, high)
    assert mean_ci([None, math.nan, 2.0])[:1] == (2.0,)


def test_paired_comparison_counts_wins_on_equal_seeds():
    def row(est, seed, ate):
        return {"estimator": est, "seed": seed, "ate_rmse_m": ate, "error": None}

    group = [row("ramf", 0, 1.0), row("ramf", 1, 3.0), row("ramf", 2, 1.0), row("ukf", 0, 2.0)]
    group += [row("ukf", 1, 2.0), row("ukf", 3, 9.0)]  # seed 2 and 3 are unpaired
    win, mean, _, n = paired(group, "ramf", "ukf", "ate_rmse_m")
    assert (win, mean, n) == (0.5, 0.0, 2)


def test_report_writes_tables_and_figures(tmp_path, capsys):
    path = write(
        tmp_path,
        'scenarios = ["paper-sim1"]\nfilters = ["dr", "ekf", "ramf"]\nseeds = 3\n'
        "[parameters]\nparticles = [20, 40]\n"
        "[ladder]\nsigma_distance = [0.2, 0.5]\nsigma_turn_deg = [1.0, 2.0]\n",
    )
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "0", "--json"]) == 0
    assert main(["report", str(out)]) == 0
    text = (out / "report.md").read_text()
    assert "## paper-sim1, N = 20, σ_d = 0.2 m, σ_θ = 1°" in text
    assert "| ramf | 3 | 0 |" in text
    assert "Paired on equal seeds: `ramf`" in text
    for figure in ("noise.png", "box.png", "runtime.png"):
        assert (out / figure).stat().st_size > 10_000
    assert main(["report", str(tmp_path / "empty")]) == 2


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ('name = "../../x"', "name: expected letters"),
        ('name = "/tmp/x"', "name: expected letters"),
        ("seeds_ = 1", "seeds_: unknown key"),
    ],
)
def test_names_and_sizes_are_checked_at_load(tmp_path, text, key):
    body = SMALL.replace('name = "small"', "")
    with pytest.raises(InputError, match=key.replace("[", r"\[")):
        S.load_sweep(write(tmp_path, text + "\n" + body))


@pytest.mark.parametrize(
    ("seeds", "message"),
    [
        ("100000000", "expected a count in 1..1,000,000"),
        ("[9223372036854775808]", "seeds in 0..2"),
        ("300000", "1,200,000 runs; at most"),
    ],
)
def test_seed_counts_and_values_are_bounded(tmp_path, seeds, message):
    text = SMALL.replace("seeds = 4", f"seeds = {seeds}").replace('"fastslam1"', '"ukf", "ramf"')
    with pytest.raises(InputError, match=message):
        S.load_sweep(write(tmp_path, text))


def test_a_second_sweep_on_the_same_folder_is_refused(tmp_path):
    import fcntl

    sweep = S.load_sweep(write(tmp_path, SMALL))
    out = tmp_path / "out"
    out.mkdir()
    with open(out / S.LOCK, "a") as held:  # another sweep's lock
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(InputError, match="another sweep is writing"):
            S.run_sweep(sweep, out, workers=0)
    assert not (out / S.RESULTS).exists()
    assert S.run_sweep(sweep, out, workers=0).new == 12  # free again once released


def test_a_damaged_results_file_is_named_with_the_way_on(tmp_path, capsys):
    config = write(tmp_path, SMALL)
    out = tmp_path / "out"
    assert main(["sweep", str(config), "--out", str(out), "--workers", "0"]) == 0
    results = out / S.RESULTS
    results.write_bytes(results.read_bytes()[:100])
    for argv in (["sweep", str(config), "--out", str(out), "--resume"], ["report", str(out)]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert str(results) in err and "move it away" in err
    results.unlink()
    results.mkdir()
    assert main(["sweep", str(config), "--out", str(out), "--resume", "--workers", "0"]) == 2
    assert "not a file" in capsys.readouterr().err


def test_a_sweep_runs_datasets_as_ramf_run_scores_them(tmp_path):
    # The committed slices: MR.CLAM (Vicon truth, ids) and Victoria Park (GPS, no ids).
    # Each row is the run ramf.run gives with that seed, scored as `ramf run` scores it;
    # the recording is read once (its seeds share a batch), and its sensor parameters set
    # what the estimators assume.
    data = Path(__file__).parent / "data"
    mrclam, victoria = f"mrclam:{data / 'mrclam'}:1", f"victoria:{data / 'victoria'}"
    text = (
        f'scenarios = ["{mrclam}", "{victoria}"]\nfilters = ["dr", "ekf"]\nseeds = [1, 2]\n'
        "runs_per_task = 8\n[parameters]\nsigma_range = [0.3]\n"
    )
    sweep = S.load_sweep(write(tmp_path, text))
    specs = sweep.runs()
    assert len({s.world_key() for s in specs}) == 2  # one per recording, whatever the seed
    rows = {(r["scenario"], r["estimator"], r["seed"]): r for r in serial_rows(sweep)}
    assert len(rows) == 8 and not any(r["error"] for r in rows.values())
    for name in (mrclam, victoria):
        rec = ramf.datasets.recording_by_name(name)
        s = ramf.scenarios.replaced(
            rec.scenario, sensor=rec.scenario.sensor.replace(sigma_range=0.3)
        )
        for seed in (1, 2):
            expected = ramf.evaluate(
                ramf.run(s, "ekf", seed=seed), s, times=rec.times, reference=rec.reference
            )
            row = rows[(name, "ekf", seed)]
            assert row["sigma_range"] == 0.3
            for key in (
                "ate_rmse_m",
                "ate_rmse_aligned_m",
                "map_rmse_aligned_m",
                "landmarks_estimated",
            ):
                assert row.get(key) == expected.get(key), (name, key)
    assert rows[(victoria, "ekf", 1)]["ate_rmse_aligned_m"] is not None  # against GPS
    # a relative DIR is the sweep file's, as a scenario file's path is
    beside = tmp_path / "beside"
    shutil.copytree(data / "mrclam", beside / "mrclam")
    relative = S.load_sweep(
        write(beside, 'scenarios = ["mrclam:mrclam:1"]\nfilters = ["dr"]\nseeds = 1\n')
    )
    assert relative.scenarios == (f"mrclam:{beside / 'mrclam'}:1",)
    # the paper-step motion noise does not apply to a recording
    with pytest.raises(InputError, match="paper-step"):
        S.load_sweep(write(tmp_path, text.replace("sigma_range", "sigma_turn_deg")))
    with pytest.raises(InputError, match="scenarios"):
        S.load_sweep(write(tmp_path, text.replace(str(data / "victoria"), str(tmp_path))))


def test_a_panicking_run_is_an_error_row_not_a_crash(tmp_path, monkeypatch):
    def panics(*args, **kwargs):
        raise ramf.InternalError("internal error: a core panic")

    monkeypatch.setattr(S, "run", panics)
    rows = S.run_batch(S.load_sweep(write(tmp_path, SMALL)).runs()[:2])
    assert all("InternalError: internal error: a core panic" in r["error"] for r in rows)


def test_the_local_cluster_listens_on_loopback_only():
    import psutil

    with S.local_cluster(1) as cluster:
        pids = [os.getpid(), *(p.pid for p in psutil.Process().children(recursive=True))]
        listening = [
            c.laddr
            for pid in pids
            for c in psutil.Process(pid).net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN
        ]
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    assert listening and all(a.ip == "127.0.0.1" for a in listening), listening


def test_a_run_that_crashes_its_worker_is_stored_as_an_error_row(tmp_path):
    # What _execute stores for a batch whose task killed its worker at every retry
    # (KilledWorker), so that --resume does not crash the workers again.
    spec = S.load_sweep(write(tmp_path, SMALL)).runs()[0]
    row = S.crashed_row(spec, RuntimeError("Attempted to run task batch on 3 different workers"))
    assert row["run_key"] == spec.key and row["ate_rmse_m"] is None
    assert row["error"].startswith("WorkerCrash: its task crashed the worker process")


def test_the_box_plot_names_recordings_shortly_and_shows_the_map_without_pose_truth():
    from ramf.report import box_metric, short_name

    assert short_name("mrclam:/data/x/mrclam-dataset7:3") == "mrclam:mrclam-dataset7:3"
    assert (
        short_name("worlds/square.toml") == "square.toml"
        and short_name("paper-sim2") == "paper-sim2"
    )
    freiburg = [{"ate_rmse_m": None, "map_rmse_aligned_m": 0.02}]
    assert box_metric(freiburg) == "map_rmse_aligned_m"
    assert box_metric([{"ate_rmse_m": 1.0, "map_rmse_aligned_m": 0.2}]) == "ate_rmse_m"
    assert box_metric([{"ate_rmse_m": None, "map_rmse_aligned_m": None}]) is None
