"""Reading and writing maneuver records as CSV files.

Format: optional comment lines starting with ``#`` (a line ``# v0_m_s = 24.384`` gives the trim
airspeed), then a header naming at least the columns ``t`` (s), ``alpha`` (rad), ``q`` (rad/s),
``az`` (g, body z, down positive), ``eta`` (rad, stick as elevator command) and ``delta``
(rad, elevator), in any order, then one row of numbers per sample. Extra columns are ignored.

Units are checked for plausibility (:data:`PLAUSIBLE`): a column whose values leave the physical
range of a fixed wing's short-period maneuver in the stated unit (α in degrees reads as more than
40° in radians; a_z in m/s² as more than 8 g) is one error naming the column, never a silently
wrong model. Every error names the file.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from groundtune.core.record import ShortPeriodRecord
from groundtune.errors import DataError

__all__ = ["COLUMNS", "PLAUSIBLE", "read_record", "write_record"]

COLUMNS: dict[str, str] = {
    "t": "t_s",
    "alpha": "alpha_rad",
    "q": "q_rad_s",
    "az": "az_g",
    "eta": "eta_rad",
    "delta": "delta_rad",
}

#: Largest plausible magnitude per column in its stated unit, and the likely wrong unit.
PLAUSIBLE: dict[str, tuple[float, str, str]] = {
    "alpha": (math.radians(40.0), "rad", "degrees"),
    "q": (math.radians(300.0), "rad/s", "deg/s"),
    "az": (8.0, "g", "m/s^2"),
    "eta": (math.radians(45.0), "rad", "degrees"),
    "delta": (math.radians(45.0), "rad", "degrees"),
}

_V0_COMMENT = re.compile(r"^#\s*v0_m_s\s*[=:]\s*([-+0-9.eE]+)\s*$")


def read_record(path: str | Path, v0_m_s: float | None = None) -> ShortPeriodRecord:
    """Read a record from a CSV file.

    Parameters
    ----------
    path : the file.
    v0_m_s : trim airspeed [m/s]; overrides the file's ``# v0_m_s = ...`` comment.

    Raises
    ------
    DataError
        Unreadable file, missing column, non-numeric cell, NaN, non-monotonic or non-uniform
        time, or no airspeed given.
    """
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise DataError(f"cannot read {path}: {err}") from err  # err names the file too
    comments = [ln.strip() for ln in lines if ln.lstrip().startswith("#")]
    body = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if not body:
        raise DataError(f"{path}: no header line with columns {', '.join(COLUMNS)}")
    columns = _parse_columns(path, body)
    _check_units(path, columns)
    v0 = v0_m_s if v0_m_s is not None else _v0_from_comments(path, comments)
    try:
        return ShortPeriodRecord(v0_m_s=v0, **{COLUMNS[name]: columns[name]  # type: ignore[arg-type]
                                               for name in COLUMNS})
    except DataError as err:
        raise DataError(f"{path}: {err}") from err


def _check_units(path: str | Path, columns: dict[str, np.ndarray]) -> None:
    for name, (limit, unit, likely) in PLAUSIBLE.items():
        values = columns[name]
        peak = float(np.max(np.abs(values))) if values.size else 0.0
        if peak > limit:
            raise DataError(
                f"{path}: column {name} reaches {peak:.4g} {unit}, beyond the plausible "
                f"{limit:.3g} {unit} of a short-period maneuver: is it in {likely}? The file's "
                f"units are t s, alpha rad, q rad/s, az g, eta rad, delta rad")


def write_record(path: str | Path, record: ShortPeriodRecord, comments: Iterable[str] = ()) -> None:
    """Write a record as CSV (with its ``# v0_m_s`` comment and any extra comment lines)."""
    with Path(path).open("w", encoding="utf-8", newline="") as handle:
        for line in comments:
            handle.write(f"# {line}\n")
        handle.write(f"# v0_m_s = {record.v0_m_s!r}\n")
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(list(COLUMNS))
        data = np.column_stack([getattr(record, field) for field in COLUMNS.values()])
        for row in data:
            writer.writerow([f"{value:.10g}" for value in row])


def _parse_columns(path: str | Path, body: list[str]) -> dict[str, np.ndarray]:
    reader = csv.reader(body)
    header = [name.strip() for name in next(reader)]
    missing = [name for name in COLUMNS if name not in header]
    if missing:
        raise DataError(
            f"{path}: missing column(s) {', '.join(missing)}; found {', '.join(header)}; "
            f"required: {', '.join(COLUMNS)}"
        )
    index = {name: header.index(name) for name in COLUMNS}
    values: dict[str, list[float]] = {name: [] for name in COLUMNS}
    for line_no, row in enumerate(reader, start=2):
        for name, col in index.items():
            values[name].append(_cell(path, row, col, name, line_no))
    return {name: np.asarray(v, dtype=np.float64) for name, v in values.items()}


def _cell(path: str | Path, row: list[str], col: int, name: str, line_no: int) -> float:
    try:
        value = float(row[col])
    except (IndexError, ValueError):
        cell = row[col] if col < len(row) else "<missing>"
        raise DataError(
            f"{path}: data row {line_no - 1}, column {name}: {cell!r} is not a number"
        ) from None
    if not math.isfinite(value):
        raise DataError(f"{path}: data row {line_no - 1}, column {name} is {value!r} (NaN/inf)")
    return value


def _v0_from_comments(path: str | Path, comments: list[str]) -> float:
    for line in comments:
        match = _V0_COMMENT.match(line)
        if match:
            return float(match.group(1))
    raise DataError(f"{path}: no trim airspeed; give --v0 or a '# v0_m_s = ...' comment line")
