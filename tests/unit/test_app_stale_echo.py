"""LiveDriver._write_one: the echo of a write interrupted earlier (Ctrl-C mid-write) is not taken
as the confirmation of the next write of the same parameter (found by the ArduPlane Ctrl-C e2e:
the revert's PARAM_SET was "confirmed" by the late echo of the update's)."""

from __future__ import annotations

import math
from typing import Any

from groundtune.session.app import LiveDriver


class _Params:
    def __init__(self, echoes: list[float]) -> None:
        self.echoes, self.writes = echoes, []  # type: ignore[var-annotated]

    def write(self, name: str, value: float) -> float:
        self.writes.append((name, value))
        return self.echoes.pop(0) if self.echoes else value


def _driver(params: _Params) -> Any:
    drv = LiveDriver.__new__(LiveDriver)
    drv.params, drv.say = params, lambda _s: None  # type: ignore[assignment]
    drv.conn = None  # patiently() reads the link only after a timeout; these fakes never time out
    return drv


def test_a_stale_echo_is_written_again() -> None:
    params = _Params([0.5565685629844666])  # the interrupted update's echo comes first
    assert _driver(params)._write_one("PTCH2SRV_TCONST", 0.55, math.inf) == 0.55
    assert params.writes == [("PTCH2SRV_TCONST", 0.55)] * 2


def test_a_matching_echo_is_taken_at_once() -> None:
    params = _Params([0.5500000119])
    assert math.isclose(_driver(params)._write_one("X", 0.55, math.inf), 0.55, rel_tol=1e-6)
    assert len(params.writes) == 1


def test_a_vehicle_that_keeps_another_value_is_reported_as_is() -> None:
    """After 3 rewrites the echo is returned: the session then refuses it (not confirmed)."""
    params = _Params([0.6] * 10)
    assert _driver(params)._write_one("X", 0.55, math.inf) == 0.6
    assert len(params.writes) == 4
