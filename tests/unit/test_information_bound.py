"""The Cramer-Rao bound: a_z in g (divided by g once), the method's measurement model.

Issue 14: the bound divided a_z by g twice (its a_z spectrum 9.8x too small). The a_z output is
checked against the kinematics it must satisfy (``a_z = (V0/g)(s alpha - q)``) and against an
independent model, the linearized closed loop of the SITL (``sitl_bridge.truth``), whose a_z/eta
response the truth's LOES matches with a small mismatch cost.
"""

from __future__ import annotations

import numpy as np
import pytest

from groundtune.core.loes import G0_M_S2
from groundtune.evaluation.information_bound import (
    information_bound,
    loes_outputs,
    measurement_model,
)
from groundtune.session.scenario import builtin_scenario
from sitl_bridge.truth import closed_loop_response, truth

V0 = 24.384
GAINS = (-0.12, 0.06)


def _truth():
    sc = builtin_scenario("paper_baseline")
    return sc, truth(*GAINS, config=sc.sim_config(), options=sc.identify_options())


def test_az_output_obeys_the_kinematics_in_g() -> None:
    _, tr = _truth()
    theta = np.asarray(tr.theta)
    freq = np.linspace(0.2, 2.0, 25)
    out = loes_outputs(theta, freq, np.ones(freq.size, dtype=complex), tr.tau_s, V0)
    s = 2j * np.pi * freq
    expected = (V0 / G0_M_S2) * (s * out[:, 0] - out[:, 1])
    np.testing.assert_allclose(out[:, 2], expected, rtol=1e-10, atol=0.0)


def test_az_response_matches_the_linearized_loop_of_the_sitl() -> None:
    """|a_z/eta| of the bound's model at the truth's LOES vs the SITL's linearized loop: within
    15 % over the band (a factor g = 9.8 would be off by 880 %)."""
    sc, tr = _truth()
    freq = np.geomspace(0.3, 2.0, 12)
    model = loes_outputs(np.asarray(tr.theta), freq, np.ones(freq.size, dtype=complex),
                         tr.tau_s, V0)
    loop = closed_loop_response(sc.sim_config(), 2.0 * np.pi * freq, ("q", "az"),
                                k_alpha=GAINS[0], k_q=GAINS[1])
    ratio_az = np.abs(model[:, 2]) / np.abs(loop["az"])
    ratio_q = np.abs(model[:, 1]) / np.abs(loop["q"])
    assert np.all(np.abs(ratio_q - 1.0) < 0.15), ratio_q
    assert np.all(np.abs(ratio_az - 1.0) < 0.15), ratio_az


def test_measurement_model_follows_the_method_and_channels() -> None:
    assert measurement_model(builtin_scenario("paper_baseline")) == (
        "equation_error", ("alpha", "q", "az"))
    assert measurement_model(builtin_scenario("paper_no_alpha")) == (
        "frequency_response", ("q", "az"))


@pytest.mark.slow
def test_bound_for_the_frequency_response_method() -> None:
    """q and a_z with the delay free; alpha added can only tighten it; the bound scales with the
    sensor noise."""
    base = builtin_scenario("paper_no_alpha")
    b = information_bound(base, GAINS)
    assert b.method == "frequency_response" and b.delay_free and b.outputs == ("q", "az")
    assert all(s > 0 for s in b.sigma_one)
    raw = {k: dict(v) if isinstance(v, dict) else v for k, v in base.raw.items()}
    raw["identification"]["channels"] = "q,az,alpha"
    from groundtune.session.scenario import scenario_from_dict

    with_alpha = information_bound(scenario_from_dict(raw, "with alpha"), GAINS)
    assert with_alpha.outputs == ("alpha", "q", "az")
    assert all(a <= s * (1 + 1e-9) for a, s in zip(with_alpha.sigma_one, b.sigma_one,
                                                    strict=True))
    raw["identification"]["channels"] = "q,az"
    raw["sitl"]["noise_scale"] = 2.0
    noisy = information_bound(scenario_from_dict(raw, "noise x2"), GAINS)
    # linear in the noise up to the unscented transform's curvature
    np.testing.assert_allclose(noisy.sigma_one, 2.0 * np.asarray(b.sigma_one), rtol=0.01)


def test_sensor_noise_fed_back_by_the_sas_reaches_every_output() -> None:
    """At zero gains the output noise is white and independent (identity map); with the SAS
    on, the alpha and q sensor noise enters where the stick does: column j of the map is
    e_j + T * sign_j * k_j (T the LOES per unit stick)."""
    from groundtune.evaluation.information_bound import _noise_map

    sc, tr = _truth()
    theta, freq = np.asarray(tr.theta), np.linspace(0.2, 2.0, 10)
    open_map = _noise_map(sc, (0.0, 0.0), theta, freq, tr.tau_s, V0)
    np.testing.assert_allclose(open_map, np.broadcast_to(np.eye(3), open_map.shape))
    closed = _noise_map(sc, GAINS, theta, freq, tr.tau_s, V0)
    per_unit = loes_outputs(theta, freq, np.ones(freq.size, dtype=complex), tr.tau_s, V0)
    np.testing.assert_allclose(closed[:, :, 1], np.eye(3)[1] - GAINS[1] * per_unit, rtol=1e-12)
    np.testing.assert_allclose(closed[:, :, 0], np.eye(3)[0] - GAINS[0] * per_unit, rtol=1e-12)
    np.testing.assert_allclose(closed[:, :, 2], np.broadcast_to(np.eye(3)[2], (10, 3)))
