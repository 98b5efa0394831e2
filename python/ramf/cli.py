"""The command line: ``ramf run``, ``ramf sweep``, ``ramf report`` (and ``ramf`` alone,
which runs the paper's Sim II).

Exit status: 0 on success, 2 for bad usage or bad input (one line naming what was wrong),
1 for an internal error (set RAMF_DEBUG=1 for the traceback).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import PAPER_COMPARISON, __version__
from .config import read_toml
from .errors import InputError, RamfError
from .runner import check_options, estimators, option_defaults
from .sources import names_help
from .sweep import BUILTIN

EPILOG = """\
examples:
  ramf                                     the paper's Sim II with the default filters
  ramf run paper-sim1 --filters dr --seed 3
  ramf run paper-sim2 --filters ukf,ramf-paper,ramf --known-correspondences
  ramf run paper-sim2 --association jcbb   joint compatibility instead of ML
  ramf run my_world.toml --out runs/mine --no-plot
  ramf run paper-sim2 --json               print summary.json instead of the table
  ramf run mrclam:DATA/mrclam-dataset7:1 --filters dr,ekf,fastslam1,ramf,gtsam
  ramf run victoria:DATA/victoria-park --filters dr,ekf
  ramf run freiburg:DATA/freiburg-course --known-correspondences
  ramf sweep paper --out sweeps/paper      100 seeds × Sim I, Sim II × every filter (Dask)
  ramf sweep noise-ladder --workers 2      motion noise from none to 1.5 × Sim II
  ramf sweep suite --out sweeps/suite      six association worlds × every filter × ML, JCBB, ids
  ramf sweep my.toml --scheduler tcp://10.0.0.5:8786 --resume
  ramf report sweeps/paper                 tables (mean ± 95% CI, paired) and plots

