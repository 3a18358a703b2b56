"""The one error tree of groundtune.

Every error the tool raises on purpose is a :class:`GroundtuneError`. Subclasses are also
builtins (``ScenarioError`` is a ``ValueError``, ``ParamTimeout`` a ``TimeoutError``) so that
callers who do not know this module still catch them sensibly. Failures reported by the vehicle
(remote) are kept apart from failures detected here (local). Chain with ``raise ... from err``.
"""

from __future__ import annotations

__all__ = [
    "GroundtuneError",
    "ScenarioError",
    "LinkBudgetError",
    "DataError",
    "IdentificationError",
    "EstimateRejected",
    "UnsafeGains",
    "LinkError",
    "LinkLost",
    "NoVehicle",
    "ParamTimeout",
    "ParamRejected",
    "ReplayWriteRefused",
]


class GroundtuneError(Exception):
    """Base of every error groundtune raises on purpose."""


class ScenarioError(GroundtuneError, ValueError):
    """A scenario file or setting is invalid (unknown key, wrong type, out of range)."""


class LinkBudgetError(ScenarioError):
    """The telemetry the identification needs does not fit the link budget."""


class DataError(GroundtuneError, ValueError):
    """Input data are unusable: missing column, NaN, non-monotonic time, too short for the band."""


class IdentificationError(GroundtuneError, ArithmeticError):
    """The identification could not be computed (singular regression, no delay minimum)."""


class EstimateRejected(GroundtuneError):
    """An estimate was computed but is not fit to be used (too little excitation, non-physical)."""


class UnsafeGains(GroundtuneError, ValueError):
    """A proposed gain update failed the safety checks; nothing was written."""


class LinkError(GroundtuneError, ConnectionError):
    """Local failure of the MAVLink link."""


class LinkLost(LinkError):
    """No heartbeat from the vehicle within the link-loss timeout."""


class NoVehicle(LinkLost):
    """No vehicle was ever reached: the link could not be opened, or no vehicle heartbeat came."""


class ParamTimeout(LinkError, TimeoutError):
    """A parameter read or write got no matching PARAM_VALUE after all retries."""

    def __init__(self, name: str, value: float | None, tries: int) -> None:
        self.name, self.value, self.tries = name, value, tries
        what = "read" if value is None else f"write of {value!r}"
        super().__init__(f"parameter {name}: {what} not confirmed after {tries} tries")


class ParamRejected(GroundtuneError):
    """The vehicle refused a parameter write (remote): echo with another value, or PARAM_ERROR."""

    def __init__(self, name: str, value: float, reason: str) -> None:
        self.name, self.value, self.reason = name, value, reason
        super().__init__(f"parameter {name} = {value!r} rejected by the vehicle: {reason}")


class ReplayWriteRefused(GroundtuneError, PermissionError):
    """Something tried to write a parameter while replaying a recording."""
