"""The SITL's sans-I/O parameter server over the one table of vehicle parameters.

Every tunable the SITL exposes over MAVLink is declared once in :data:`PARAM_TABLE` (name of at
most 16 characters, MAVLink type, default, bounds, unit, description; the table and the value
encodings are :mod:`sitl_bridge.param_table`, re-exported here). :class:`ParamServer` holds
the current values and implements the decisions of the MAVLink parameter protocol without any
I/O: the MAVLink endpoint (:mod:`sitl_bridge.server`) turns its results into PARAM_VALUE and
PARAM_ERROR messages.

Protocol decisions (see ../shared/notes/peers-and-protocol.md §6.1):

- Integer parameters use the C-cast encoding (the float field carries the integer value, as in
  ArduPilot; the endpoint advertises ``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST``).
- A PARAM_SET whose ``param_type`` is an integer type for a REAL32 parameter is a type mismatch;
  REAL32 (pymavlink's default) is accepted for integer parameters when the value is integral.
- Unknown name: no change, error ``DOES_NOT_EXIST``. Out of range, NaN/Inf, non-integral value for
  an integer parameter, or an ordering violation (``RC2_MIN < RC2_TRIM < RC2_MAX``, same for
  ``SERVO2_*``): refused, value unchanged, error ``VALUE_OUT_OF_RANGE`` / ``TYPE_MISMATCH``. The
  endpoint echoes the unchanged value in every refused case whose name exists.

Dialects (``policy``): ``"sitl"`` is the above. ``"ardupilot"`` (the ArduPlane-style
personality): any finite value is accepted and C-cast into the parameter's type (integers
rounded by ±0.01 then truncated, constrained to the type's range; no bounds, no ordering
checks; ``param_type`` ignored), NaN/Inf refused with VALUE_OUT_OF_RANGE. ``"px4"``: the
``param_type`` must be the parameter's own (INT32 carries the integer's bytes, see
:func:`bytewise_encode`), no bounds checks. The table's bounds are then documentation only.

Parameter files are text: one ``NAME,VALUE`` (or ``NAME VALUE`` / ``NAME<TAB>VALUE``) per line,
``#`` starts a comment; the format QGroundControl and MAVProxy also read.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

from groundtune.errors import ScenarioError
from sitl_bridge.param_table import (
    INT_TYPES,
    KNOWN_WIRE_TYPES,
    MAX_NAME_LEN,
    PARAM_TABLE,
    ParamErrorCode,
    ParamSpec,
    ParamType,
    bytewise_decode,
    bytewise_encode,
    c_cast,
    decode_param_id,
    to_float32,
)

__all__ = [
    "ParamType",
    "ParamErrorCode",
    "ParamSpec",
    "SetResult",
    "PARAM_TABLE",
    "ParamServer",
    "ParamFileError",
    "parse_param_text",
    "format_param_text",
    "decode_param_id",
    "POLICIES",
    "MAX_NAME_LEN",
    "bytewise_encode",
    "bytewise_decode",
    "c_cast",
]

#: Parameter-protocol dialects of :class:`ParamServer`.
POLICIES = ("sitl", "ardupilot", "px4")

class ParamFileError(ScenarioError):
    """A parameter file line is unreadable, names an unknown parameter or is out of range."""


#: Pairs/triples that must stay strictly ordered (an autopilot would divide by their spans).
_ORDERED: tuple[tuple[str, str, str], ...] = (
    ("RC2_MIN", "RC2_TRIM", "RC2_MAX"),
    ("SERVO2_MIN", "SERVO2_TRIM", "SERVO2_MAX"),
)


@dataclass(frozen=True)
class SetResult:
    """Outcome of :meth:`ParamServer.set`.

    Attributes
    ----------
    name : str
        The requested name (decoded).
    accepted : bool
        True when the value was stored.
    value : float | None
        The value now held (unchanged when refused); None for an unknown name.
    index : int
        Table index, -1 for an unknown name.
    error : ParamErrorCode
        NO_ERROR when accepted.
    reason : str
        Human-readable reason when refused (names the bad value and the valid range).
    """

    name: str
    accepted: bool
    value: float | None
    index: int
    error: ParamErrorCode
    reason: str = ""


def _bound(limit: float, spec: ParamSpec) -> float:
    """A bound as the wire can carry it (float32 for REAL32 parameters)."""
    return limit if spec.is_integer else to_float32(limit)


class ParamServer:
    """Current values of the parameter table, and the decisions of the parameter protocol.

    Parameters
    ----------
    table : iterable of ParamSpec
        The rows; :data:`PARAM_TABLE` by default.
    overrides : mapping of str to float, optional
        Initial values replacing the defaults (validated like a PARAM_SET).
    policy : str
        The protocol dialect, one of :data:`POLICIES` (module docstring).

    Raises
    ------
    ParamFileError
        If an override names an unknown parameter or is refused.
    """

    def __init__(self, table: Iterable[ParamSpec] = PARAM_TABLE,
                 overrides: Mapping[str, float] | None = None, *, policy: str = "sitl"
                 ) -> None:
        if policy not in POLICIES:
            raise ValueError(f"unknown parameter policy {policy!r}; valid: {', '.join(POLICIES)}")
        self.policy = policy
        self._specs: tuple[ParamSpec, ...] = tuple(table)
        self._index = {s.name: i for i, s in enumerate(self._specs)}
        for spec in self._specs:
            if len(spec.name) > MAX_NAME_LEN or spec.name not in self._index:
                raise ValueError(f"bad parameter table row {spec.name!r}")
        self._values: list[float] = [s.default if s.is_integer else to_float32(s.default)
                                     for s in self._specs]
        if overrides:
            self.update(overrides, source="overrides")

    # --- reading -----------------------------------------------------------------------------
    @property
    def count(self) -> int:
        """Number of parameters (PARAM_VALUE.param_count)."""
        return len(self._specs)

    @property
    def specs(self) -> tuple[ParamSpec, ...]:
        """The table rows, in index order."""
        return self._specs

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __iter__(self) -> Iterator[tuple[str, float]]:
        return iter(zip((s.name for s in self._specs), self._values, strict=True))

    def index_of(self, name: str) -> int:
        """Index of ``name``, or -1 if unknown."""
        return self._index.get(name, -1)

    def spec(self, name: str) -> ParamSpec:
        """The table row of ``name``; KeyError naming the valid names if unknown."""
        idx = self._index.get(name)
        if idx is None:
            raise KeyError(f"unknown parameter {name!r}; known: {', '.join(self._index)}")
        return self._specs[idx]

    def get(self, name: str) -> float:
        """Current value of ``name`` (KeyError if unknown)."""
        return self._values[self._index[self.spec(name).name]]

    def at(self, index: int) -> tuple[ParamSpec, float]:
        """Row and value at ``index`` (IndexError if outside 0..count-1)."""
        if not 0 <= index < len(self._specs):
            raise IndexError(f"parameter index {index} outside 0..{len(self._specs) - 1}")
        return self._specs[index], self._values[index]

    def as_dict(self) -> dict[str, float]:
        """All current values by name."""
        return dict(iter(self))

    # --- writing -----------------------------------------------------------------------------
    def set(self, name: str | bytes, value: float, param_type: int | None = None) -> SetResult:
        """Apply a PARAM_SET; refuse it without changing anything when invalid.

        Parameters
        ----------
        name : str or bytes
            Parameter name (raw param_id accepted).
        value : float
            Requested value in the parameter's unit (C-cast encoding for integers).
        param_type : int, optional
            MAV_PARAM_TYPE sent with the request; None to skip the type check.

        Returns
        -------
        SetResult
            Whether it was stored, and the value now held.
        """
        key = decode_param_id(name)
        idx = self._index.get(key, -1)
        if idx < 0:
            return SetResult(key, False, None, -1, ParamErrorCode.DOES_NOT_EXIST,
                             f"unknown parameter {key!r}")
        spec = self._specs[idx]
        if self.policy == "ardupilot":
            error, reason, coerced = self._check_ardupilot(spec, value)
        elif self.policy == "px4":
            error, reason, coerced = self._check_px4(spec, value, param_type)
        else:
            error, reason, coerced = self._check(spec, value, param_type)
            if error is ParamErrorCode.NO_ERROR:
                error, reason = self._check_order(spec.name, coerced)
        if error is not ParamErrorCode.NO_ERROR:
            return SetResult(key, False, self._values[idx], idx, error, reason)
        self._values[idx] = coerced
        return SetResult(key, True, coerced, idx, ParamErrorCode.NO_ERROR)

    def update(self, values: Mapping[str, float], *, source: str = "values") -> None:
        """Set several values, all or nothing.

        Raises
        ------
        ParamFileError
            Naming the first refused entry and why; nothing is changed then.
        """
        saved = list(self._values)
        for name, value in values.items():
            result = self.set(name, value)
            if not result.accepted:
                self._values = saved
                raise ParamFileError(f"{source}: {name} = {value!r} refused: {result.reason}")

    @staticmethod
    def _check(spec: ParamSpec, value: float,
               param_type: int | None) -> tuple[ParamErrorCode, str, float]:
        if param_type is not None and param_type not in KNOWN_WIRE_TYPES:
            return ParamErrorCode.TYPE_UNSUPPORTED, f"unknown param_type {param_type}", value
        if param_type is not None and not spec.is_integer and param_type in INT_TYPES:
            return (ParamErrorCode.TYPE_MISMATCH,
                    f"{spec.name} is REAL32, got integer param_type {param_type}", value)
        if not math.isfinite(value):
            return (ParamErrorCode.VALUE_OUT_OF_RANGE, f"{spec.name} = {value!r} is not finite",
                    value)
        if spec.is_integer and value != round(value):
            return (ParamErrorCode.TYPE_MISMATCH,
                    f"{spec.name} is an integer parameter, got {value!r}", value)
        coerced = float(round(value)) if spec.is_integer else to_float32(value)
        if not _bound(spec.minimum, spec) <= coerced <= _bound(spec.maximum, spec):
            return (ParamErrorCode.VALUE_OUT_OF_RANGE,
                    f"{spec.name} = {value!r} outside [{spec.minimum:g}, {spec.maximum:g}]"
                    f" {spec.unit}".rstrip(), value)
        return ParamErrorCode.NO_ERROR, "", coerced

    @staticmethod
    def _check_ardupilot(spec: ParamSpec, value: float) -> tuple[ParamErrorCode, str, float]:
        if not math.isfinite(value):
            return (ParamErrorCode.VALUE_OUT_OF_RANGE, f"{spec.name} = {value!r} is not finite",
                    value)
        return ParamErrorCode.NO_ERROR, "", c_cast(value, spec.ptype)

    @staticmethod
    def _check_px4(spec: ParamSpec, value: float,
                   param_type: int | None) -> tuple[ParamErrorCode, str, float]:
        if param_type is not None and param_type != int(spec.ptype):
            return (ParamErrorCode.TYPE_MISMATCH, f"{spec.name} is {spec.ptype.name}, got "
                    f"param_type {param_type}", value)
        if not math.isfinite(value) or (spec.is_integer and value != round(value)):
            return (ParamErrorCode.TYPE_MISMATCH, f"{spec.name} = {value!r} is not a valid "
                    f"{spec.ptype.name}", value)
        return ParamErrorCode.NO_ERROR, "", float(value) if spec.is_integer else to_float32(value)

    def _check_order(self, name: str, value: float) -> tuple[ParamErrorCode, str]:
        for group in _ORDERED:
            if name not in group or not all(n in self._index for n in group):
                continue
            vals = [value if n == name else self._values[self._index[n]] for n in group]
            if not vals[0] < vals[1] < vals[2]:
                return (ParamErrorCode.VALUE_OUT_OF_RANGE,
                        f"{name} = {value:g} breaks {group[0]} < {group[1]} < {group[2]}"
                        f" (now {', '.join(f'{v:g}' for v in vals)})")
        return ParamErrorCode.NO_ERROR, ""

    # --- files -------------------------------------------------------------------------------
    def load(self, path: str | Path) -> None:
        """Load a parameter file (all or nothing; see :func:`parse_param_text`)."""
        file = Path(path)
        try:
            text = file.read_text(encoding="utf-8")
        except OSError as err:
            raise ParamFileError(f"cannot read parameter file {str(file)!r}: {err}") from err
        self.update(parse_param_text(text, source=str(file)), source=str(file))

    def save(self, path: str | Path) -> None:
        """Write all current values to a parameter file."""
        Path(path).write_text(format_param_text(self), encoding="utf-8")


def parse_param_text(text: str, *, source: str = "<text>") -> dict[str, float]:
    """Parse ``NAME,VALUE`` / ``NAME VALUE`` lines; ``#`` comments and blank lines skipped.

    Raises
    ------
    ParamFileError
        For a line that is not a name and a number (names the line).
    """
    values: dict[str, float] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        parts = body.replace(",", " ").replace("\t", " ").split()
        try:
            if len(parts) != 2:
                raise ValueError("expected NAME,VALUE")
            values[parts[0]] = float(parts[1])
        except ValueError as err:
            raise ParamFileError(f"{source}:{number}: {line.strip()!r}: {err}") from err
    return values


def format_param_text(server: ParamServer) -> str:
    """The parameter file text of all current values (``NAME,VALUE``, with units as comments)."""
    lines = ["# sitl_bridge parameters: NAME,VALUE"]
    for spec, (_, value) in zip(server.specs, server, strict=True):
        shown = f"{int(value)}" if spec.is_integer else repr(value)
        lines.append(f"{spec.name},{shown}  # {spec.unit} {spec.description}".rstrip())
    return "\n".join(lines) + "\n"
