"""ArduPilot DataFlash logs (``.bin``) read with pymavlink's DFReader, record by record.

Every record becomes a :class:`~groundtune.link.logmessage.LogMessage` of its DataFlash name
(``IMU``, ``AOA``, ``RCIN``, ``RCOU``, ``ARSP``, ...) with its fields and ``time_usec`` = its
``TimeUS``; ``PARM`` records become PARAM_VALUE, so RC2_*/SERVO2_* logged at boot calibrate the
stick and the elevator. The format records (FMT, FMTU, UNIT, MULT) only describe the others and
are not passed on. The matching profile is ``ardupilot_dataflash`` (message names and units of
ArduPilot's log: IMU.GyrY rad/s, IMU.AccZ m/s², AOA.AOA degrees, RCIN/RCOU µs).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

from groundtune.errors import DataError
from groundtune.link.logmessage import LogMessage, param_message
from groundtune.link.tlog import TlogStats

__all__ = ["DataflashReader"]

_FORMAT_RECORDS = {"FMT", "FMTU", "UNIT", "MULT", "FMTX"}


class DataflashReader:
    """Iterate over the records of a DataFlash log; ``stats`` counts them as they pass.

    Raises
    ------
    DataError
        The file cannot be opened or holds no DataFlash record.
    """

    def __init__(self, path: str | Path, system_id: int = 1) -> None:
        self.path, self.system_id = Path(path), system_id
        self.stats = TlogStats()

    def __iter__(self) -> Iterator[LogMessage]:
        from pymavlink import DFReader

        try:
            log = DFReader.DFReader_binary(str(self.path), zero_time_base=False)
        except (OSError, ValueError, IndexError) as err:
            raise DataError(f"cannot read DataFlash log {str(self.path)!r}: {err}") from err
        try:
            while (rec := log.recv_msg()) is not None:
                out = self._convert(rec)
                if out is not None:
                    self.stats.messages += 1
                    kind = out.get_type()
                    self.stats.by_type[kind] = self.stats.by_type.get(kind, 0) + 1
                    yield out
        finally:
            log.filehandle.close()

    def _convert(self, rec: object) -> LogMessage | None:
        kind = rec.get_type()  # type: ignore[attr-defined]
        if kind in _FORMAT_RECORDS or kind == "BAD_DATA":
            return None
        fields = rec.to_dict()  # type: ignore[attr-defined]
        fields.pop("mavpackettype", None)
        if kind == "PARM":
            value = float(fields.get("Value", math.nan))
            return param_message(str(fields.get("Name", "")), value, self.system_id)
        if "TimeUS" in fields:
            fields["time_usec"] = int(fields["TimeUS"])
        return LogMessage(kind, fields, self.system_id)
