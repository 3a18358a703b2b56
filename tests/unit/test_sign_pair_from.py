"""``[excitation] sign_pair_from``: maneuvers before it play the signal once, the rest as sign
pairs; the session machine commands each maneuver's own plan, tells the identification which
one was flown and counts each window's own length."""

from __future__ import annotations

import dataclasses

import pytest
from _gt_synthetic_plant import FakeVehicle, NoisyPlant, session_config

from groundtune.errors import ScenarioError
from groundtune.protocol import session as ses
from groundtune.session.scenario import builtin_scenario, scenario_from_dict

PAIR = ses.ExcitationPlan("multisine", 0.0175, 10.0, 0.2, 2.0, 1.5, 1.5, 3.0, 2)


def test_maneuvers_before_sign_pair_from_play_one_signal() -> None:
    first, second, tenth = (PAIR.for_maneuver(i) for i in (0, 1, 9))
    assert first.sign_pair_gap_s == 0.0 and not first.sign_pair and first.window_s == 13.0
    assert second.sign_pair_gap_s == 3.0 and second.window_s == 26.0
    assert tenth == second and second.sign_pair_from == first.sign_pair_from == 1
    every = dataclasses.replace(PAIR, sign_pair_from=1)
    assert every.for_maneuver(0).window_s == 26.0
    late = dataclasses.replace(PAIR, sign_pair_from=3)
    assert [late.for_maneuver(i).window_s for i in range(4)] == [13.0, 13.0, 26.0, 26.0]


@pytest.mark.parametrize("bad", [0, -1, 1.5, True])
def test_sign_pair_from_must_be_a_maneuver_number(bad: object) -> None:
    with pytest.raises(ScenarioError, match="sign_pair_from"):
        dataclasses.replace(PAIR, sign_pair_from=bad)


def test_session_commands_each_maneuvers_own_plan_and_counts_its_window() -> None:
    vehicle = FakeVehicle(NoisyPlant((0.001, 0.001), b_error=0.85, seed=1),
                          {"SAS_KALPHA": 0.0, "SAS_KQ": 0.0})
    out = vehicle.run(ses.Session(session_config(excitation=PAIR)))
    starts = [c for c in vehicle.commands if isinstance(c, ses.StartExcitation)]
    idents = [c for c in vehicle.commands if isinstance(c, ses.Identify)]
    assert len(starts) >= 3 and len(idents) == len(starts)
    assert starts[0].excitation.sign_pair_gap_s == 0.0
    assert all(s.excitation.sign_pair_gap_s == 3.0 for s in starts[1:])
    assert [i.excitation for i in idents] == [s.excitation for s in starts]
    assert out.flight_s == pytest.approx(13.0 + 26.0 * (len(starts) - 1))


def test_every_maneuver_alike_commands_as_before() -> None:
    """sign_pair_from = 1: the session's own plan in every StartExcitation and no plan in the
    Identify commands (a journal written before the key replays identically)."""
    every = dataclasses.replace(PAIR, sign_pair_from=1)
    vehicle = FakeVehicle(NoisyPlant((0.001, 0.001), b_error=0.85, seed=1),
                          {"SAS_KALPHA": 0.0, "SAS_KQ": 0.0})
    vehicle.run(ses.Session(session_config(excitation=every)))
    starts = [c for c in vehicle.commands if isinstance(c, ses.StartExcitation)]
    idents = [c for c in vehicle.commands if isinstance(c, ses.Identify)]
    assert starts and all(s.excitation == every for s in starts)
    assert idents and all(i.excitation is None for i in idents)


def _raw(**excitation: object) -> dict[str, object]:
    raw = {k: dict(v) if isinstance(v, dict) else v
           for k, v in builtin_scenario("paper_fr_pair").raw.items()}
    raw["excitation"] = {**raw["excitation"], **excitation}  # type: ignore[dict-item]
    return raw


def test_scenario_key_reaches_the_plan_and_the_identification() -> None:
    sc = builtin_scenario("paper_fr_pair")
    plan = sc.session_config().excitation
    assert plan.sign_pair_from == sc.excitation["sign_pair_from"] == 2
    assert sc.identify_options(None, plan.for_maneuver(0)).sign_pair_s is None
    assert sc.identify_options(None, plan.for_maneuver(1)).sign_pair_s == (1.5, 10.0, 3.0)
    assert sc.identify_options().sign_pair_s == (1.5, 10.0, 3.0)  # no plan: as [excitation]
    assert scenario_from_dict(_raw(sign_pair_from=1)).excitation_plan().sign_pair_from == 1


@pytest.mark.parametrize("bad", [{"sign_pair_from": 0}, {"sign_pair_from": 2.0},
                                 {"sign_pair_from": 2, "source": "gcs"}])
def test_scenario_refuses_what_cannot_be_flown(bad: dict[str, object]) -> None:
    with pytest.raises(ScenarioError, match="sign_pair_from"):
        scenario_from_dict(_raw(**bad))


def test_in_process_session_identifies_the_single_first_maneuver() -> None:
    from groundtune.evaluation.simdrive import run_session

    raw = _raw()
    raw["strategy"] = {**raw["strategy"], "max_maneuvers": 2}  # type: ignore[dict-item]
    rec = run_session(scenario_from_dict(raw), 1, truth_every=True)
    assert rec.rejections == () and len(rec.estimates) == 2
    assert rec.flight_s == pytest.approx(13.0 + 26.0)
    first = rec.estimates[0]
    err = [abs(m / t - 1.0) for m, t in zip(first.metrics, first.truth_metrics, strict=True)]
    assert max(err) < 0.03, err
