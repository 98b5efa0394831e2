"""Running an estimator over a scenario, and the estimators' options.

Every option's key, default and documentation come from the Rust core
(``ramf-core/src/options.rs``): :func:`option_defaults`, :func:`ramf_defaults` and the
option list in :func:`run`'s help are read from there, never copied.
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable

from . import _core
from ._core import RunResult, Scenario


def estimators() -> list[str]:
    """The names :func:`run` and :class:`Filter` accept."""
    return list(_core.estimators())


def option_defaults(estimator: str | None = None) -> dict[str, object]:
    """Every estimator option (a keyword of :func:`run` and :class:`Filter`) with its
    default for ``estimator``; without one, the defaults all estimators share (where one
    differs, such as ``association``, the value shown is the common base)."""
    return dict(_core.option_defaults(estimator))


def ramf_defaults(profile: str = "ramf", known_correspondences: bool = False) -> dict[str, object]:
    """The settings of a RAMF profile (``ramf`` or ``ramf-paper``) that ``ramf_options``
    overrides; the profile's defaults depend on ``known_correspondences``."""
    return dict(_core.ramf_defaults(profile, known_correspondences))


def check_options(
    estimator: str, *, ramf_options: dict[str, object] | None = None, **options: object
) -> None:
    """Checks an estimator's name and options as :func:`run` would, without running it:
    raises :class:`InputError` naming the first bad one."""
    _core.check_options(estimator, ramf_options=ramf_options, **options)


def run(
    scenario: Scenario,
    estimator: str = "dr",
    *,
    ramf_options: dict[str, object] | None = None,
    progress: Callable[[int], object] | None = None,
    **options: object,
) -> RunResult:
    """Runs one estimator over a whole scenario (the loop runs in Rust).

    Args:
        scenario: from :func:`paper_scenario`, :func:`load_scenario` or
            :meth:`Scenario.from_arrays`.
        estimator: a name from :func:`estimators`.
        ramf_options: overrides of RAMF's settings (``ramf`` and ``ramf-paper`` only), on
            top of the profile's (:func:`ramf_defaults`); keys below.
        progress: called with the number of steps done, every 1,000 steps and at the end
            (a progress bar; the CLI shows one on long runs).
        **options: estimator options, below; an unknown key or a bad value raises
            :class:`InputError` naming it.
    """
    return _core.run(scenario, estimator, ramf_options=ramf_options, progress=progress, **options)


def _option_list(defaults: dict[str, object], docs: dict[str, str]) -> str:
    """One paragraph per option; a default that is a dict (by estimator) is listed so."""
    items = []
    for key, text in docs.items():
        value = defaults[key]
        if isinstance(value, dict):
            by = ", ".join(f"{e} {v!r}" for e, v in value.items())
            head = f"{key} (default per estimator: {by}): "
        else:
            head = f"{key} (default {value!r}): "
        items.append(
            textwrap.fill(head + text, 88, initial_indent="    ", subsequent_indent="        ")
        )
    return "\n".join(items)


def options_help() -> str:
    """The documentation of every option, with the core's defaults (appended to the help
    of :func:`run`)."""
    docs = _core.option_docs()
    shared = option_defaults()
    slam = [e for e in estimators() if e != "dr"]
    per = {e: option_defaults(e) for e in slam}
    defaults = {
        k: {e: per[e][k] for e in slam} if len({repr(per[e][k]) for e in slam}) > 1 else v
        for k, v in shared.items()
    }
    return (
        "Estimator options:\n"
        + _option_list(defaults, docs["estimator"])
        + "\n\nRAMF settings (ramf_options; defaults of the 'ramf' profile, without ids;"
        + " ramf_defaults() gives the others):\n"
        + _option_list(ramf_defaults("ramf"), docs["ramf"])
        + "\n\ndocs/ramf.md gives the measurements behind RAMF's defaults.\n"
    )


run.__doc__ = f"{run.__doc__}\n{textwrap.indent(options_help(), '    ')}"
