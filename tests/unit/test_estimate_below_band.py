"""An estimate whose short period lies below the identification band is rejected (issue 15).

Measured in light turbulence (scenarios/turbulence_light.toml, seeds 4, 5, 7): one maneuver in
eight or so identified as an overdamped pair, zeta 1.35-1.63, omega_n 0.96-1.32 rad/s (a slow
real pole at -0.34 to -0.59 rad/s), below the 0.2-Hz (1.26 rad/s) edge of the band the
frequency response is matched on; the plausibility check took it and the margin gate, on that
model, saw an unstable airframe and refused the next (small) update, ending the session. The
model below is seed 5's maneuver 7 (closed loop at k = (-0.209, 0.067)).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from groundtune.core.placement import LinearModel
from groundtune.core.safety import SafetyLimits, check_estimate
from groundtune.core.tuner_types import MetricEstimate, Observation
from groundtune.session.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
NAMES = ("zeta", "omega_n_rad_s")
BAND = (2.0 * math.pi * 0.2, 2.0 * math.pi * 2.0)
OUTLIER = LinearModel(np.array([[-0.138, 0.07], [-9.564, -3.308]]), np.array([-4.714, -89.419]))
NORMAL = LinearModel(np.array([[-3.4, 1.0], [-20.0, -3.6]]), np.array([-4.7, -89.0]))


def _limits(band: tuple[float, float] | None) -> SafetyLimits:
    return SafetyLimits(("SAS_KALPHA", "SAS_KQ"), (-0.5, -0.1), (0.5, 0.2), (0.1, 0.05),
                        identified_band_rad_s=band)


def _obs(model: LinearModel) -> Observation:
    a = np.asarray(model.a_matrix)
    wn = math.sqrt(float(np.linalg.det(a)))
    zeta = -float(np.trace(a)) / (2.0 * wn)
    v = np.array([zeta, wn])
    return Observation(MetricEstimate(NAMES, v, np.diag((0.05 * v) ** 2)), tau_s=0.049,
                       input_rms_rad=0.01, model=model)


def test_the_measured_outlier_is_rejected_naming_the_band() -> None:
    v = check_estimate(_limits(BAND), _obs(OUTLIER))
    assert not v.ok
    assert any("omega_n 1.06 rad/s" in r and "pole of 0.366 rad/s below the identification "
               "band" in r for r in v.reasons), v.reasons
    assert check_estimate(_limits(None), _obs(OUTLIER)).ok  # the former check took it


def test_a_real_pole_below_the_band_is_rejected_though_omega_n_is_inside() -> None:
    """Seed 4's maneuver 7: zeta 1.35, omega_n 1.32 rad/s (just inside), poles -0.59, -2.99."""
    seed4 = LinearModel(np.array([[-0.396, 0.049], [-10.18, -3.177]]),
                        np.array([-4.317, -81.184]))
    v = check_estimate(_limits(BAND), _obs(seed4))
    assert not v.ok and "pole of 0.5" in v.reasons[0], v.reasons


def test_a_short_period_inside_the_band_passes() -> None:
    assert check_estimate(_limits(BAND), _obs(NORMAL)).ok


def test_the_scenarios_band_reaches_the_limits() -> None:
    limits = load_scenario(SCENARIOS / "turbulence_light.toml").safety_limits()
    assert limits.identified_band_rad_s is not None
    assert np.allclose(limits.identified_band_rad_s, BAND)
