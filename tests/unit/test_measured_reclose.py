"""The structural prediction from the measured response re-closed at other gains
(groundtune.core.measured_reclose) and its wiring (``[strategy] structural_prediction``).

The known loop is a LOES-plus-higher-order one: a 2-state open-loop airframe, its elevator
behind a transport delay and a first-order actuator, the SAS ``delta = D(s) (eta - k_alpha
alpha - k_q q)`` fed back through them (as the SITL's), on the harmonics of a 13-s record in
the band. Its metrics at any gains are, as the identifier reads them, the ES match of its
response there; nothing here is a LOES except the match.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from _gt_synthetic_plant import FakeVehicle, NoisyPlant, session_config

from groundtune.core.delayed_placement import place_gains_delayed
from groundtune.core.measured_reclose import (
    MeasuredResponse,
    measured_changes,
    measured_fit,
    measured_response_from,
    place_gains_measured,
    reclosed_measured,
)
from groundtune.core.placement import FeedbackTerm, LinearModel, feedback_row
from groundtune.core.strategies.configs import ModelBasedConfig
from groundtune.core.structural_mode import structural_decision
from groundtune.core.tuner import (
    ManeuverPlan,
    ManeuverRecord,
    MetricEstimate,
    Observation,
    TunerState,
)
from groundtune.errors import DataError, ScenarioError
from groundtune.protocol import session as ses
from groundtune.session.journal import (
    JournalWriter,
    decode,
    encode,
    read_journal,
    replay_journal,
)
from groundtune.session.scenario import builtin_scenario, scenario_from_dict

TERMS = (FeedbackTerm(0, -1.0), FeedbackTerm(1, -1.0))
A_OL = np.array([[-8.0, 1.1], [-16.0, -3.6]])
B = np.array([0.2, -67.0])
FREQ_HZ = np.arange(3, 27) / 13.0  # the harmonics of a 13-s record in [0.2, 2] Hz
DELAY_S, LAG_S = 0.03, 0.025
K0 = (-0.09, 0.05)
NAMES = ("zeta", "omega_n_rad_s")
V0 = 24.384
G0 = 9.80665


def _loop(gains: tuple[float, float] | np.ndarray, freq_hz: np.ndarray = FREQ_HZ
          ) -> np.ndarray:
    """(M, 2) [alpha, q] / eta of the loop, written as the scalar feedback X = P D (eta + F X)."""
    f = feedback_row(TERMS, gains, 2)
    out = []
    for w in 2.0 * math.pi * freq_hz:
        s = 1j * w
        p = np.linalg.solve(s * np.eye(2) - A_OL, B)
        d = np.exp(-DELAY_S * s) / (LAG_S * s + 1.0)
        out.append(p * d / (1.0 - d * (f @ p)))
    return np.array(out)


def _start(gains: tuple[float, float]) -> np.ndarray:
    a = A_OL + np.outer(B, feedback_row(TERMS, gains, 2))
    return np.array([a[0, 0], a[0, 1], B[0], a[1, 0], a[1, 1], B[1], DELAY_S + LAG_S])


def _truth(gains: tuple[float, float] | np.ndarray) -> np.ndarray:
    """The loop's metrics at ``gains`` as the identifier reads them (its response's ES match)."""
    g = tuple(float(x) for x in gains)
    return measured_fit(MeasuredResponse(FREQ_HZ, _loop(g)), TERMS, g, g, _start(K0))[0]


@pytest.mark.parametrize("gains", [(-0.13, 0.06), (-0.05, 0.03), (0.0, 0.0)])
def test_the_re_closed_response_is_the_loop_at_the_new_gains(gains: tuple[float, float]
                                                             ) -> None:
    resp = MeasuredResponse(FREQ_HZ, _loop(K0))
    np.testing.assert_allclose(reclosed_measured(resp, TERMS, K0, gains), _loop(gains),
                               rtol=1e-12)
    # the change is not small: re-closing at k0 itself is not what is being checked
    assert np.max(np.abs(_loop(gains) / _loop(K0) - 1.0)) > 0.05


def test_the_response_of_q_and_a_z_gives_alpha_by_the_kinematics() -> None:
    x = _loop(K0, np.concatenate(([0.1], FREQ_HZ)))  # one harmonic below the band
    s = 2j * math.pi * np.concatenate(([0.1], FREQ_HZ))
    az = (V0 / G0) * (s * x[:, 0] - x[:, 1])
    got = measured_response_from(np.concatenate(([0.1], FREQ_HZ)),
                                 np.column_stack((x[:, 1], az)), ("q", "az"), (0.2, 2.0), V0)
    assert got is not None and got.channels == ("q", "az")
    np.testing.assert_array_equal(got.freq_hz, FREQ_HZ)
    np.testing.assert_allclose(got.states, x[1:], rtol=1e-12)
    vane = measured_response_from(FREQ_HZ, np.column_stack((x[1:, 1], 2.0 * x[1:, 0])),
                                  ("q", "alpha"), (0.2, 2.0), V0)
    assert vane is not None
    np.testing.assert_allclose(vane.states[:, 0], 2.0 * x[1:, 0], rtol=1e-15)  # the vane's
    assert measured_response_from(FREQ_HZ, x[1:, 1:], ("q",), (0.2, 2.0), V0) is None
    with pytest.raises(DataError, match="measured response"):
        MeasuredResponse(FREQ_HZ[:3], x[1:4])


def test_noise_free_changes_are_the_loops_own() -> None:
    others = [(0.0, 0.0), (-0.05, 0.03), (-0.13, 0.06)]
    got = measured_changes(MeasuredResponse(FREQ_HZ, _loop(K0)), TERMS, K0, others,
                           _start(K0))
    want = np.array([_truth(K0) - _truth(k) for k in others])
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-9)


def test_the_measured_placement_lands_the_loop_on_target_where_the_poles_miss() -> None:
    target = (0.7, 5.0)
    resp = MeasuredResponse(FREQ_HZ, _loop(K0))
    at_k0, p0 = measured_fit(resp, TERMS, K0, K0, _start(K0))
    model = LinearModel(np.array([[p0[0], p0[1]], [p0[3], p0[4]]]), np.array([p0[2], p0[5]]))
    poles = place_gains_delayed(model, TERMS, K0, *target, float(p0[6]),
                                anchor=(float(at_k0[0]), float(at_k0[1])))
    measured = place_gains_measured(resp, TERMS, K0, *target, p0,
                                    (float(at_k0[0]), float(at_k0[1])), poles)
    miss_measured = _truth(measured) / np.asarray(target) - 1.0
    miss_poles = _truth(poles) / np.asarray(target) - 1.0
    assert np.all(np.abs(miss_measured) < 1e-5), miss_measured
    # the identified LOES's slow poles under-predict the loop's change (zeta -0.76 % here)
    assert abs(miss_poles[0]) > 3e-3, miss_poles


def _obs(gains: tuple[float, float], with_response: bool) -> Observation:
    g = _truth(gains)
    a = A_OL + np.outer(B, feedback_row(TERMS, gains, 2))
    theta = np.array([a[0, 0], a[0, 1], B[0], a[1, 0], a[1, 1], B[1]])
    return Observation(MetricEstimate(NAMES, g, np.diag((0.004 * g) ** 2)), tau_s=DELAY_S + LAG_S,
                       model=LinearModel(a, B), theta=theta,
                       response=MeasuredResponse(FREQ_HZ, _loop(gains)) if with_response
                       else None)


def _structural_state(with_response: bool) -> TunerState:
    flown = [(0.0, 0.0), (-0.1, 0.05), (-0.2, 0.056)]
    return TunerState((0.0, 0.0), tuple(
        ManeuverRecord(ManeuverPlan(i, "baseline" if i == 0 else "update", k, k),
                       _obs(k, with_response)) for i, k in enumerate(flown)))


def _tuner_config(prediction: str):  # type: ignore[no-untyped-def]
    from _gt_synthetic_plant import config
    return config(strategy="model_based", structural_width=0.2, placement_delay="all",
                  structural_prediction=prediction)


def test_the_strategy_places_on_the_measured_response_and_says_so() -> None:
    state = _structural_state(True)
    plan = structural_decision(_tuner_config("measured"), state, 0.2, 1.5, 2.0, True,
                               prediction="measured")
    assert isinstance(plan, ManeuverPlan) and plan.proposal is not None
    assert plan.proposal.method == "measured_placement"
    assert "measured response re-closed" in plan.note
    poles = structural_decision(_tuner_config("poles"), state, 0.2, 1.5, 2.0, True)
    assert isinstance(poles, ManeuverPlan) and poles.proposal is not None
    assert poles.proposal.method == "pole_placement_delayed" and "measured" not in poles.note
    assert not np.allclose(plan.gains, poles.gains, rtol=1e-4)


def test_without_a_measured_response_it_falls_back_to_the_poles_and_says_so() -> None:
    bare = _structural_state(False)
    plan = structural_decision(_tuner_config("measured"), bare, 0.2, 1.5, 2.0, True,
                               prediction="measured")
    poles = structural_decision(_tuner_config("poles"), bare, 0.2, 1.5, 2.0, True)
    assert isinstance(plan, ManeuverPlan) and isinstance(poles, ManeuverPlan)
    assert plan.proposal is not None and plan.proposal.method == "pole_placement_delayed"
    assert "delayed loop's poles" in plan.note and "not available" in plan.note
    assert plan.gains == poles.gains


def test_the_default_ignores_the_measured_response_bit_for_bit() -> None:
    with_resp = structural_decision(_tuner_config("poles"), _structural_state(True), 0.2, 1.5,
                                    2.0, True)
    without = structural_decision(_tuner_config("poles"), _structural_state(False), 0.2, 1.5,
                                  2.0, True)
    assert encode(with_resp) == encode(without)
    assert ModelBasedConfig().structural_prediction == "poles"
    assert builtin_scenario("paper_model_based").tuner_config().strategy.structural_prediction \
        == "poles"  # type: ignore[attr-defined]


@pytest.mark.parametrize("value", ["measured", "poles"])
def test_the_key_goes_through_the_scenario_loader(value: str) -> None:
    raw = {k: dict(v) for k, v in builtin_scenario("paper_fr_pair").raw.items()}
    raw["strategy"]["structural_prediction"] = value
    cfg = scenario_from_dict(raw).tuner_config().strategy
    assert isinstance(cfg, ModelBasedConfig) and cfg.structural_prediction == value


@pytest.mark.parametrize("value", ["es", "Measured", 1])
def test_other_values_are_refused(value: object) -> None:
    raw = {k: dict(v) for k, v in builtin_scenario("paper_fr_pair").raw.items()}
    raw["strategy"]["structural_prediction"] = value
    with pytest.raises(ScenarioError, match="structural_prediction"):
        scenario_from_dict(raw).tuner_config()
    with pytest.raises(ScenarioError, match="structural_prediction"):
        ModelBasedConfig(structural_prediction=value)  # type: ignore[arg-type]


class _MeasuringPlant(NoisyPlant):
    """The loop flown: its response with 1 % noise per point, identified by its ES match (the
    LOES, the delay, the metrics with 0.4 % noise)."""

    def fly(self, gains):  # type: ignore[no-untyped-def]
        self.flown.append(tuple(gains))
        x = _loop(tuple(gains)) * (1.0 + 0.01 * self.rng.standard_normal((FREQ_HZ.size, 2)))
        resp = MeasuredResponse(FREQ_HZ, x)
        g, p = measured_fit(resp, TERMS, gains, gains, _start(tuple(gains)))
        cov = np.diag((0.004 * g) ** 2)
        noisy = g + self.rng.multivariate_normal(np.zeros(2), cov)
        model = LinearModel(np.array([[p[0], p[1]], [p[3], p[4]]]), np.array([p[2], p[5]]))
        return Observation(MetricEstimate(NAMES, noisy, cov), tau_s=float(p[6]), tau_se_s=0.001,
                           model=model, input_rms_rad=0.02, theta=p[:6].copy(), response=resp)


def test_a_journaled_measured_session_replays_to_the_same_commands(tmp_path: Path) -> None:
    cfg = session_config(tuner={"strategy": "model_based", "structural_width": 0.2,
                                "placement_delay": "all", "structural_prediction": "measured"})
    vehicle = FakeVehicle(_MeasuringPlant(seed=3),
                          {"SAS_KALPHA": 0.0, "SAS_KQ": 0.0})
    session = ses.Session(cfg)
    path = tmp_path / "j.jsonl"
    with JournalWriter(path, {"scenario": {"scenario": {"name": "synthetic"}},
                              "options": {"keep": False}}) as journal:
        vehicle.journal = journal
        vehicle.run(session)
    tuner = session.tuner_state
    assert tuner is not None
    methods = [r.plan.proposal.method for r in tuner.history if r.plan.proposal is not None]
    assert "measured_placement" in methods, methods  # the structural mode placed on it
    journal_read = read_journal(path)
    report = replay_journal(journal_read, cfg)
    assert report.identical and report.matched == len(journal_read.entries)
    obs = vehicle.plant.fly((-0.1, 0.05))
    back = decode(json.loads(json.dumps(encode(obs))))
    assert back.response is not None and obs.response is not None
    np.testing.assert_array_equal(back.response.states, obs.response.states)  # bit-exact
