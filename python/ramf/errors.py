"""Exceptions raised by ramf.

Every error from bad input derives from :class:`InputError` (a :class:`ValueError`), so
``except ValueError`` keeps working; the command line prints its message on one line and
exits with status 2.
"""

from __future__ import annotations


class RamfError(Exception):
    """Base class of every error ramf raises on purpose."""


class InputError(RamfError, ValueError):
    """An option, array or parameter is invalid (negative σ, wrong shape, NaN, ...)."""


class ScenarioError(InputError):
    """A scenario (file or data) is invalid.

    ``source`` names the file (or ``None``) and ``key`` the offending key, where known.
    """

    def __init__(self, message: str, source: str | None = None, key: str | None = None):
        self.source = source
        self.key = key
        prefix = f"{source}: " if source else ""
        where = f"{key}: " if key else ""
        super().__init__(f"{prefix}{where}{message}")


class NumericalError(RamfError, ArithmeticError):
    """A numerical fault: a covariance that lost positive definiteness, for one, or a filter
    that lost track beyond what its model represents (UKF-SLAM's heading). Raised from a
    run, its message starts with the step (``step 181: ...``)."""


class InternalError(RamfError, RuntimeError):
    """A bug in ramf (a Rust panic caught at the boundary): please report it."""
