"""The live session warns when the identified LOES does not describe the maneuver (issue #14: at
2 deg the airframe is no longer linear; the mismatch cost says so and the session must tell)."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from groundtune.core.excitation import ExcitationSpec, generate
from groundtune.core.identify import Identification, IdentifyOptions, identify
from groundtune.core.loes_sim import simulate_loes
from groundtune.core.mismatch import MISMATCH_WARN_COST, mismatch_warning
from groundtune.session.app import LiveDriver
from tests.shortperiod_cases import TAU_TRUE_S, closed_loop_theta

BAND = (0.2, 2.0)


@pytest.fixture(scope="module")
def identification() -> Identification:
    spec = ExcitationSpec("multisine", math.radians(1.0), 10.0, *BAND)
    rec = simulate_loes(closed_loop_theta(-0.05, 0.06), TAU_TRUE_S, generate(spec, 0.001),
                        dt_s=0.02, lead_s=1.0, tail_s=1.0, gains=(-0.05, 0.06))
    return identify(rec, IdentifyOptions(band_hz=BAND, method="frequency_response",
                                         phugoid=False))  # a 2-state LOES: no phugoid


class _Journal:
    def __init__(self) -> None:
        self.notes: list[tuple[str, dict[str, Any]]] = []

    def note(self, what: str, **data: Any) -> None:
        self.notes.append((what, data))


def _report(idn: Identification) -> tuple[list[str], list[tuple[str, dict[str, Any]]]]:
    said: list[str] = []
    drv: Any = LiveDriver.__new__(LiveDriver)
    drv.say, drv.journal = said.append, _Journal()
    drv._report_identification(2, idn)
    return said, drv.journal.notes


def test_a_high_mismatch_cost_is_said_and_journaled(identification: Identification) -> None:
    said, notes = _report(replace(identification, match_cost=2.85))  # paper gains, 2 deg pair
    warnings = [s for s in said if "warning" in s]
    assert len(warnings) == 1 and "mismatch cost 2.85" in warnings[0], said
    assert ("mismatch_warning", {"maneuver": 2, "match_cost": 2.85}) in notes


@pytest.mark.parametrize("cost", [None, 1e-4, MISMATCH_WARN_COST])
def test_a_good_match_or_equation_error_is_not_warned(identification: Identification,
                                                      cost: float | None) -> None:
    said, notes = _report(replace(identification, match_cost=cost))
    assert not [s for s in said if "warning" in s], said
    assert [w for w, _ in notes] == ["identification"]


def test_the_noise_free_loes_record_is_within_the_limit(identification: Identification) -> None:
    assert identification.match_cost is not None and identification.match_cost < 1e-3
    assert mismatch_warning(identification) is None
    assert mismatch_warning(identification, limit=0.0) is not None


def test_an_attitude_equivalent_system_is_reported_without_a_mismatch_warning() -> None:
    """The autopilot personalities' theta/theta_cmd identification goes through the same report
    (it crashed the ArduPlane e2e session when the warning assumed a q/a_z match)."""
    from scipy.signal import lsim

    from groundtune.core.attitude_es import AttitudeRecord, identify_attitude_es
    from groundtune.core.excitation import sample

    sig = generate(ExcitationSpec("multisine", math.radians(3.0), 12.0, 0.1, 2.5), 0.002)
    t = np.arange(0.0, 15.0, 0.002)
    u = np.array([float(sample(sig, x - 1.5)) for x in t])
    _, theta, _ = lsim(([0.97 * 16.0], [1.0, 5.6, 16.0]), np.interp(t - 0.08, t, u, left=0.0), t)
    idx = np.arange(0, t.size, 10)
    idn = identify_attitude_es(AttitudeRecord(t[idx], u[idx], theta[idx]))
    said, notes = _report(idn)  # type: ignore[arg-type]
    assert not [s for s in said if "warning" in s], said
    assert [w for w, _ in notes] == ["identification"]
    assert notes[0][1]["method"] == "attitude_es"