scenarios: paper-sim1, paper-sim2 (default), paper-noiseless, a scenario file *.toml
(every key: docs/scenarios.md), or a dataset:
mrclam:DIR[:robotN], victoria:DIR, freiburg:DIR[:VARIANT] (python -c "import ramf.datasets;
help(ramf.datasets)"). gtsam, the smoothing reference, needs pip install 'gtsam>=4.2'.
sweep files: the built-ins paper, noise-ladder, suite (the association suite), or a file *.toml
(its format: python -c "import ramf.sweep; help(ramf.sweep)").
"""

RUN_CONFIG_KEYS: dict[str, type | tuple[type, ...]] = {
    "scenario": str,
    "filters": (str, list),
    "seed": int,
    "particles": int,
    "known_correspondences": bool,
    "association": str,
    "constellation": bool,
    "landmark_existence": str,
    "out": str,
    "plot": bool,
}


def default_filters() -> list[str]:
    """The paper's comparison (dr, ukf, fastslam1, ramf), as far as it is implemented."""
    available = estimators()
    return [f for f in PAPER_COMPARISON if f in available]


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ramf",
        description="Planar landmark SLAM: RAMF and its baselines on the paper's simulations.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"ramf {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    r = sub.add_parser(
        "run",
        help="run filters on one scenario; write summary.json, figure.png, trajectories, maps",
    )
    r.add_argument(
        "scenario",
        nargs="?",
        default=None,
        help=f"{names_help()} (default paper-sim2)",
    )
    r.add_argument(
        "--filters",
        default=None,
        help=f"comma list of {', '.join([*estimators(), 'gtsam'])} (gtsam: the smoothing "
        f"reference, pip install 'gtsam>=4.2'; default: {','.join(default_filters())})",
    )
    r.add_argument(
        "--seed", type=int, default=None, help="seeds the simulation and every filter (default 1)"
    )
    r.add_argument(
        "--particles",
        type=int,
        default=None,
        help=f"particles of the particle filters (default {option_defaults()['particles']})",
    )
    r.add_argument(
        "--known-correspondences",
        action="store_true",
        default=None,
        help="give the filters the true landmark ids (no data association)",
    )

    def own(key: str, value: object) -> str:
        """The filters whose default of option ``key`` is ``value``, as a phrase."""
        names = [e for e in estimators() if e != "dr" and option_defaults(e)[key] == value]
        return " and ".join(filter(None, [", ".join(names[:-1]), names[-1]]))

    r.add_argument(
        "--association",
        default=None,
        metavar="{ml,jcbb}",
        help="how the filters match readings to landmarks without ids: ml (individual "
        "compatibility) or jcbb (joint compatibility branch and bound over each scan); "
        f"default: each filter's own (jcbb for {own('association', 'jcbb')}, ml for the others)",
    )
    r.add_argument(
        "--constellation",
        default=None,
        choices=("on", "off"),
        help="match a scan whose readings mostly fall between the gates (the pose far off "
        "after a sharp turn) to the map as a rigid constellation; default: each filter's "
        f"own (on for {own('constellation', True)})",
    )
    r.add_argument(
        "--landmark-existence",
        default=None,
        metavar="{counts,evidence}",
        help="when a landmark found without ids enters the map and goes: counts (after two "
        "sightings; a tentative one missed three times goes) or evidence (a log-odds "
        "existence filter on the sensor's detection and clutter rates); default: each "
        f"filter's own (evidence for {own('landmark_existence', 'evidence')}, counts for the "
        "others)",
    )
    r.add_argument(
        "--config",
        type=Path,
        default=None,
        help="TOML file with any of: " + ", ".join(RUN_CONFIG_KEYS) + " (command-line options win)",
    )
    r.add_argument(
        "--out", type=Path, default=None, help="output folder (default runs/<scenario>-seed<N>/)"
    )
    r.add_argument("--json", action="store_true", help="print summary.json instead of the table")
    r.add_argument(
        "--rerun",
        type=Path,
        default=None,
        metavar="FILE.rrd",
        help="also write a Rerun recording (open it with: rerun FILE.rrd; needs "
        "pip install 'rerun-sdk>=0.24')",
    )
    r.add_argument("--no-plot", action="store_true", help="do not draw figure.png")

    w = sub.add_parser(
        "sweep",
        help="run a grid of scenarios × filters × parameters × seeds on Dask",
    )
    w.add_argument("config", help=f"a sweep file (*.toml) or a built-in: {', '.join(BUILTIN)}")
    w.add_argument("--out", type=Path, default=None, help="output folder (default sweeps/<name>/)")
    where = w.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler", default=None, help="address of a running Dask scheduler (tcp://HOST:PORT)"
    )
    where.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes of the local cluster (default: one per core; 0: no Dask)",
    )
    w.add_argument(
        "--resume", action="store_true", help="keep the stored rows, run only the missing ones"
    )
    w.add_argument("--json", action="store_true", help="print what the sweep did as JSON")

    rp = sub.add_parser(
        "report",
        help="tables and plots of a sweep's results",
    )
    rp.add_argument("directory", type=Path, help="the sweep's output folder")
    return p


def command_sweep(args: argparse.Namespace) -> int:
    from .sweep import load_sweep, run_sweep

    sweep = load_sweep(args.config)
    out = args.out if args.out is not None else Path("sweeps") / sweep.name
    done = run_sweep(
        sweep,
        out,
        scheduler=args.scheduler,
        workers=args.workers,
        resume=args.resume,
        progress=False if args.json else None,
    )
    if args.json:
        print(json.dumps(done.as_dict(), indent=2))
    else:
        print(
            f"{sweep.name}: {done.runs} runs ({done.stored} stored before, {done.new} run now, "
            f"{done.failed} failed) in {done.wall_s:.1f} s wall; the runs took "
            f"{done.run_s:.1f} s, of which estimation {done.estimation_s:.1f} s"
        )
        print(f"written to {done.results}; tables and plots: ramf report {out}")
    if done.lost:
        print(
            f"ramf: error: {done.lost} runs not done (workers lost); --resume runs them",
            file=sys.stderr,
        )
        return 1
    return 0


def command_report(args: argparse.Namespace) -> int:
    from .report import report

    text = report(args.directory)
    tables = sum(line.startswith("## ") for line in text.splitlines())
    print(f"{args.directory}: {tables} tables written to {args.directory / 'report.md'}")
    return 0


def read_run_config(path: Path) -> dict[str, Any]:
    """The run options of a --config file, checked key by key."""
    data = read_toml(path)
    for key, value in data.items():
        if key not in RUN_CONFIG_KEYS:
            raise InputError(f"{path}: {key}: unknown key (known: {', '.join(RUN_CONFIG_KEYS)})")
        expected = RUN_CONFIG_KEYS[key]
        if isinstance(value, bool) and expected is int or not isinstance(value, expected):
            raise InputError(f"{path}: {key}: wrong type {type(value).__name__}")
    return data


def command_run(args: argparse.Namespace) -> int:
    from .experiment import failed, parse_filters, run_experiment
    from .output import table
    from .sources import load, scenario_of, stem

    config = read_run_config(args.config) if args.config else {}

    def option(name: str, default: Any) -> Any:
        value = getattr(args, name)
        return value if value is not None else config.get(name, default)

    seed = option("seed", 1)
    particles = option("particles", option_defaults()["particles"])
    association = option("association", None)
    constellation = option("constellation", None)
    if isinstance(constellation, str):
        constellation = constellation == "on"
    existence = option("landmark_existence", None)
    try:  # the core's checks, under the flags' names
        chosen = {"association": association, "landmark_existence": existence}
        given = {k: v for k, v in chosen.items() if v is not None}
        check_options("dr", seed=seed, particles=particles, **given)
    except InputError as e:
        flag, _, reason = str(e).partition(":")
        raise InputError(f"--{flag.replace('_', '-')}:{reason}") from None
    filters = parse_filters(option("filters", default_filters()))
    name = option("scenario", "paper-sim2")
    source = load(name, seed)
    scenario = scenario_of(source)
    out = option("out", None)
    out = Path(out) if out is not None else Path("runs") / f"{stem(name, source)}-seed{seed}"
    summary = run_experiment(
        source,
        filters,
        seed=seed,
        particles=particles,
        known_correspondences=bool(option("known_correspondences", False)),
        association=association,
        constellation=constellation,
        landmark_existence=existence,
        out=out,
        plot=not args.no_plot and config.get("plot", True),
        progress=not args.json and sys.stderr.isatty(),
        rerun=args.rerun,
    )
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(
            f"{scenario.name}, seed {seed}: {scenario.steps} steps, "
            f"{len(scenario.landmarks)} landmarks"
        )
        for note in summary.get("corrections", []):
            print(f"corrected: {note}")
        print(table(summary["filters"]))
        print(f"written to {out}/")
    for name, error in failed(summary).items():
        print(f"ramf: {name} failed: {error}", file=sys.stderr)
    return 1 if failed(summary) else 0


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0].startswith("--") and argv[0] not in ("--help", "--version"):
        argv = ["run", *argv]
    args = parser().parse_args(argv)
    if args.command is None:
        args = parser().parse_args(["run"])
    commands = {"run": command_run, "sweep": command_sweep, "report": command_report}
    try:
        return commands[args.command](args)
    except RamfError as e:
        print(f"ramf: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        hint = " (ramf sweep ... --resume completes a sweep)" if args.command == "sweep" else ""
        print(f"ramf: interrupted{hint}", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `ramf run --json | head`: the reader left; say nothing
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as e:  # an internal error: one line unless debugging
        if os.environ.get("RAMF_DEBUG"):
            raise
        print(
            f"ramf: internal error: {type(e).__name__}: {e} (RAMF_DEBUG=1 for details)",
            file=sys.stderr,
        )
        return 1
