"""``groundtune replay`` on the logs people keep: an ArduPilot DataFlash ``.bin`` and a PX4
``.ulg``, written by the project's own helper (groundtune.testing.flightlogs, each format's
documented layout) from the SITL flight of examples/paper_session.

Truth: the replay of the same flight's tlog. The logs carry the same samples under their own
message names, units and time stamps (DataFlash: IMU.GyrY rad/s, IMU.AccZ m/s², AOA degrees,
RCIN/RCOU µs, PARM calibration; ULog: vehicle_angular_velocity, sensor_combined, airflow_aoa,
input_rc, actuator_outputs, logged parameters), so the maneuvers found and the models identified
must be the tlog's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from groundtune.cli import main
from groundtune.commands.replay import ReplayResult, replay_tlog
from groundtune.testing.flightlogs import tlog_to_dataflash, tlog_to_ulog

pytestmark = pytest.mark.integration

TLOG = Path(__file__).parents[2] / "examples" / "paper_session" / "flight.tlog"


@pytest.fixture(scope="module")
def reference() -> ReplayResult:
    return replay_tlog(TLOG, profile="sitl", detect="stick")


def _same_models(got: ReplayResult, ref: ReplayResult) -> None:
    assert len(ref.maneuvers) >= 8  # the session's maneuvers
    assert len(got.maneuvers) == len(ref.maneuvers)
    for g, r in zip(got.maneuvers, ref.maneuvers, strict=True):
        assert g.window.t0_s == pytest.approx(r.window.t0_s, abs=0.05)
        assert g.window.t1_s == pytest.approx(r.window.t1_s, abs=0.05)
        assert (g.identification is None) == (r.identification is None), (g.error, r.error)
        if r.identification is None:
            continue
        gi, ri = g.identification, r.identification
        assert gi is not None
        se = np.sqrt(np.diag(ri.loes.cov))
        assert np.all(np.abs(gi.loes.theta - ri.loes.theta) <= 0.01 * se), (gi.loes.theta,
                                                                             ri.loes.theta)
        gse = np.sqrt(np.diag(ri.metrics.cov))
        assert np.all(np.abs(gi.metrics.values - ri.metrics.values) <= 0.01 * gse)
        assert gi.delay.tau_s == pytest.approx(ri.delay.tau_s, abs=0.01 * ri.delay.se_s + 1e-9)


def test_dataflash_bin_replays_to_the_tlog_models(tmp_path: Path,
                                                  reference: ReplayResult) -> None:
    path = tlog_to_dataflash(TLOG, tmp_path / "flight.bin")
    got = replay_tlog(path)  # profile from the suffix: ardupilot_dataflash
    assert got.profile == "ardupilot_dataflash"
    assert {"IMU", "AOA", "RCIN", "RCOU", "ARSP", "PARAM_VALUE"} <= set(got.stats.by_type)
    _same_models(got, reference)


def test_dataflash_calibration_comes_from_the_logged_parameters(tmp_path: Path) -> None:
    # a logged SERVO2_MAX of 1800 (instead of the SITL's 2000) must change the elevator scale:
    # the PARM records are read, not the profile defaults
    path = tlog_to_dataflash(TLOG, tmp_path / "flight.bin", extra_params={"SERVO2_MAX": 1800.0})
    a = replay_tlog(tlog_to_dataflash(TLOG, tmp_path / "plain.bin")).maneuvers[0]
    b = replay_tlog(path).maneuvers[0]
    assert a.extraction.record is not None and b.extraction.record is not None
    up = a.extraction.record.delta_rad < 0  # trailing edge up: PWM above trim
    ratio = b.extraction.record.delta_rad[up] / a.extraction.record.delta_rad[up]
    assert np.allclose(ratio, 500.0 / 300.0, rtol=1e-4)


def test_ulog_replays_to_the_tlog_models(tmp_path: Path, reference: ReplayResult) -> None:
    from pyulog import ULog

    path = tlog_to_ulog(TLOG, tmp_path / "flight.ulg")
    log = ULog(str(path))  # the format's own reader accepts the file
    assert {d.name for d in log.data_list} >= {"vehicle_angular_velocity", "airflow_aoa",
                                               "input_rc", "actuator_outputs"}
    assert log.initial_parameters["RC2_TRIM"] == pytest.approx(1500.0)
    got = replay_tlog(path)
    assert got.profile == "px4_ulog"
    _same_models(got, reference)


@pytest.mark.parametrize("suffix", [".bin", ".ulg"])
def test_a_damaged_or_empty_log_is_one_clear_error(tmp_path: Path, suffix: str,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / f"junk{suffix}"
    path.write_bytes(bytes(range(256)) * 4)
    assert main(["replay", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"junk{suffix}" in err, err
    assert main(["replay", str(tmp_path / f"none{suffix}")]) == 2
    assert "does not exist" in capsys.readouterr().err
