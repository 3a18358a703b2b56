"""Parameter files as QGroundControl and Mission Planner move them: read, write, detect.

Two formats:

- ``qgc``: QGroundControl's tab-separated ``.params`` file. ``#`` comment lines, then one line per
  parameter: ``vehicle-id<TAB>component-id<TAB>NAME<TAB>VALUE<TAB>TYPE`` with TYPE the
  MAV_PARAM_TYPE number (9 = REAL32, 6 = INT32, ...).
- ``mp``: Mission Planner's ``.param`` file: ``NAME,VALUE`` per line, ``#`` comments.

Reading detects the format line by line (a tab-separated line of five fields is ``qgc``, a
comma-separated pair is ``mp``; both in one file is refused). Every bad line raises
:class:`~groundtune.errors.DataError` naming the file and the line: a value that is not a finite
number, a name that is not a MAVLink parameter name (1-16 characters), a name given twice.
Values are written with Python's shortest round-trip representation, so a float read back is the
float written.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from groundtune.errors import DataError

__all__ = ["ParamFile", "FORMATS", "format_for_path", "format_param_file", "parse_param_file",
           "read_param_file", "write_param_file"]

Format = Literal["qgc", "mp"]
FORMATS: tuple[Format, ...] = ("qgc", "mp")
REAL32 = 9
_NAME = re.compile(r"^[A-Za-z0-9_]{1,16}$")


@dataclass(frozen=True)
class ParamFile:
    """A parsed parameter file: values in file order, their MAV_PARAM_TYPE where the file says
    (``qgc`` only), and the format it was written in."""

    values: dict[str, float]
    types: dict[str, int]
    format: Format
    source: str


def format_for_path(path: str | Path) -> Format:
    """The format a file name implies: ``.params``/``.txt`` QGroundControl, ``.param`` Mission
    Planner.

    Raises
    ------
    DataError
        Any other suffix (give the format explicitly).
    """
    suffix = Path(path).suffix.lower()
    if suffix in (".params", ".txt"):
        return "qgc"
    if suffix == ".param":
        return "mp"
    raise DataError(f"{str(path)!r}: cannot tell the parameter file format from the suffix "
                    f"{suffix or '(none)'!r}; valid: .params (QGroundControl), .param (Mission "
                    f"Planner), or give the format ({', '.join(FORMATS)})")


def _number(value: float) -> str:
    return str(int(value)) if value.is_integer() and abs(value) < 2**53 else repr(value)


def format_param_file(values: Mapping[str, float], fmt: Format, *,
                      types: Mapping[str, int] | None = None, system_id: int = 1,
                      component_id: int = 1, comment: str = "") -> str:
    """The text of a parameter file with ``values`` (in their order)."""
    if fmt not in FORMATS:
        raise DataError(f"unknown parameter file format {fmt!r}; valid: {', '.join(FORMATS)}")
    head = [f"# {line}" if line else "#" for line in comment.splitlines()]
    lines = list(head)
    if fmt == "qgc":
        lines.append("# Vehicle-Id Component-Id Name Value Type")
    for name, value in values.items():
        text = _number(float(value))
        if fmt == "qgc":
            kind = (types or {}).get(name, REAL32)
            lines.append(f"{system_id}\t{component_id}\t{name}\t{text}\t{kind}")
        else:
            lines.append(f"{name},{text}")
    return "\n".join(lines) + "\n"


def write_param_file(path: str | Path, values: Mapping[str, float], fmt: Format | None = None,
                     **kwargs: object) -> Path:
    """Write ``values`` to ``path`` (format from the suffix when not given); returns the path."""
    p = Path(path)
    text = format_param_file(values, fmt or format_for_path(p), **kwargs)  # type: ignore[arg-type]
    p.write_text(text, encoding="utf-8")
    return p


def _value(text: str, where: str, name: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise DataError(f"{where}: the value of {name} is {text!r}, not a number") from None
    if not math.isfinite(value):
        raise DataError(f"{where}: the value of {name} is {text!r}, not a finite number")
    return value


def _split(line: str, where: str) -> tuple[Format, str, str, int | None]:
    if "\t" in line:
        fields = line.split("\t")
        if len(fields) != 5:
            raise DataError(f"{where}: a QGroundControl line has 5 tab-separated fields "
                            f"(vehicle, component, name, value, type), got {len(fields)}")
        kind = fields[4].strip()
        if not kind.isdigit():
            raise DataError(f"{where}: parameter type {kind!r} is not a MAV_PARAM_TYPE number")
        return "qgc", fields[2].strip(), fields[3].strip(), int(kind)
    fields = line.split(",")
    if len(fields) != 2:
        raise DataError(f"{where}: expected NAME,VALUE (Mission Planner) or 5 tab-separated "
                        f"fields (QGroundControl), got {line!r}")
    return "mp", fields[0].strip(), fields[1].strip(), None


def parse_param_file(text: str, source: str = "<text>") -> ParamFile:
    """Parse the text of a parameter file of either format.

    Raises
    ------
    DataError
        A malformed line, a non-number, a bad or repeated name, mixed formats, or no parameter.
    """
    values: dict[str, float] = {}
    types: dict[str, int] = {}
    seen: set[Format] = set()
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip("\r\n")
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        where = f"{source} line {number}"
        fmt, name, value_text, kind = _split(line, where)
        seen.add(fmt)
        if len(seen) > 1:
            raise DataError(f"{where}: mixes QGroundControl and Mission Planner lines")
        if not _NAME.match(name):
            raise DataError(f"{where}: {name!r} is not a parameter name (1-16 letters, digits, _)")
        if name in values:
            raise DataError(f"{where}: {name} is given twice")
        values[name] = _value(value_text, where, name)
        if kind is not None:
            types[name] = kind
    if not values:
        raise DataError(f"{source}: no parameter lines (expected NAME,VALUE or QGroundControl's "
                        "tab-separated lines)")
    return ParamFile(values, types, "qgc" if "qgc" in seen else "mp", source)


def read_param_file(path: str | Path) -> ParamFile:
    """Read and parse a parameter file.

    Raises
    ------
    DataError
        The file is missing, unreadable, not UTF-8, or malformed (see :func:`parse_param_file`).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DataError(f"parameter file {str(p)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DataError(f"cannot read parameter file {str(p)!r}: {err}") from err
    return parse_param_file(text, str(p))
