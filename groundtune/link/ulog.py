"""PX4 ULog files (``.ulg``) read with pyulog, sample by sample.

Every sample of a logged topic (multi-instance 0) becomes a
:class:`~groundtune.link.logmessage.LogMessage` named after the topic (``vehicle_angular_velocity``,
``sensor_combined``, ``input_rc``, ``actuator_outputs``, ``airflow_aoa``, ...), with
``time_usec`` = its ``timestamp`` (µs since boot) and array fields gathered back into lists
(``xyz[0..2]`` -> ``xyz``), so that a profile reads ``field = "xyz", index = 1``. The initial
parameters become PARAM_VALUE. The matching profile is ``px4_ulog``.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from groundtune.errors import DataError
from groundtune.link.logmessage import LogMessage, param_message
from groundtune.link.tlog import TlogStats

__all__ = ["UlogReader"]

_ARRAY = re.compile(r"^(?P<name>[^\[]+)\[(?P<index>\d+)\]$")


def _columns(data: dict[str, Any]) -> tuple[list[str], dict[str, list[str]]]:
    """Scalar field names, and array name -> its element columns in index order."""
    scalars: list[str] = []
    arrays: dict[str, list[tuple[int, str]]] = {}
    for key in data:
        match = _ARRAY.match(key)
        if match is None:
            scalars.append(key)
        else:
            arrays.setdefault(match["name"], []).append((int(match["index"]), key))
    return scalars, {k: [c for _, c in sorted(v)] for k, v in arrays.items()}


class UlogReader:
    """Iterate over the parameters, then the samples of a ULog file, topic after topic
    (:class:`Telemetry` sorts samples by vehicle time); ``stats`` counts them.

    Raises
    ------
    DataError
        The file cannot be opened or is not a ULog file.
    """

    def __init__(self, path: str | Path, system_id: int = 1) -> None:
        self.path, self.system_id = Path(path), system_id
        self.stats = TlogStats()

    def _open(self) -> Any:
        from pyulog import ULog

        try:
            return ULog(str(self.path))
        except Exception as err:  # pyulog raises its own, struct and OS errors
            raise DataError(f"cannot read ULog file {str(self.path)!r}: "
                            f"{type(err).__name__}: {err}") from err

    def __iter__(self) -> Iterator[LogMessage]:
        log = self._open()
        for name, value in log.initial_parameters.items():
            yield self._count(param_message(str(name), float(value), self.system_id))
        for dataset in log.data_list:
            if dataset.multi_id != 0:
                continue
            yield from self._samples(dataset.name, dataset.data)

    def _samples(self, topic: str, data: dict[str, Any]) -> Iterator[LogMessage]:
        scalars, arrays = _columns(data)
        columns = {k: data[k].tolist() for k in scalars}
        elements = {k: [data[c].tolist() for c in cols] for k, cols in arrays.items()}
        for i, stamp in enumerate(columns.get("timestamp", [])):
            fields: dict[str, Any] = {k: v[i] for k, v in columns.items()}
            fields.update({k: [col[i] for col in cols] for k, cols in elements.items()})
            fields["time_usec"] = int(stamp)
            yield self._count(LogMessage(topic, fields, self.system_id))

    def _count(self, msg: LogMessage) -> LogMessage:
        self.stats.messages += 1
        kind = msg.get_type()
        self.stats.by_type[kind] = self.stats.by_type.get(kind, 0) + 1
        return msg
