"""The session state machine driven without I/O: a fake vehicle executes its commands."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _gt_synthetic_plant import (
    GAINS,
    NAMES,
    FakeVehicle,
    NoisyPlant,
    session_config,
    true_metrics,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from groundtune.core.tuner import MetricEstimate, Observation
from groundtune.protocol import session as ses

PRE = {"SAS_KALPHA": 0.0, "SAS_KQ": 0.0}


def _vehicle(seed: int = 1, noise: tuple[float, float] = (0.001, 0.001),
             pre: dict[str, float] | None = None) -> FakeVehicle:
    return FakeVehicle(NoisyPlant(noise, b_error=0.85, seed=seed), dict(pre or PRE))


def _of(cmds: list[ses.Command], kind: type) -> list[ses.Command]:
    return [c for c in cmds if isinstance(c, kind)]


def test_a_full_session_converges_and_keeps_the_tuned_gains() -> None:
    v = _vehicle()
    out = v.run(ses.Session(session_config()))
    assert out.state == "done" and out.converged and not out.restored
    gains = [v.params[n] for n in GAINS]
    assert np.all(np.abs(true_metrics(gains) / [0.7, 5.0] - 1.0) < 0.02)  # truth, not estimate
    assert dict(out.vehicle_gains) == pytest.approx(v.params)
    assert out.maneuvers_used == out.excitations == len(_of(v.commands, ses.StartExcitation))
    assert out.flight_s == pytest.approx(13.0 * out.excitations)
    # maneuver 1 estimates tau; every later identification holds it
    ids = _of(v.commands, ses.Identify)
    assert ids[0].tau_s is None and all(i.tau_s == pytest.approx(0.049) for i in ids[1:])


def test_every_state_is_visited_in_the_documented_order() -> None:
    s = ses.Session(session_config(settle_s=2.0))
    assert s.state is ses.State.IDLE
    cmds = s.handle(ses.Start(0.0, tuple(PRE.items())))
    # start gains equal the vehicle's: no write, straight to settling
    assert s.state is ses.State.SETTLING and isinstance(cmds[-1], ses.Wait)
    assert s.handle(ses.Tick(1.0)) == [] and s.state is ses.State.SETTLING
    (exc,) = s.handle(ses.Tick(2.0))
    assert isinstance(exc, ses.StartExcitation) and s.state is ses.State.EXCITING
    assert exc.source == "onboard" and exc.maneuver == 0 and exc.role == "baseline"
    (ident,) = s.handle(ses.ManeuverWindowReady(15.0, 0, 2.0, 15.0))
    assert isinstance(ident, ses.Identify) and s.state is ses.State.IDENTIFYING
    cmds = s.handle(ses.EstimateReady(16.0, 0, NoisyPlant((1e-3, 1e-3)).fly((0.0, 0.0))))
    assert isinstance(cmds[0], ses.Decided) and isinstance(cmds[1], ses.WriteGains)
    assert s.state is ses.State.WRITING and s.plan is not None and s.plan.role == "update"


def test_link_cut_mid_maneuver_restores_the_pre_session_gains() -> None:
    v = _vehicle()
    v.on_excite = lambda c: ses.LinkLost(v.t_s) if c.maneuver == 2 else None
    out = v.run(ses.Session(session_config()))
    assert out.state == "aborted" and out.restored and "link lost" in out.reason
    assert v.params == PRE and dict(out.vehicle_gains) == PRE
    assert isinstance(v.commands[-2], ses.RevertGains)


def test_a_gain_write_that_never_confirms_times_out_and_reverts() -> None:
    v = _vehicle()
    v.on_write = lambda c: not (isinstance(c, ses.WriteGains) and c.maneuver == 1)
    out = v.run(ses.Session(session_config(write_timeout_s=5.0)))
    assert out.state == "aborted" and out.restored and "timeout" in out.reason
    assert v.params == PRE  # the half-applied write (it did land) was undone


def test_a_failed_write_reported_by_the_param_client_reverts() -> None:
    s = ses.Session(session_config(start_gains=(0.1, 0.05)))
    (w,) = s.handle(ses.Start(0.0, tuple(PRE.items())))[1:]
    assert isinstance(w, ses.WriteGains)
    cmds = s.handle(ses.ParamFailed(1.0, "SAS_KQ", "no echo after 3 tries"))
    assert isinstance(cmds[0], ses.RevertGains) and dict(cmds[0].values) == PRE
    s.handle(ses.ParamConfirmed(2.0, "SAS_KALPHA", 0.0))
    (fin,) = s.handle(ses.ParamConfirmed(2.1, "SAS_KQ", 0.0))
    assert isinstance(fin, ses.Finish) and fin.outcome.restored
    assert "SAS_KQ" in fin.outcome.reason


def test_a_revert_that_never_confirms_ends_failed_and_says_so() -> None:
    v = _vehicle()
    v.on_excite = lambda c: ses.OperatorAbort(v.t_s) if c.maneuver == 1 else None
    v.on_write = lambda c: not isinstance(c, ses.RevertGains)
    out = v.run(ses.Session(session_config()))
    assert out.state == "failed" and not out.restored and "NOT restored" in out.reason


def test_an_unsafe_update_is_refused_and_nothing_unsafe_is_written() -> None:
    # WHEN safety demands more damping than the target, the placement update is refused
    v = _vehicle()
    out = v.run(ses.Session(session_config(safety={"min_zeta": 0.75})))
    refused = _of(v.commands, ses.Refused)
    assert len(refused) == 1 and "zeta" in refused[0].reasons[0]
    assert out.state == "aborted" and "unsafe" in out.reason
    assert refused[0].gains not in v.writes  # never sent
    assert v.params == PRE


def test_ctrl_c_during_a_perturbation_restores_and_confirms() -> None:
    v = _vehicle()
    session = ses.Session(session_config())

    def abort_in_perturbation(cmd: ses.StartExcitation) -> ses.Event | None:
        return ses.OperatorAbort(v.t_s, "Ctrl-C") if cmd.role == "perturbation" else None

    v.on_excite = abort_in_perturbation
    out = v.run(session)
    assert out.state == "aborted" and out.restored and out.reason == "Ctrl-C"
    assert v.params == PRE
    assert any(isinstance(c, ses.WriteGains) for c in v.commands)  # gains had been changed


def test_keep_leaves_the_session_gains_on_abort() -> None:
    v = _vehicle()
    v.on_excite = lambda c: ses.OperatorAbort(v.t_s) if c.maneuver == 2 else None
    out = v.run(ses.Session(session_config(keep=True)))
    assert out.state == "aborted" and not out.restored
    assert not _of(v.commands, ses.RevertGains) and v.params != PRE


def test_a_rejected_estimate_is_flown_again_then_the_session_continues() -> None:
    v = _vehicle()
    bad = Observation(MetricEstimate(NAMES, np.array([math.nan, 5.0]), np.eye(2)))
    calls = {"n": 0}

    def once(cmd: ses.Identify) -> ses.Event | None:
        calls["n"] += 1
        return ses.EstimateReady(v.t_s, cmd.maneuver, bad) if calls["n"] == 2 else None

    v.on_identify = once
    out = v.run(ses.Session(session_config()))
    assert out.converged and len(_of(v.commands, ses.Rejected)) == 1
    assert out.excitations == out.maneuvers_used + 1


def test_too_many_rejections_abort() -> None:
    v = _vehicle()
    v.on_identify = lambda c: ses.EstimateFailed(v.t_s, c.maneuver, "singular") \
        if c.maneuver == 1 else None
    out = v.run(ses.Session(session_config(max_rejects=2)))
    assert out.state == "aborted" and "3 estimates rejected" in out.reason and out.restored


def test_no_window_before_the_deadline_is_a_timeout() -> None:
    v = _vehicle()
    v.on_excite = lambda c: ses.Tick(v.t_s + 100.0) if c.maneuver == 1 else None
    out = v.run(ses.Session(session_config()))
    assert out.state == "aborted" and "timeout in state exciting" in out.reason


def test_replay_mode_never_writes() -> None:
    v = _vehicle()
    out = v.run(ses.Session(session_config(mode="replay")))
    assert not _of(v.commands, ses.WriteGains) and not _of(v.commands, ses.RevertGains)
    assert _of(v.commands, ses.ExpectGains) and out.state == "done"
    assert v.writes == []


def test_stale_and_unexpected_events_are_ignored() -> None:
    s = ses.Session(session_config(start_gains=(0.1, 0.05)))
    s.handle(ses.Start(0.0, tuple(PRE.items())))
    assert s.handle(ses.ParamConfirmed(0.1, "OTHER", 1.0)) == []
    assert s.handle(ses.ManeuverWindowReady(0.2, 0, 0.0, 0.2)) == []
    assert s.state is ses.State.WRITING


def test_a_confirmation_of_another_value_is_stale_and_ignored() -> None:
    # WHEN Ctrl-C comes while a write is in flight, its late confirmation arrives during the
    # revert: it must neither count as the restore nor fail it
    s = ses.Session(session_config(start_gains=(0.1, 0.05)))
    s.handle(ses.Start(0.0, tuple(PRE.items())))
    s.handle(ses.ParamConfirmed(0.2, "SAS_KALPHA", 0.1))
    (rev,) = s.handle(ses.OperatorAbort(0.3, "Ctrl-C"))
    assert isinstance(rev, ses.RevertGains) and s.state is ses.State.REVERTING
    assert s.handle(ses.ParamConfirmed(0.4, "SAS_KQ", 0.05)) == []  # stale
    s.handle(ses.ParamConfirmed(0.5, "SAS_KALPHA", 0.0))
    assert s.state is ses.State.REVERTING
    (fin,) = s.handle(ses.ParamConfirmed(0.6, "SAS_KQ", 0.0))
    assert isinstance(fin, ses.Finish) and fin.outcome.restored
    assert dict(fin.outcome.vehicle_gains) == PRE


def test_missing_vehicle_parameter_ends_cleanly() -> None:
    s = ses.Session(session_config())
    (fin,) = s.handle(ses.Start(0.0, (("SAS_KALPHA", 0.0),)))
    assert isinstance(fin, ses.Finish) and "SAS_KQ" in fin.outcome.reason
    assert s.state is ses.State.ABORTED and s.handle(ses.Tick(1.0)) == []


def test_budget_exhausted_restores_unless_keep() -> None:
    v = _vehicle()
    out = v.run(ses.Session(session_config(tuner={"max_maneuvers": 3})))
    assert out.state == "done" and not out.converged and out.restored and v.params == PRE


def test_pilot_source_prompts_and_allows_a_long_maneuver() -> None:
    s = ses.Session(session_config(source="pilot", settle_s=0.0))
    (dec, exc) = s.handle(ses.Start(0.0, tuple(PRE.items())))
    assert isinstance(exc, ses.StartExcitation) and exc.source == "pilot"
    assert s.next_deadline() == pytest.approx(120.0)


def test_a_perturbation_that_cannot_be_identified_is_flown_again_at_half_size() -> None:
    v = _vehicle()
    failed: list[int] = []

    def fail_first_perturbation(cmd: ses.Identify) -> ses.Event | None:
        if cmd.maneuver == 2 and not failed:
            failed.append(cmd.maneuver)
            return ses.EstimateFailed(v.t_s, cmd.maneuver, "det A <= 0")
        return None

    v.on_identify = fail_first_perturbation
    s = ses.Session(session_config())
    out = v.run(s)
    assert out.converged and s.tuner_state is not None
    writes = [c for c in v.commands if isinstance(c, ses.WriteGains) and c.maneuver == 2]
    assert len(writes) == 2
    first, second = (dict(w.values) for w in writes)
    base = dict(zip(GAINS, s.tuner_state.history[1].plan.gains, strict=True))
    d1 = first["SAS_KALPHA"] - base["SAS_KALPHA"]
    d2 = second.get("SAS_KALPHA", first["SAS_KALPHA"]) - base["SAS_KALPHA"]
    assert d2 == pytest.approx(0.5 * d1)
    assert s.tuner_state.history[2].plan.delta == pytest.approx(d2)


_FAULTS = st.sampled_from(["none", "none", "none", "link", "abort", "drop_echo", "fail_id"])


@given(faults=st.lists(_FAULTS, min_size=1, max_size=12), keep=st.booleans(),
       seed=st.integers(0, 50))
@settings(max_examples=40, deadline=None)
def test_any_fault_sequence_ends_cleanly_with_gains_restored_or_kept(
        faults: list[str], keep: bool, seed: int) -> None:
    v = _vehicle(seed=seed, noise=(0.01, 0.01))
    plan = iter(faults)
    lim = session_config().safety

    def excite(cmd: ses.StartExcitation) -> ses.Event | None:
        f = next(plan, "none")
        if f == "link":
            return ses.LinkLost(v.t_s)
        if f == "abort":
            return ses.OperatorAbort(v.t_s, "Ctrl-C")
        return None

    def identify(cmd: ses.Identify) -> ses.Event | None:
        return ses.EstimateFailed(v.t_s, cmd.maneuver, "x") if next(plan, "none") == "fail_id" \
            else None

    v.on_excite, v.on_identify = excite, identify
    v.on_write = lambda cmd: not (isinstance(cmd, ses.WriteGains) and next(plan, "none")
                                  == "drop_echo")
    s = ses.Session(session_config(keep=keep, write_timeout_s=5.0))
    out = v.run(s)
    assert s.state in ses.TERMINAL_STATES and out.state == s.state.value
    for values in v.writes:  # nothing outside the bounds ever reached the vehicle
        for i, (name, value) in enumerate(values):
            assert name == GAINS[i] or name in GAINS
            j = GAINS.index(name)
            assert lim.lower[j] <= value <= lim.upper[j]
    if out.restored:
        assert v.params == PRE
    if out.state == "aborted" and not keep and v.writes:
        assert out.restored and v.params == PRE
    if out.state == "done" and out.converged:
        assert dict(out.vehicle_gains) == pytest.approx(v.params)
