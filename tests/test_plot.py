"""Figures (#16): lettered panels, one legend naming every mark, the ATE kind in titles,
and no text overlapping another for 1, 4 or 8 filters."""

from __future__ import annotations

import itertools

import pytest

import ramf
from ramf.plot import figure

FILTERS = ["ukf", "dr", "ekf", "fastslam1", "fastslam2", "ramf", "ramf-paper"]


@pytest.fixture(scope="module")
def runs():
    s = ramf.paper_scenario(1, 1)
    results = [ramf.run(s, e, seed=1) for e in FILTERS[:7]]
    return s, results + results[:1], {r.estimator: ramf.evaluate(r, s) for r in results}


@pytest.mark.parametrize("count", [1, 4, 8])
def test_panels_are_lettered_and_no_text_overlaps(runs, count):
    scenario, results, metrics = runs
    fig = figure(scenario, results[:count], metrics)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    axes = [ax for ax in fig.axes if ax.get_visible()]
    titles = [ax.title.get_text() for ax in axes]
    assert [t[:3] for t in titles] == [f"({chr(ord('a') + i)})" for i in range(count)]
    assert all("ATE (unaligned)" in t for t in titles)
    (legend,) = fig.legends
    labels = {t.get_text() for t in legend.get_texts()}
    assert {"true landmarks", "estimated landmarks", "estimated path", "true path"} <= labels
    assert any("95% ellipses" in label for label in labels)
    texts = [fig._suptitle, legend, *(ax.title for ax in axes)]  # noqa: SLF001
    texts += [ax.xaxis.label for ax in axes] + [ax.yaxis.label for ax in axes]
    boxes = [t.get_window_extent(renderer) for t in texts]
    for (i, a), (j, b) in itertools.combinations(enumerate(boxes), 2):
        assert not a.overlaps(b), (count, texts[i], texts[j])
