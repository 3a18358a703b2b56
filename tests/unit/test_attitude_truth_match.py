"""evaluation.attitude_truth: the MIL-STD match recovers an exact second-order response, and the
stick-to-demand maps follow the autopilots' documented laws."""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundtune.core.attitude_es import second_order_response
from groundtune.errors import ScenarioError
from groundtune.evaluation.attitude_truth import demand_of_stick, match_second_order


@pytest.mark.parametrize("zeta,wn,tau,k", [(0.7, 7.8, 0.05, 0.9), (1.3, 4.0, 0.1, 1.0),
                                           (0.35, 10.0, 0.02, 0.8)])
def test_match_recovers_an_exact_second_order(zeta: float, wn: float, tau: float,
                                              k: float) -> None:
    freq = np.arange(3, 46) / 15.0
    h = second_order_response(2j * np.pi * freq, zeta, wn, tau, k)
    fit = match_second_order(freq, h)
    assert (fit.zeta, fit.omega_n_rad_s, fit.tau_s, fit.gain) == pytest.approx(
        (zeta, wn, tau, k), rel=1e-4)
    assert fit.cost_per_point < 1e-8


def test_mismatch_cost_reports_a_higher_order_loop() -> None:
    freq = np.arange(3, 46) / 15.0
    s = 2j * np.pi * freq
    h = second_order_response(s, 0.7, 7.8, 0.05) / (1 + s / 15.0)  # an extra lag
    assert match_second_order(freq, h).cost_per_point > 1e-3


def test_demand_of_stick_laws() -> None:
    ardu = {"RC2_MIN": 1100, "RC2_TRIM": 1500, "RC2_MAX": 1900, "RC2_DZ": 0,
            "PTCH_LIM_MAX_DEG": 25.0, "PTCH_LIM_MIN_DEG": -25.0}
    eta = np.radians([-12.5, 0.0, 12.5])  # pull half, centre, push half
    assert np.degrees(demand_of_stick("arduplane", eta, ardu)) == pytest.approx(
        [12.5, 0.0, -12.5], abs=0.07)
    px4 = {"FW_MAN_P_MAX": 30.0}
    assert np.degrees(demand_of_stick("px4", eta, px4)) == pytest.approx([15.0, 0.0, -15.0],
                                                                          abs=0.03)
    with pytest.raises(ScenarioError, match="arduplane or px4"):
        demand_of_stick("sas", eta, {})
    assert math.isfinite(float(demand_of_stick("px4", np.array([1.0]), px4)[0]))
