"""In-process tuning sessions (groundtune.evaluation.simdrive) and the dask path of the Monte
Carlo."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from groundtune.errors import ScenarioError
from groundtune.evaluation.estimator_limit import estimator_limit
from groundtune.evaluation.montecarlo import run_campaign
from groundtune.evaluation.sim_setup import sim_config
from groundtune.evaluation.simdrive import run_session
from groundtune.evaluation.targets import truth_at, truth_delay, truth_hold
from groundtune.evaluation.variants import Variant, apply_strategy, variant
from groundtune.session.scenario import builtin_scenario

SHORT = "strategy.max_maneuvers=4"
# the bare Ultra Stick 120 short period at 80 ft/s (the paper: zeta 0.80, omega_n 7.3 rad/s)
OPEN_LOOP = (0.80, 7.3)


def _comparable(rec: object) -> dict[str, object]:
    d = rec.to_dict()  # type: ignore[attr-defined]
    d.pop("wall_s")
    return d


@pytest.fixture(scope="module")
def scenario():  # type: ignore[no-untyped-def]
    return builtin_scenario("paper_baseline")


@pytest.fixture(scope="module")
def short_run(scenario):  # type: ignore[no-untyped-def]
    return run_session(scenario, 11, strategy=SHORT)


@pytest.mark.slow
def test_short_session_reaches_a_terminal_state_with_a_consistent_record(  # type: ignore[no-untyped-def]
        scenario, short_run) -> None:
    r = short_run
    assert r.state in ("done", "aborted", "failed")
    assert r.maneuvers >= r.maneuvers_used == len(r.estimates)
    assert 1 <= r.maneuvers_used <= 4
    assert r.flight_s == pytest.approx(13.0 * r.maneuvers)
    assert r.vehicle_s >= r.flight_s
    assert [e.index for e in r.estimates] == list(range(len(r.estimates)))
    first = r.estimates[0]
    assert first.role == "baseline" and first.gains == (0.0, 0.0)
    # maneuver 1 flies the bare airframe: the truth (sitl_bridge.truth, estimator-free) near the
    # paper's values; the estimate within its reported 3 sigma of the identifier's own noise-free
    # limit (scatter, what sigma describes) and, against the truth, within the equation-error
    # bias measured at the open loop (issue 14: zeta +0.4 %, omega_n +4.6 % noise-free; this
    # seed +7.8 %), which sigma does not describe
    for tru, ref in zip(first.truth_metrics, OPEN_LOOP, strict=True):
        assert tru == pytest.approx(ref, rel=0.08)
    sc = apply_strategy(scenario, SHORT)
    limit = estimator_limit(0.0, 0.0, config=sim_config(sc), excitation=sc.excitation_spec(),
                            options=sc.identify_options(), lead_s=sc.excitation["lead_s"],
                            tail_s=sc.excitation["tail_s"])
    for est, lim, sd in zip(first.metrics, limit.metrics, first.metrics_sigma, strict=True):
        assert abs(est - lim) <= 3.0 * sd, (est, lim, sd)
    for est, tru in zip(first.metrics, first.truth_metrics, strict=True):
        assert abs(est / tru - 1.0) <= 0.10, (est, tru)
    assert r.tau_s == pytest.approx(0.049, abs=0.005)
    assert -0.5 <= r.final_gains[0] <= 0.5 and -0.1 <= r.final_gains[1] <= 0.2
    if not r.converged:  # the pre-session gains are back on the vehicle
        assert r.vehicle_gains == (0.0, 0.0)
    # the record's truth is the truth at its final gains, with maneuver 1's noise-free delay
    # held as the strategy holds it (what RunRecord.success judges: test_montecarlo_summary)
    setup = variant(scenario, SHORT)
    assert r.truth_tau_s == truth_delay(setup) == truth_hold(setup)
    assert r.truth_metrics == truth_at(setup, r.final_gains, truth_hold(setup))[0]
    # the estimator-free truth does not depend on the estimator's held delay
    assert r.truth_metrics == truth_at(setup, r.final_gains, None)[0]
    ka, kq = r.truth_target_gains
    assert ka < 0.0 < kq


@pytest.mark.slow
def test_same_seed_same_record_other_seed_other_noise(scenario, short_run) -> None:  # type: ignore[no-untyped-def]
    again = run_session(scenario, 11, strategy=SHORT)
    assert _comparable(again) == _comparable(short_run)
    other = run_session(scenario, 12, strategy="strategy.max_maneuvers=1")
    assert other.estimates[0].metrics != short_run.estimates[0].metrics


def test_strategy_variants_override_the_scenario(scenario) -> None:  # type: ignore[no-untyped-def]
    s = apply_strategy(scenario, "statistical+broyden")
    assert s.stop_rule == "statistical" and s.strategy["sensitivity_update"] == "broyden"
    assert scenario.stop_rule == "threshold"
    assert apply_strategy(scenario, "strategy.floor_sigma=3").strategy["floor_sigma"] == 3.0
    with pytest.raises(ScenarioError, match="unknown strategy variant 'fast'"):
        apply_strategy(scenario, "fast")
    with pytest.raises(ScenarioError, match="max_maneuvers"):
        apply_strategy(scenario, "strategy.max_maneuvers=0")
    with pytest.raises(ScenarioError, match="valid fields"):
        run_session(scenario, 1, strategy="identify.covariant=sensor")
    deep = apply_strategy(scenario, "gains.SAS_KQ.perturbation_max=0.02")
    assert deep.tuner_config().perturbation_max == (0.05, 0.02)


@pytest.mark.slow
@pytest.mark.integration
def test_dask_local_cluster_gives_the_local_results(scenario) -> None:  # type: ignore[no-untyped-def]
    distributed = pytest.importorskip("distributed")
    seeds = [21, 22]
    strategy = "strategy.max_maneuvers=2"
    local = run_campaign(scenario, seeds, strategy=strategy, truth_every=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  host="127.0.0.1", protocol="tcp",
                                  dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        remote = run_campaign(scenario, seeds, strategy=strategy, truth_every=False,
                              dask_address=cluster.scheduler_address)
    assert [r.seed for r in remote] == seeds
    assert [_comparable(r) for r in remote] == [_comparable(r) for r in local]
    assert not math.isnan(remote[0].estimates[0].metrics[0])
    assert replace(remote[0], wall_s=0.0) != replace(remote[1], wall_s=0.0)


@pytest.mark.slow
def test_counterfactual_replay_reproduces_the_flown_update(scenario) -> None:  # type: ignore[no-untyped-def]
    import numpy as np

    from groundtune.evaluation.montecarlo import gn_quads, replayed_gains

    rec = run_session(scenario, 5, strategy="strategy.max_maneuvers=6")
    quads = gn_quads(rec)
    assert quads, [e.role for e in rec.estimates]
    setup = Variant(scenario)
    tau = truth_delay(setup)
    gains = replayed_gains(scenario.tuner_config(),
                           lambda k: np.asarray(truth_at(setup, k, tau)[0]),
                           quads[0], 1e-3)
    assert tuple(gains["measured"]) == pytest.approx(tuple(gains["actual"]), abs=1e-9)
    assert tuple(gains["newton"]) != pytest.approx(tuple(gains["actual"]), abs=1e-6)


@pytest.mark.integration
@pytest.mark.parametrize("seed", [1, 2])
def test_model_based_spends_maneuver_3_on_approach_not_a_probe(seed: int) -> None:
    """On the SITL the maneuver-2 model's pole placement leaves the gains flown spanning both
    dimensions, so maneuver 3 is that placement (toward the target), not an orthogonal probe
    away from it; the session then stops on the joint model's band. (Whether the truth is then
    inside the threshold: test_model_based_final_gains_meet_the_truth.)"""
    rec = run_session(builtin_scenario("paper_model_based"), seed)
    roles = [e.role for e in rec.estimates]
    assert roles[:3] == ["baseline", "update", "update"], roles
    third = rec.estimates[2].truth_metrics
    second = rec.estimates[1].truth_metrics
    target = (0.7, 5.0)
    assert max(abs(t / g - 1.0) for t, g in zip(third, target, strict=True)) < max(
        abs(t / g - 1.0) for t, g in zip(second, target, strict=True))
    assert rec.converged and rec.stop_reason == "statistical" and rec.maneuvers <= 6


@pytest.mark.integration
@pytest.mark.xfail(strict=True, reason="issue 14: scored against the estimator-free truth, the "
                   "model-based strategy on equation error converges 4-5 % off the targets "
                   "(bench/truth_campaign.py: 0 % success on seeds 1-100); the identifier's bias "
                   "exceeds the 2 % threshold")
def test_model_based_final_gains_meet_the_truth() -> None:
    rec = run_session(builtin_scenario("paper_model_based"), 1)
    target = (0.7, 5.0)
    assert rec.converged
    assert all(abs(t / g - 1.0) <= 0.02 for t, g in zip(rec.truth_metrics, target, strict=True))
