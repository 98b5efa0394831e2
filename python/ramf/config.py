"""TOML files of options (``ramf run --config``, sweep files), read with errors naming them."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from .errors import InputError


def read_toml(path: Path, label: str | None = None) -> dict[str, Any]:
    """The parsed file; an unreadable or invalid file raises InputError naming ``label``."""
    label = str(path) if label is None else label
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise InputError(f"{label}: cannot read file ({e.strerror})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{label}: invalid TOML: {e}") from None
