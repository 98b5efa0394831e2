"""``ramf report DIR``: tables and plots of a sweep's results.parquet.

- One table per setting (scenario and the parameter values that vary in the sweep): each
  estimator's mean ± 95% confidence half-width (Student t) of every metric over its seeds,
  the median of the per-run median NEES, and the count of failed runs.
- Paired comparisons on equal seeds: each RAMF profile against every other estimator, for
  the ATE and the aligned map RMSE — the fraction of seeds it wins (lower error) and the
  mean difference (RAMF minus the other) with its 95% half-width.
- On one scenario, a parameter that varies alone, or parameters stepped together (a noise
  ladder), also get one compact table per metric: a row per rung, a column per estimator.
- Plots: ``noise.png`` (error against motion noise, when that varies), ``box.png`` (ATE
  per estimator for each setting; the aligned map RMSE where a recording has no pose
  truth), ``runtime.png`` (µs per step against particles, when
  those vary).

Everything is written to ``DIR/report.md`` and the figures beside it.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from . import _core
from .errors import InputError
from .metrics import METRICS
from .sweep import PARAMETERS, RESULTS, read_rows

COLUMNS: dict[str, str] = {m.key: m.report for m in METRICS if m.report}
"""The metrics of the per-setting tables (mean ± 95% CI each)."""

PAIRED = ("ate_rmse_m", "map_rmse_aligned_m")
RAMF_PROFILES = ("ramf", "ramf-paper")
LABELS = {
    "sigma_turn_deg": ("σ_θ", "°"),
    "sigma_distance": ("σ_d", " m"),
    "sigma_range": ("σ_r", " m"),
    "sigma_bearing_deg": ("σ_b", "°"),
    "field_of_view_deg": ("FOV", "°"),
    "detection_probability": ("P_D", ""),
    "clutter_rate": ("clutter", "/scan"),
    "particles": ("N", ""),
    "known_correspondences": ("known ids", ""),
    "association": ("association", ""),
    "constellation": ("constellation", ""),
    "landmark_existence": ("existence", ""),
    "existence_concentration": ("κ", ""),
    "gate_probability": ("gate", ""),
    "resample_threshold": ("resample", ""),
}


def mean_ci(values: Sequence[float]) -> tuple[float, float, int]:
    """(mean, 95% half-width by Student's t, n) of the finite values; NaN if none."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    if v.size == 0:
        return math.nan, math.nan, 0
    if v.size == 1:
        return float(v[0]), math.nan, 1
    half = stats.t.ppf(0.975, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size)
    return float(v.mean()), float(half), int(v.size)


def fmt(mean: float, half: float) -> str:
    """``mean ± half`` with three significant digits; ``–`` for no value."""
    if math.isnan(mean):
        return "–"
    text = f"{mean:.3g}"
    return text if math.isnan(half) else f"{text} ± {half:.2g}"


def varying(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The parameters that take more than one value for one estimator (a default that
    differs between estimators, such as ``association``, is not a setting of the sweep)."""
    estimators = {r["estimator"] for r in rows}
    return [
        p for p in PARAMETERS if len({(r["estimator"], r.get(p)) for r in rows}) > len(estimators)
    ]


def stepped_together(rows: Sequence[dict[str, Any]], params: Sequence[str]) -> bool:
    """Whether the varying parameters form one ladder (each value fixes all the others)."""
    rungs = {tuple(r[p] for p in params) for r in rows}
    return all(len({r[p] for r in rows}) == len(rungs) for p in params)


def setting_label(scenario: str, names: Sequence[str], values: Sequence[Any]) -> str:
    parts = [scenario]
    for n, v in zip(names, values, strict=True):
        symbol, unit = LABELS[n]
        parts.append(f"{symbol} = {v:g}{unit}" if isinstance(v, float) else f"{symbol} = {v}")
    return ", ".join(parts)


def short_name(scenario: str) -> str:
    """A scenario's name with each folder or file in it cut to its last component
    (``mrclam:/data/mrclam-dataset7:3`` → ``mrclam:mrclam-dataset7:3``), for plot titles."""
    return ":".join(Path(part).name if "/" in part else part for part in scenario.split(":"))


def box_metric(group: Sequence[dict[str, Any]]) -> str | None:
    """What a setting's box plot shows: the ATE where any run has one, else the aligned
    map RMSE, else nothing."""
    for metric in ("ate_rmse_m", "map_rmse_aligned_m"):
        if any(r.get(metric) is not None for r in group):
            return metric
    return None


def ordered(names: set[str]) -> list[str]:
    """Estimators in the library's order (dr, ekf, ukf, fastslam…, ramf…)."""
    order = list(_core.estimators())
    return sorted(names, key=lambda n: order.index(n) if n in order else len(order))


def report(directory: Path) -> str:
    """Writes report.md and the figures into ``directory``; returns the markdown."""
    rows = read_rows(directory / RESULTS)
    if not rows:
        raise InputError(f"{directory / RESULTS}: no results (run `ramf sweep` first)")
    params = varying(rows)
    settings: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        settings.setdefault((r["scenario"], *(r[p] for p in params)), []).append(r)
    keys = sorted(settings, key=lambda k: tuple((x is None, x) for x in k))

    lines = [f"# Sweep report: {directory}", ""]
    versions = sorted({r["ramf_version"] for r in rows})
    seeds = len({r["seed"] for r in rows})
    lines += [
        f"{len(rows)} runs, {seeds} seeds, ramf {', '.join(versions)}; "
        "mean ± 95% confidence half-width over the seeds; NEES median = median over the "
        "runs of each run's median pose NEES (3 dof).",
        "",
    ]
    for key in keys:
        group = settings[key]
        lines += [f"## {setting_label(key[0], params, key[1:])}", ""]
        lines += setting_table(group)
        lines += [""]
        lines += paired_table(group)
    if params and stepped_together(rows, params) and len({r["scenario"] for r in rows}) == 1:
        lines += ladder_tables(rows, params)
    figures = plots(rows, params, settings, keys, directory)
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{f}]({f})" for f in figures]
        lines += [""]
    text = "\n".join(lines)
    (directory / "report.md").write_text(text, encoding="utf-8")
    return text


def setting_table(group: Sequence[dict[str, Any]]) -> list[str]:
    header = ["estimator", "runs", "failed", *COLUMNS.values(), "NEES median"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for est in ordered({r["estimator"] for r in group}):
        runs = [r for r in group if r["estimator"] == est]
        ok = [r for r in runs if r["error"] is None]
        cells = [est, str(len(runs)), str(len(runs) - len(ok))]
        cells += [fmt(*mean_ci([r[m] for r in ok])[:2]) for m in COLUMNS]
        medians = [r["nees_pose_median"] for r in ok if r["nees_pose_median"] is not None]
        cells.append(f"{np.median(medians):.3g}" if medians else "–")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def paired(
    group: Sequence[dict[str, Any]], a: str, b: str, metric: str
) -> tuple[float, float, float, int]:
    """(win rate of a, mean of a − b, its 95% half-width, pairs) on the seeds both have."""
    by_seed = {
        (r["estimator"], r["seed"]): r[metric]
        for r in group
        if r["error"] is None and r[metric] is not None
    }
    seeds = sorted({s for (e, s) in by_seed if e == a} & {s for (e, s) in by_seed if e == b})
    if not seeds:
        return math.nan, math.nan, math.nan, 0
    d = np.array([by_seed[(a, s)] - by_seed[(b, s)] for s in seeds])
    mean, half, n = mean_ci(d.tolist())
    return float(np.mean(d < 0)), mean, half, n


def paired_table(group: Sequence[dict[str, Any]]) -> list[str]:
    names = ordered({r["estimator"] for r in group})
    lines: list[str] = []
    for a in (p for p in RAMF_PROFILES if p in names):
        rows = []
        for b in (n for n in names if n != a):
            for metric in PAIRED:
                win, mean, half, n = paired(group, a, b, metric)
                if n:
                    rows.append(
                        f"| {b} | {COLUMNS[metric]} | {n} | {win:.0%} | {fmt(mean, half)} |"
                    )
        if rows:
            lines += [
                f"Paired on equal seeds: `{a}` against each estimator "
                f"(win = lower error; difference = {a} − other).",
                "",
                "| against | metric | pairs | win rate | mean difference |",
                "|---|---|---|---|---|",
                *rows,
                "",
            ]
    return lines


def ladder_tables(rows: Sequence[dict[str, Any]], params: Sequence[str]) -> list[str]:
    """One table per metric: a row per rung of ``params``, a column per estimator."""
    names = ordered({r["estimator"] for r in rows})
    rungs = sorted({tuple(r[p] for p in params) for r in rows})
    head = " / ".join(f"{LABELS[p][0]}{LABELS[p][1]}" for p in params)
    lines: list[str] = []
    for metric in PAIRED + ("nees_pose_mean",):
        lines += [f"## {COLUMNS[metric]} against {head}", ""]
        lines += ["| " + " | ".join([head, *names]) + " |"]
        lines += ["|" + "---|" * (len(names) + 1)]
        for rung in rungs:
            cells = [" / ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in rung)]
            for n in names:
                sel = [
                    r[metric]
                    for r in rows
                    if r["estimator"] == n
                    and tuple(r[p] for p in params) == rung
                    and r["error"] is None
                ]
                cells.append(fmt(*mean_ci(sel)[:2]))
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def plots(
    rows: Sequence[dict[str, Any]],
    params: Sequence[str],
    settings: dict[tuple[Any, ...], list[dict[str, Any]]],
    keys: Sequence[tuple[Any, ...]],
    directory: Path,
) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    names = ordered({r["estimator"] for r in rows})
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    colors = {n: cycle[i % len(cycle)] for i, n in enumerate(names)}  # the same in every panel
    noise = next((p for p in ("sigma_turn_deg", "sigma_distance") if p in params), None)
    if noise is not None:
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
        values = sorted({r[noise] for r in rows})
        for ax, metric in zip(axes, PAIRED, strict=True):
            for n in names:
                stats_ = [
                    mean_ci(
                        [
                            r[metric]
                            for r in rows
                            if r["estimator"] == n and r[noise] == v and r["error"] is None
                        ]
                    )
                    for v in values
                ]
                mean = np.array([s[0] for s in stats_])
                if np.all(np.isnan(mean)):
                    continue
                half = np.nan_to_num(np.array([s[1] for s in stats_]))
                low = np.minimum(half, 0.9 * mean)  # a log axis cannot show bars through 0
                ax.errorbar(
                    values,
                    np.where(mean > 0, mean, np.nan),
                    yerr=[low, half],
                    marker="o",
                    ms=3,
                    capsize=2,
                    color=colors[n],
                    label=n,
                )
            symbol, unit = LABELS[noise]
            ax.set_xlabel(f"{symbol} [{unit.strip()}]")
            ax.set_ylabel(COLUMNS[metric])
            ax.set_yscale("log")
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize=8)
        fig.suptitle("error against motion noise (mean ± 95% CI)")
        fig.tight_layout()
        fig.savefig(directory / "noise.png", dpi=110)
        plt.close(fig)
        written.append("noise.png")

    # Each setting's ATE, or where it has none (no pose truth: Freiburg) its aligned map.
    panels = [(key, m) for key in keys if (m := box_metric(settings[key])) is not None][:12]
    if panels:
        cols = min(3, len(panels))
        nrows = math.ceil(len(panels) / cols)
        fig, axes = plt.subplots(nrows, cols, figsize=(5 * cols, 3.6 * nrows), squeeze=False)
        for ax, (key, metric) in zip(axes.flat, panels, strict=False):
            group = settings[key]
            data = [
                [r[metric] for r in group if r["estimator"] == n and r[metric] is not None]
                for n in names
            ]
            ax.boxplot(data, tick_labels=names, showfliers=True)
            label = setting_label(short_name(key[0]), params, key[1:])
            ax.set_title(textwrap.fill(label, 60), fontsize=9)
            ax.set_ylabel(COLUMNS[metric])
            ax.set_yscale("log")
            ax.tick_params(axis="x", labelrotation=45, labelsize=8)
        for ax in list(axes.flat)[len(panels) :]:
            ax.set_visible(False)
        fig.tight_layout()
        fig.savefig(directory / "box.png", dpi=110)
        plt.close(fig)
        written.append("box.png")

    if "particles" in params:
        fig, ax = plt.subplots(figsize=(6, 4.2))
        counts = sorted({r["particles"] for r in rows})
        for n in names:
            med = [
                np.median(
                    [
                        r["step_mean_us"]
                        for r in rows
                        if r["estimator"] == n and r["particles"] == c and r["step_mean_us"]
                    ]
                    or [np.nan]
                )
                for c in counts
            ]
            ax.plot(counts, med, marker="o", color=colors[n], label=n)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("particles")
        ax.set_ylabel("µs per step (median)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(directory / "runtime.png", dpi=110)
        plt.close(fig)
        written.append("runtime.png")
    return written
