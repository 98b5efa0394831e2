"""The experiments' `--variant NAME=JSON`: `ramf` with those options. The keys
`association` and `constellation` are the estimator's own options (`ramf.run(...,
association=...)`); the others are its `ramf_options`."""

from __future__ import annotations

import json
from typing import Any

ESTIMATOR_KEYS = ("association", "constellation")


def parse(arguments: list[str]) -> dict[str, str]:
    """NAME=JSON arguments as {name: JSON}, in order."""
    return {name: options for name, _, options in (a.partition("=") for a in arguments)}


def split(options: str | None) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """A variant's JSON (None: no variant) as (estimator options, ramf_options or None)."""
    ramf_options = json.loads(options) if options else {}
    estimator = {k: ramf_options.pop(k) for k in ESTIMATOR_KEYS if k in ramf_options}
    return estimator, ramf_options or None
