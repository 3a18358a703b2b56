"""Writers of the flight logs people keep, in each format's documented layout, for tests:
ArduPilot DataFlash (``.bin``) and PX4 ULog (``.ulg``), and converters that turn a SITL tlog
into either, so that a replay of the log can be checked against a replay of the tlog.

DataFlash (ArduPilot's "DataFlash log" layout): every record is ``0xA3 0x95 <type id>`` and its
packed fields (little-endian); the first record defines FMT itself; each message type is
defined by an FMT record (type id, length, name, format letters, column names), UNIT and MULT
records name the unit and multiplier ids, and an FMTU record gives each type's units and
multipliers. Format letters: ``B``/``b`` (u)int8, ``H``/``h`` (u)int16, ``I``/``i`` (u)int32,
``Q``/``q`` (u)int64, ``f`` float, ``d`` double, ``n``/``N``/``Z`` char[4]/[16]/[64].

ULog (PX4's ULog file format, version 1): a 16-byte header (``ULog``, magic ``01 12 35``,
version, uint64 start time), then the definitions section (flag bits B, formats F
``name:type field;...``, information I, parameters P), then the data section (add-logged-message
A, data D). Every message is ``uint16 size, uint8 type`` and its payload.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["DataflashWriter", "UlogWriter", "tlog_to_dataflash", "tlog_to_ulog"]

_G = 9.80665
_DF_STRUCT = {"B": "B", "b": "b", "H": "H", "h": "h", "I": "I", "i": "i", "Q": "Q", "q": "q",
              "f": "f", "d": "d", "n": "4s", "N": "16s", "Z": "64s"}


@dataclass(frozen=True)
class _DfType:
    type_id: int
    name: str
    fmt: str
    columns: tuple[str, ...]

    @property
    def packer(self) -> struct.Struct:
        return struct.Struct("<" + "".join(_DF_STRUCT[c] for c in self.fmt))


class DataflashWriter:
    """Write a DataFlash log: :meth:`define` each message type, then :meth:`write` records."""

    HEAD = b"\xa3\x95"
    UNITS = {"s": "s", "d": "deg", "E": "rad/s", "o": "m/s/s", "n": "m/s", "Y": "PWM",
             "#": "instance", "-": ""}
    MULTS = {"F": 1e-6, "0": 1.0, "-": 0.0}

    def __init__(self, path: str | Path) -> None:
        self._fh = Path(path).open("wb")
        self._types: dict[str, _DfType] = {}
        fmt = _DfType(128, "FMT", "BBnNZ", ("Type", "Length", "Name", "Format", "Columns"))
        self._types["FMT"] = fmt
        self._emit_fmt(fmt)
        self._next_id = 129
        self.define("UNIT", "QbZ", ("TimeUS", "Id", "Label"), "s#-", "F--")
        self.define("MULT", "Qbd", ("TimeUS", "Id", "Mult"), "s#-", "F--")
        self.define("FMTU", "QBNN", ("TimeUS", "FmtType", "UnitIds", "MultIds"), "s---", "F---")
        for uid, label in self.UNITS.items():
            self.write("UNIT", TimeUS=0, Id=ord(uid), Label=label)
        for mid, mult in self.MULTS.items():
            self.write("MULT", TimeUS=0, Id=ord(mid), Mult=mult)

    def _emit_fmt(self, t: _DfType) -> None:
        length = 3 + t.packer.size
        rec = self._types["FMT"].packer.pack(t.type_id, length, t.name.encode(), t.fmt.encode(),
                                             ",".join(t.columns).encode())
        self._fh.write(self.HEAD + bytes([128]) + rec)

    def define(self, name: str, fmt: str, columns: Sequence[str], units: str,
               mults: str) -> None:
        """Add a message type: FMT record, then its FMTU record (units and multipliers)."""
        if len(fmt) != len(columns) or len(units) != len(fmt) or len(mults) != len(fmt):
            raise ValueError(f"{name}: format, columns, units and multipliers differ in length")
        t = _DfType(self._next_id, name, fmt, tuple(columns))
        self._next_id += 1
        self._types[name] = t
        self._emit_fmt(t)
        if "FMTU" in self._types:
            self.write("FMTU", TimeUS=0, FmtType=t.type_id, UnitIds=units, MultIds=mults)

    def write(self, name: str, **values: Any) -> None:
        """One record; strings are encoded, every column must be given."""
        t = self._types[name]
        row = [values[c].encode() if isinstance(values[c], str) else values[c]
               for c in t.columns]
        self._fh.write(self.HEAD + bytes([t.type_id]) + t.packer.pack(*row))

    def close(self) -> None:
        self._fh.close()


_ULOG_TYPES = {"uint8_t": "B", "int8_t": "b", "uint16_t": "H", "int16_t": "h", "uint32_t": "I",
               "int32_t": "i", "uint64_t": "Q", "int64_t": "q", "float": "f", "double": "d",
               "bool": "?", "char": "c"}


class UlogWriter:
    """Write a ULog file: :meth:`topic` formats and :meth:`parameter` values first (the
    definitions section), then :meth:`data` samples (the data section)."""

    MAGIC = b"ULog\x01\x12\x35"

    def __init__(self, path: str | Path, start_us: int = 0) -> None:
        self._fh = Path(path).open("wb")
        self._fh.write(self.MAGIC + bytes([1]) + struct.pack("<Q", start_us))
        self._msg(b"B", bytes(16) + struct.pack("<3Q", 0, 0, 0))  # flag bits: none set
        self._topics: dict[str, tuple[int, list[tuple[str, str, int]]]] = {}
        self._started = False
        self.info("sys_name", "groundtune test log")

    def _msg(self, kind: bytes, payload: bytes) -> None:
        self._fh.write(struct.pack("<HB", len(payload), kind[0]) + payload)

    def info(self, key: str, text: str) -> None:
        raw = text.encode()
        name = f"char[{len(raw)}] {key}".encode()
        self._msg(b"I", bytes([len(name)]) + name + raw)

    def parameter(self, name: str, value: float, kind: str = "float") -> None:
        key = f"{kind} {name}".encode()
        packed = struct.pack("<f", value) if kind == "float" else struct.pack("<i", int(value))
        self._msg(b"P", bytes([len(key)]) + key + packed)

    def topic(self, name: str, fields: Sequence[tuple[str, str]]) -> None:
        """Define a topic: ``fields`` are (type, name), e.g. ("float[3]", "xyz"); the first
        must be ("uint64_t", "timestamp")."""
        if self._started:
            raise ValueError("define every topic before the first sample")
        parsed = []
        for kind, field in fields:
            base, _, count = kind.partition("[")
            parsed.append((field, _ULOG_TYPES[base], int(count.rstrip("]")) if count else 1))
        text = f"{name}:" + "".join(f"{k} {f};" for k, f in fields)
        self._msg(b"F", text.encode())
        self._topics[name] = (len(self._topics), parsed)

    def data(self, name: str, **values: Any) -> None:
        """One sample of ``name``; array fields take a sequence."""
        if not self._started:
            for topic, (msg_id, _) in self._topics.items():
                self._msg(b"A", struct.pack("<BH", 0, msg_id) + topic.encode())
            self._started = True
        msg_id, fields = self._topics[name]
        payload = struct.pack("<H", msg_id)
        for field, code, count in fields:
            value = values[field]
            items = list(value) if count > 1 else [value]
            payload += struct.pack(f"<{count}{code}", *items)
        self._msg(b"D", payload)

    def close(self) -> None:
        self._fh.close()


# -- converters from a SITL tlog --------------------------------------------------------------
@dataclass
class _Sample:
    t_us: int
    q_rad_s: float
    az_mg: float


def _read_tlog(tlog: Path) -> tuple[dict[str, float], list[tuple[str, int, Any]]]:
    """Calibration parameters (last value seen) and the profile messages with their time [µs]."""
    from groundtune.link.tlog import TlogReader

    params: dict[str, float] = {}
    out: list[tuple[str, int, Any]] = []
    latest = 0
    for entry in TlogReader(tlog):
        m, kind = entry.msg, entry.msg.get_type()
        if kind == "PARAM_VALUE" and m.get_srcSystem() == 1:
            params[m.param_id] = float(m.param_value)
        elif kind in ("ATTITUDE", "SCALED_IMU", "RC_CHANNELS"):
            latest = int(m.time_boot_ms) * 1000
            out.append((kind, latest, m))
        elif kind in ("AOA_SSA", "SERVO_OUTPUT_RAW"):
            out.append((kind, int(m.time_usec), m))
        elif kind == "VFR_HUD":
            out.append((kind, latest, m))
    return params, out


def _imu_samples(messages: Iterable[tuple[str, int, Any]]) -> list[_Sample]:
    """IMU samples where ATTITUDE (q) and SCALED_IMU (a_z) share a vehicle time."""
    q = {t: float(m.pitchspeed) for k, t, m in messages if k == "ATTITUDE"}
    return [_Sample(t, q[t], float(m.zacc)) for k, t, m in messages
            if k == "SCALED_IMU" and t in q]


def tlog_to_dataflash(tlog: str | Path, out: str | Path,
                      extra_params: Mapping[str, float] | None = None) -> Path:
    """The SITL flight of ``tlog`` as an ArduPilot DataFlash log (profile
    ``ardupilot_dataflash``): IMU (q, a_z), AOA, RCIN, RCOU, ARSP and PARM records."""
    params, messages = _read_tlog(Path(tlog))
    params.update(extra_params or {})
    w = DataflashWriter(out)
    w.define("PARM", "QNf", ("TimeUS", "Name", "Value"), "s--", "F--")
    w.define("IMU", "QBffffff", ("TimeUS", "I", "GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ"),
             "s#EEEooo", "F-000000")
    w.define("AOA", "Qff", ("TimeUS", "AOA", "SSA"), "sdd", "F00")
    w.define("RCIN", "QHHHH", ("TimeUS", "C1", "C2", "C3", "C4"), "sYYYY", "F----")
    w.define("RCOU", "QHHHH", ("TimeUS", "C1", "C2", "C3", "C4"), "sYYYY", "F----")
    w.define("ARSP", "QBf", ("TimeUS", "I", "Airspeed"), "s#n", "F-0")
    for name, value in params.items():
        w.write("PARM", TimeUS=0, Name=name, Value=value)
    imu = {s.t_us: s for s in _imu_samples(messages)}
    for kind, t, m in messages:
        if kind == "SCALED_IMU" and t in imu:
            s = imu[t]
            w.write("IMU", TimeUS=t, I=0, GyrX=0.0, GyrY=s.q_rad_s, GyrZ=0.0, AccX=0.0,
                    AccY=0.0, AccZ=s.az_mg * 1e-3 * _G)
        elif kind == "AOA_SSA":
            w.write("AOA", TimeUS=t, AOA=float(m.AOA), SSA=float(m.SSA))
        elif kind == "RC_CHANNELS":
            w.write("RCIN", TimeUS=t, C1=m.chan1_raw, C2=m.chan2_raw, C3=m.chan3_raw,
                    C4=m.chan4_raw)
        elif kind == "SERVO_OUTPUT_RAW":
            w.write("RCOU", TimeUS=t, C1=m.servo1_raw, C2=m.servo2_raw, C3=m.servo3_raw,
                    C4=m.servo4_raw)
        elif kind == "VFR_HUD" and t > 0:
            w.write("ARSP", TimeUS=t, I=0, Airspeed=float(m.airspeed))
    w.close()
    return Path(out)


def tlog_to_ulog(tlog: str | Path, out: str | Path) -> Path:
    """The SITL flight of ``tlog`` as a PX4 ULog file (profile ``px4_ulog``), with an
    angle-of-attack topic as an aircraft with an α vane would log it."""
    params, messages = _read_tlog(Path(tlog))
    w = UlogWriter(out)
    for name in ("RC2_MIN", "RC2_TRIM", "RC2_MAX"):
        w.parameter(name, params.get(name, 1500.0 if name == "RC2_TRIM" else
                                     (1000.0 if name == "RC2_MIN" else 2000.0)))
    w.parameter("PWM_MAIN_MIN2", params.get("SERVO2_MIN", 1000.0), "int32_t")
    w.parameter("PWM_MAIN_MAX2", params.get("SERVO2_MAX", 2000.0), "int32_t")
    stamp = ("uint64_t", "timestamp")
    w.topic("vehicle_angular_velocity", [stamp, ("uint64_t", "timestamp_sample"),
                                         ("float[3]", "xyz")])
    w.topic("sensor_combined", [stamp, ("float[3]", "gyro_rad"),
                                ("float[3]", "accelerometer_m_s2")])
    w.topic("airflow_aoa", [stamp, ("float", "aoa_rad"), ("bool", "valid")])
    w.topic("input_rc", [stamp, ("uint16_t[18]", "values"), ("uint8_t", "channel_count")])
    w.topic("actuator_outputs", [stamp, ("uint32_t", "noutputs"), ("float[16]", "output")])
    w.topic("airspeed_validated", [stamp, ("float", "true_airspeed_m_s")])
    imu = {s.t_us: s for s in _imu_samples(messages)}
    deg = 3.141592653589793 / 180.0
    for kind, t, m in messages:
        if kind == "SCALED_IMU" and t in imu:
            s = imu[t]
            w.data("vehicle_angular_velocity", timestamp=t, timestamp_sample=t,
                   xyz=(0.0, s.q_rad_s, 0.0))
            w.data("sensor_combined", timestamp=t, gyro_rad=(0.0, s.q_rad_s, 0.0),
                   accelerometer_m_s2=(0.0, 0.0, s.az_mg * 1e-3 * _G))
        elif kind == "AOA_SSA":
            w.data("airflow_aoa", timestamp=t, aoa_rad=float(m.AOA) * deg, valid=True)
        elif kind == "RC_CHANNELS":
            values = [getattr(m, f"chan{i}_raw") for i in range(1, 19)]
            w.data("input_rc", timestamp=t, values=values, channel_count=18)
        elif kind == "SERVO_OUTPUT_RAW":
            outputs = [float(getattr(m, f"servo{i}_raw")) for i in range(1, 9)] + [0.0] * 8
            w.data("actuator_outputs", timestamp=t, noutputs=8, output=outputs)
        elif kind == "VFR_HUD" and t > 0:
            w.data("airspeed_validated", timestamp=t, true_airspeed_m_s=float(m.airspeed))
    w.close()
    return Path(out)
