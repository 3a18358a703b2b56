"""One complete tuning session in process: the session machine driving the SITL directly.

The same :class:`groundtune.protocol.session.Session` and tuner that fly a live vehicle are
driven here against a :class:`sitl_bridge.sim.Simulation`, with no sockets and no wall clock:

======================  =====================================================================
command                 what the driver does
======================  =====================================================================
``WriteGains``          ``sim.set_gains`` then one ``ParamConfirmed`` per value
``RevertGains``         the same (the pre-session gains)
``Wait``                advance the simulation to ``until_s`` (vehicle time), then ``Tick``
``StartExcitation``     the onboard excitation, recorded lead + duration + tail
                        (:func:`sitl_bridge.sim.fly_maneuver`), then ``ManeuverWindowReady``
``Identify``            :func:`groundtune.core.identify.identify` on the window, then
                        ``EstimateReady`` or ``EstimateFailed``
``Finish``              the session is over
======================  =====================================================================

One continuous ``Simulation`` per session, as in a real flight: the aircraft carries whatever
state one maneuver leaves into the next. Time passed to the machine is the vehicle time.

The result is a frozen :class:`~groundtune.evaluation.run_record.RunRecord`: the outcome, the
final gains with their uncertainty, the final metrics with theirs, every intermediate estimate,
and the truth (:func:`groundtune.evaluation.targets.truth_at`) at the final gains (and, by
default, at every maneuver's gains).

Strategy variants (:mod:`groundtune.evaluation.variants`) override the scenario's keys, e.g.
``"statistical"``, ``"broyden"``, ``"statistical+reuse"`` or ``"strategy.max_maneuvers=20"``;
the same variant (identification overrides included) is used for the session and the truth.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from groundtune.core.excitation import ExcitationSpec
from groundtune.core.identify import Identification, identify
from groundtune.core.record import ShortPeriodRecord
from groundtune.core.tuner import ManeuverRecord, Stop, observation_from_identification
from groundtune.errors import GroundtuneError
from groundtune.evaluation.run_record import EstimateRecord, RunRecord
from groundtune.evaluation.sim_setup import named_gains, sim_config, sim_gains
from groundtune.evaluation.targets import cached_target_gains, truth_at, truth_delay, truth_hold
from groundtune.evaluation.variants import Variant, variant
from groundtune.protocol import session as ses
from groundtune.session.scenario import Scenario

__all__ = ["run_session", "run_variant"]

_MAX_EVENTS = 100_000  # guard against a driver/machine livelock


# --- the driver ---------------------------------------------------------------------------------


@dataclass
class _Flight:
    """Mutable state of one in-process session (private to :func:`run_session`)."""

    setup: Variant
    sim: Any
    machine: ses.Session
    window: ShortPeriodRecord | None = None
    idents: dict[int, Identification] = field(default_factory=dict)
    attempts: dict[int, int] = field(default_factory=dict)
    airspeed: dict[int, tuple[float, float]] = field(default_factory=dict)
    rejections: list[tuple[int, str]] = field(default_factory=list)
    refusals: list[str] = field(default_factory=list)
    retrim: bool = False
    seed: int = 0
    flown: int = 0
    offset_s: float = 0.0  # vehicle time before the current simulation (retrim mode)
    departed: str | None = None  # why the airframe left its envelope (the flight is over)

    @property
    def scenario(self) -> Scenario:
        """The scenario flown (the variant's)."""
        return self.setup.scenario

    @property
    def now(self) -> float:
        """Vehicle time of the session [s]."""
        return self.offset_s + float(self.sim.time_s)


def run_session(scenario: Scenario, seed: int, *, strategy: str = "paper",
                truth_every: bool = True, truth_target: tuple[float, ...] | None = None,
                retrim: bool = False) -> RunRecord:
    """Fly one complete tuning session in process and score it against the truth oracle.

    Parameters
    ----------
    scenario : the scenario (the strategy variant is applied here).
    seed : seeds the simulation's sensor noise and turbulence.
    strategy : a variant spec (:func:`groundtune.evaluation.variants.variant`; ``"paper"``:
        the scenario as is).
    truth_every : also compute the oracle at every accepted maneuver's gains (~0.05 s each).
    truth_target : the oracle's target gains of the variant if already known (else computed,
        cached per process).
    retrim : diagnostic, not a flight: fly every maneuver from a fresh trim at the current
        gains (a new simulation seeded from ``seed`` and the maneuver count) instead of one
        continuous flight; isolates what the flight condition's drift between and during
        maneuvers does to the estimates.

    Returns
    -------
    RunRecord
    """
    return run_variant(variant(scenario, strategy), seed, truth_every=truth_every,
                       truth_target=truth_target, retrim=retrim)


def run_variant(setup: Variant, seed: int, *, truth_every: bool = True,
                truth_target: tuple[float, ...] | None = None,
                retrim: bool = False) -> RunRecord:
    """:func:`run_session` of a variant already applied."""
    from sitl_bridge.sim import Simulation

    wall = time.perf_counter()
    sc = setup.scenario
    flight = _Flight(setup, Simulation(sim_config(sc), seed=seed),
                     ses.Session(sc.session_config(mode="sim")), retrim=retrim, seed=seed)
    _drive(flight)
    if truth_target is None:
        truth_target = cached_target_gains(setup)
    return _build_record(flight, setup.spec, seed, truth_every, truth_target,
                         time.perf_counter() - wall)


def _drive(flight: _Flight) -> None:
    sim, machine = flight.sim, flight.machine
    names = flight.scenario.gain_names
    gains = zip(names, named_gains(names, *sim.gains), strict=True)
    queue: deque[ses.Event] = deque([ses.Start(flight.now, tuple(gains))])
    for _ in range(_MAX_EVENTS):
        if not queue:
            break
        event = queue.popleft()
        try:
            for command in machine.handle(event):
                queue.extend(_execute(flight, command))
        except GroundtuneError as err:
            if not _is_departure(err) or flight.departed is not None:
                raise
            flight.departed = str(err)  # a crashed airframe: the session is aborted, not lost
            queue.clear()
            queue.append(ses.OperatorAbort(flight.now, f"vehicle departed: {err}"))
    if machine.state not in ses.TERMINAL_STATES:
        raise GroundtuneError(f"in-process session stalled in state {machine.state.value}")


def _is_departure(err: BaseException) -> bool:
    return type(err).__name__ == "VehicleDeparted"  # sitl_bridge.sim.VehicleDeparted


def _execute(flight: _Flight, command: ses.Command) -> list[ses.Event]:
    sim = flight.sim
    if isinstance(command, (ses.WriteGains, ses.RevertGains)):
        return _write(flight, command.values)
    if isinstance(command, ses.Wait):
        if flight.departed is not None:  # the simulation no longer advances
            return [ses.Tick(command.until_s)]
        sim.advance(max(0.0, command.until_s - flight.now))
        return [ses.Tick(flight.now)]
    if isinstance(command, ses.StartExcitation):
        return [_fly(flight, command)]
    if isinstance(command, ses.Identify):
        return [_identify(flight, command)]
    if isinstance(command, ses.Rejected):
        flight.rejections.extend((command.maneuver, r) for r in command.reasons)
    elif isinstance(command, ses.Refused):
        flight.refusals.extend(command.reasons)
    return []


def _write(flight: _Flight, values: ses.Gains) -> list[ses.Event]:
    sim = flight.sim
    k_alpha, k_q = sim.gains
    names = tuple(n for n, _ in values)
    sim.set_gains(*sim_gains(names, tuple(float(v) for _, v in values),
                             {"k_alpha": k_alpha, "k_q": k_q}))
    return [ses.ParamConfirmed(flight.now, n, float(v)) for n, v in values]


def _fly(flight: _Flight, cmd: ses.StartExcitation) -> ses.Event:
    from sitl_bridge.sim import fly_maneuver

    if flight.retrim:
        _retrim(flight)
    sim, plan = flight.sim, cmd.excitation
    spec = ExcitationSpec(plan.shape, plan.amplitude_rad, plan.duration_s,  # type: ignore[arg-type]
                          plan.f_min_hz, plan.f_max_hz, plan.sign_pair_gap_s,
                          preroll_s=plan.spec_preroll_s)
    start, v_start = flight.now, float(sim.sensors().airspeed_m_s)
    flight.window = fly_maneuver(sim, spec, lead_s=plan.lead_s, tail_s=plan.tail_s)
    flight.attempts[cmd.maneuver] = cmd.attempt
    flight.airspeed[cmd.maneuver] = (v_start, float(sim.sensors().airspeed_m_s))
    return ses.ManeuverWindowReady(flight.now, cmd.maneuver, start, flight.now)


def _retrim(flight: _Flight) -> None:
    from sitl_bridge.sim import Simulation

    flight.flown += 1
    old = flight.sim
    ka, kq = old.gains
    seed = int(np.random.SeedSequence([flight.seed, flight.flown]).generate_state(1)[0])
    sim = Simulation(sim_config(flight.scenario, k_alpha=ka, k_q=kq), seed=seed)
    flight.offset_s += float(old.time_s)  # the session's clock stays monotonic
    flight.sim = sim


def _identify(flight: _Flight, cmd: ses.Identify) -> ses.Event:
    now = flight.now
    if flight.window is None:
        return ses.EstimateFailed(now, cmd.maneuver, "no maneuver window recorded")
    try:
        options = flight.setup.identify_options(cmd.tau_s, cmd.excitation)
        ident = identify(flight.window, options)
    except (GroundtuneError, ArithmeticError, ValueError, np.linalg.LinAlgError) as err:
        return ses.EstimateFailed(now, cmd.maneuver, f"{type(err).__name__}: {err}")
    flight.idents[cmd.maneuver] = ident
    rms = float(np.std(flight.window.eta_rad))
    return ses.EstimateReady(now, cmd.maneuver, observation_from_identification(ident, rms))


# --- the record ---------------------------------------------------------------------------------


def _build_record(flight: _Flight, strategy: str, seed: int, truth_every: bool,
                  truth_target: tuple[float, ...], wall_s: float) -> RunRecord:
    sc, machine = flight.scenario, flight.machine
    out = machine.outcome
    assert out is not None and machine.tuner_state is not None
    history = machine.tuner_state.history
    cfg = sc.tuner_config()
    tau_hold = truth_hold(flight.setup)
    estimates = tuple(_estimate(flight, r, tau_hold if truth_every else False)
                      for r in history)
    stop = out.stop
    final = _final_gains(stop, history, machine)
    t_metrics, t_theta, _ = truth_at(flight.setup, final, tau_hold)
    last = next((e for e in reversed(estimates)
                 if e.role != "perturbation" and e.gains == final), None)
    nan = tuple(math.nan for _ in cfg.metric_names)
    first = estimates[0] if estimates else None
    return RunRecord(
        scenario=sc.name, strategy=strategy, seed=seed, state=out.state,
        converged=out.converged, reason=out.reason,
        stop_reason=None if stop is None else stop.reason, maneuvers=out.excitations,
        maneuvers_used=out.maneuvers_used, flight_s=out.flight_s, vehicle_s=flight.now,
        gain_names=cfg.gain_names, metric_names=cfg.metric_names, targets=cfg.targets,
        thresholds=cfg.thresholds, final_gains=final, gain_sigma=_gain_sigma(stop, len(final)),
        final_metrics=nan if stop is None or stop.metrics is None
        else tuple(float(v) for v in stop.metrics.values),
        final_sigma=nan if stop is None or stop.metrics is None
        else tuple(float(v) for v in stop.metrics.sigma),
        final_theta=() if last is None else last.theta,
        final_theta_sigma=() if last is None else last.theta_sigma,
        tau_s=math.nan if first is None else first.tau_s,
        tau_se_s=math.nan if first is None else first.tau_se_s,
        truth_metrics=t_metrics, truth_theta=t_theta,
        truth_tau_s=truth_delay(flight.setup), truth_target_gains=truth_target,
        theta_names=_theta_names(flight), estimates=estimates,
        rejections=tuple(flight.rejections), refusals=tuple(flight.refusals),
        vehicle_gains=tuple(float(v) for _, v in out.vehicle_gains), wall_s=wall_s,
    )


def _final_gains(stop: Stop | None, history: Sequence[ManeuverRecord],
                 machine: ses.Session) -> tuple[float, ...]:
    if stop is not None:
        return tuple(float(g) for g in stop.gains)
    base = [r for r in history if r.plan.role != "perturbation"]
    if base:
        return tuple(float(g) for g in base[-1].plan.gains)
    plan = machine.plan
    if plan is not None:
        return tuple(float(g) for g in plan.reference)
    return tuple(float(v) for _, v in machine.backup)


def _gain_sigma(stop: Stop | None, n: int) -> tuple[float, ...]:
    if stop is None or stop.gain_cov is None or not np.all(np.isfinite(stop.gain_cov)):
        return tuple(math.nan for _ in range(n))
    return tuple(float(s) for s in np.sqrt(np.clip(np.diag(stop.gain_cov), 0.0, None)))


def _theta_names(flight: _Flight) -> tuple[str, ...]:
    for ident in flight.idents.values():
        return tuple(ident.loes.names)
    return ()


def _estimate(flight: _Flight, rec: ManeuverRecord, tau_hold: float | None | bool
              ) -> EstimateRecord:
    sc = flight.scenario
    names = sc.tuner_config().metric_names
    m = rec.observation.metrics.select(names)
    ident = flight.idents.get(rec.plan.index)
    theta = () if ident is None else tuple(float(v) for v in ident.loes.theta)
    theta_sd = () if ident is None else tuple(
        float(s) for s in np.sqrt(np.clip(np.diag(ident.loes.cov), 0.0, None)))
    t_metrics: tuple[float, ...] = ()
    t_theta: tuple[float, ...] = ()
    if tau_hold is not False:
        hold = None if rec.plan.index == 0 else tau_hold
        t_metrics, t_theta, _ = truth_at(flight.setup, rec.plan.gains, hold)
    obs = rec.observation
    return EstimateRecord(
        index=rec.plan.index, role=rec.plan.role,
        gains=tuple(float(g) for g in rec.plan.gains),
        metrics=tuple(float(v) for v in m.values), metrics_sigma=tuple(float(s) for s in m.sigma),
        metrics_cov=tuple(float(c) for c in m.cov.reshape(-1)),
        tau_s=math.nan if obs.tau_s is None else float(obs.tau_s),
        tau_se_s=math.nan if obs.tau_se_s is None else float(obs.tau_se_s),
        theta=theta, theta_sigma=theta_sd, truth_metrics=t_metrics, truth_theta=t_theta,
        attempts=flight.attempts.get(rec.plan.index, 1),
        airspeed_m_s=flight.airspeed.get(rec.plan.index, ()),
    )
