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

The result is a frozen :class:`RunRecord`: the outcome, the final gains with their
uncertainty, the final metrics with theirs, every intermediate estimate, and the truth oracle
(:func:`sitl_bridge.truth.truth`) at the final gains (and, by default, at every maneuver's
gains). The truth is the estimator-free equivalent-system match of the closed loop's q/η and
a_z/η responses over the scenario's band (:mod:`sitl_bridge.truth`); the identifier's own
noise-free limit is the diagnostic :mod:`groundtune.evaluation.estimator_limit`.

Strategy variants (:func:`apply_strategy`) override the scenario's ``[strategy]`` and
``[stop]`` keys, e.g. ``"statistical"``, ``"broyden"``, ``"statistical+reuse"`` or
``"strategy.max_maneuvers=20"``.
"""

from __future__ import annotations

import copy
import math
import time
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from groundtune.core.excitation import ExcitationSpec
from groundtune.core.identify import Identification, identify
from groundtune.core.record import ShortPeriodRecord
from groundtune.core.tuner import ManeuverRecord, Stop, observation_from_identification
from groundtune.errors import GroundtuneError, ScenarioError
from groundtune.protocol import session as ses
from groundtune.session.scenario import Scenario, scenario_from_dict

__all__ = ["EstimateRecord", "RunRecord", "STRATEGY_VARIANTS", "apply_strategy",
           "run_session", "truth_at", "truth_delay", "target_gains", "record_from_dict",
           "within", "jsonable", "split_identify_overrides"]

#: Named strategy variants: overrides of ``(section, key) -> value`` of the scenario.
STRATEGY_VARIANTS: dict[str, dict[tuple[str, ...], Any]] = {
    "paper": {},
    "threshold": {("stop", "rule"): "threshold"},
    "statistical": {("stop", "rule"): "statistical"},
    "perturb": {("strategy", "sensitivity_update"): "perturb"},
    "broyden": {("strategy", "sensitivity_update"): "broyden"},
    "reuse": {("strategy", "sensitivity_update"): "reuse"},
    "central": {("strategy", "differences"): "central"},
    "backward": {("strategy", "differences"): "backward"},
    "noplacement": {("strategy", "first_update"): "none"},
}

_MAX_EVENTS = 100_000  # guard against a driver/machine livelock


# --- records ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class EstimateRecord:
    """One accepted maneuver: what was flown, what was identified, and the truth there.

    Attributes
    ----------
    index : 0-based maneuver number; role : ``baseline``, ``perturbation`` or ``update``.
    gains : gains flown (scenario gain order, SI).
    metrics, metrics_sigma : identified metrics and their standard deviations (SI).
    metrics_cov : row-major flattened (m x m) covariance R.
    tau_s, tau_se_s : delay used and its standard error [s] (se 0 when held).
    theta, theta_sigma : LOES parameters and their standard deviations.
    truth_metrics, truth_theta : the oracle at ``gains`` (empty when not computed or failed).
    attempts : excitations flown for this maneuver (1 + rejections).
    airspeed_m_s : measured airspeed at the start and the end of the window [m/s] (the flight
        condition the estimate was made at; the truth is at the trim airspeed).
    """

    index: int
    role: str
    gains: tuple[float, ...]
    metrics: tuple[float, ...]
    metrics_sigma: tuple[float, ...]
    metrics_cov: tuple[float, ...]
    tau_s: float
    tau_se_s: float
    theta: tuple[float, ...]
    theta_sigma: tuple[float, ...]
    truth_metrics: tuple[float, ...] = ()
    truth_theta: tuple[float, ...] = ()
    attempts: int = 1
    airspeed_m_s: tuple[float, ...] = ()


@dataclass(frozen=True)
class RunRecord:
    """Everything one in-process tuning session produced (JSON-able via :meth:`to_dict`).

    Attributes
    ----------
    scenario, strategy, seed : what was run.
    state, converged, reason, stop_reason : how it ended (``stop_reason`` None if interrupted).
    maneuvers : excitations flown (rejected ones included); maneuvers_used : accepted ones.
    flight_s : seconds of maneuver data flown (excitations x window) [s].
    vehicle_s : vehicle time at the end of the session [s].
    gain_names, metric_names, targets, thresholds : the problem (SI, relative thresholds).
    final_gains : the tuned gains (the stop's gains; the last reference when interrupted).
    gain_sigma : standard deviations of ``final_gains`` from cov(k) = M^-1 of the last
        Gauss-Newton step (NaN when none was taken).
    final_metrics, final_sigma : the (pooled) estimate at ``final_gains`` (NaN if none).
    final_theta, final_theta_sigma : LOES of the last accepted maneuver at ``final_gains``.
    tau_s, tau_se_s : the delay estimated on maneuver 1 [s].
    truth_metrics, truth_theta : the oracle at ``final_gains``.
    truth_tau_s : the oracle's delay at the start gains [s].
    truth_target_gains : gains where the oracle meets the targets exactly (empty if unknown).
    theta_names : LOES parameter names.
    estimates : every accepted maneuver, in order.
    rejections : (maneuver index, reason) of every rejected estimate.
    refusals : reasons of safety refusals of a gain update.
    vehicle_gains : gains on the vehicle at the end (restored ones after a revert).
    wall_s : wall-clock time of the session [s].
    """

    scenario: str
    strategy: str
    seed: int
    state: str
    converged: bool
    reason: str
    stop_reason: str | None
    maneuvers: int
    maneuvers_used: int
    flight_s: float
    vehicle_s: float
    gain_names: tuple[str, ...]
    metric_names: tuple[str, ...]
    targets: tuple[float, ...]
    thresholds: tuple[float, ...]
    final_gains: tuple[float, ...]
    gain_sigma: tuple[float, ...]
    final_metrics: tuple[float, ...]
    final_sigma: tuple[float, ...]
    final_theta: tuple[float, ...]
    final_theta_sigma: tuple[float, ...]
    tau_s: float
    tau_se_s: float
    truth_metrics: tuple[float, ...]
    truth_theta: tuple[float, ...]
    truth_tau_s: float
    truth_target_gains: tuple[float, ...]
    theta_names: tuple[str, ...]
    estimates: tuple[EstimateRecord, ...] = field(default=())
    rejections: tuple[tuple[int, str], ...] = field(default=())
    refusals: tuple[str, ...] = field(default=())
    vehicle_gains: tuple[float, ...] = field(default=())
    wall_s: float = 0.0

    @property
    def truth_within(self) -> bool:
        """The oracle's metrics at the final gains are inside every threshold."""
        return within(self.truth_metrics, self.targets, self.thresholds)

    @property
    def success(self) -> bool:
        """Declared converged and the truth inside the threshold."""
        return self.converged and self.truth_within

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (NaN as None, tuples as lists)."""
        out: dict[str, Any] = jsonable(asdict(self))
        return out


def within(values: ArrayLike, targets: ArrayLike, thresholds: ArrayLike) -> bool:
    """Every value finite and within its relative threshold of the target."""
    v, t, h = (np.asarray(x, dtype=np.float64).reshape(-1) for x in (values, targets, thresholds))
    if v.size != t.size or v.size == 0:
        return False
    return bool(np.all(np.isfinite(v)) and np.all(np.abs(v - t) <= h * np.abs(t)))


def record_from_dict(data: Mapping[str, Any]) -> RunRecord:
    """Rebuild a :class:`RunRecord` from :meth:`RunRecord.to_dict` output (e.g. a JSON line)."""
    d = {k: _untuple(v) for k, v in data.items()}
    d["estimates"] = tuple(
        EstimateRecord(**{k: _untuple(v) for k, v in e.items()}) for e in data.get("estimates", ()))
    d["rejections"] = tuple((int(i), str(r)) for i, r in data.get("rejections", ()))
    names = {f.name for f in fields(RunRecord)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise ScenarioError(f"run record has unknown fields {unknown}; valid: {sorted(names)}")
    return RunRecord(**d)


def jsonable(value: Any) -> Any:
    """Nested dicts/lists/tuples with non-finite floats as None (strict JSON)."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _untuple(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_untuple(v) for v in value)
    return math.nan if value is None else value


# --- strategies -------------------------------------------------------------------------------


def apply_strategy(scenario: Scenario, spec: str) -> Scenario:
    """The scenario with a strategy variant applied.

    Parameters
    ----------
    scenario : the base scenario.
    spec : ``+``-joined parts, each a name of :data:`STRATEGY_VARIANTS` or a dotted
        ``path=value`` into the scenario's tables (value parsed as bool, int, float, else
        string), e.g. ``"statistical+broyden"``, ``"strategy.floor_sigma=6"``,
        ``"gains.SAS_KQ.perturbation_max=0.02"``; ``identify.FIELD=VALUE`` parts are left
        to the driver (:func:`split_identify_overrides`).

    Raises
    ------
    ScenarioError
        For an unknown variant name or an invalid override (named by the scenario loader).
    """
    raw = copy.deepcopy(dict(scenario.raw))
    scenario_spec, _ = split_identify_overrides(spec)
    for part in (p.strip() for p in scenario_spec.split("+") if p.strip()):
        for path, value in _overrides(part).items():
            table = raw
            for name in path[:-1]:
                table = table.setdefault(name, {})
                if not isinstance(table, dict):
                    raise ScenarioError(f"strategy {spec!r}: {name!r} is not a table")
            table[path[-1]] = value
    return scenario_from_dict(raw, source=f"{scenario.source} [{spec}]")


def split_identify_overrides(spec: str) -> tuple[str, dict[str, Any]]:
    """Separate ``identify.<field>=value`` parts (driver-level overrides of
    :class:`groundtune.core.identify.IdentifyOptions`, e.g. ``identify.covariance=sensor``)
    from the scenario parts of a strategy spec.

    Raises
    ------
    ScenarioError
        For a field that :class:`IdentifyOptions` does not have, or an invalid value.
    """
    from groundtune.core.identify import IdentifyOptions

    valid = {f.name for f in fields(IdentifyOptions)} - {"tau_s"}
    rest: list[str] = []
    options: dict[str, Any] = {}
    for part in (p.strip() for p in spec.split("+") if p.strip()):
        if not part.startswith("identify."):
            rest.append(part)
            continue
        name, _, text = part[len("identify."):].partition("=")
        if name not in valid or not text:
            raise ScenarioError(f"identification override {part!r}; valid fields: "
                                f"{', '.join(sorted(valid))} (as identify.FIELD=VALUE)")
        options[name] = _parse_value(text)
    try:
        IdentifyOptions(**options)
    except (ScenarioError, TypeError) as err:
        raise ScenarioError(f"identification overrides {options}: {err}") from err
    return "+".join(rest), options


def _overrides(part: str) -> dict[tuple[str, ...], Any]:
    if part in STRATEGY_VARIANTS:
        return STRATEGY_VARIANTS[part]
    if "=" in part and "." in part.split("=", 1)[0]:
        path, text = part.split("=", 1)
        keys = tuple(k.strip() for k in path.split("."))
        if all(keys):
            return {keys: _parse_value(text.strip())}
    raise ScenarioError(f"unknown strategy variant {part!r}; valid: "
                        f"{', '.join(STRATEGY_VARIANTS)} or a dotted path=value")


def _parse_value(text: str) -> Any:
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


# --- the truth ----------------------------------------------------------------------------------


def truth_at(scenario: Scenario, gains: ArrayLike, tau_s: float | None
             ) -> tuple[tuple[float, ...], tuple[float, ...], float]:
    """The oracle at ``gains`` with the delay held at ``tau_s`` (None: estimated).

    Returns
    -------
    (metrics, theta, tau_s) ; NaN metrics and empty theta if the oracle failed.
    """
    # The estimator-free truth (issue 14); the identifier's own noise-free limit is the
    # diagnostic groundtune.evaluation.estimator_limit.
    from sitl_bridge.truth import truth

    values = np.asarray(gains, dtype=np.float64).reshape(-1)
    k = dict(zip(scenario.gain_names, (float(g) for g in values), strict=True))
    exc = scenario.excitation
    result = truth(k.get("SAS_KALPHA", 0.0), k.get("SAS_KQ", 0.0),
                   config=scenario.sim_config(), excitation=scenario.excitation_spec(),
                   options=scenario.identify_options(tau_s), lead_s=exc["lead_s"],
                   tail_s=exc["tail_s"])
    return tuple(result.metrics), tuple(result.theta), float(result.tau_s)


def truth_delay(scenario: Scenario) -> float:
    """The oracle's delay at the start gains (what a noise-free maneuver 1 holds) [s]."""
    start = scenario.start_gains or tuple(0.0 for _ in scenario.gains)
    return truth_at(scenario, start, None)[2]


def _truth_hold(scenario: Scenario) -> float | None:
    return truth_delay(scenario) if scenario.strategy["hold_tau"] else None


def target_gains(scenario: Scenario, *, iterations: int = 8, step: float = 1e-3
                 ) -> tuple[float, ...]:
    """Gains at which the oracle meets the targets (Newton on the oracle, finite differences).

    Starts from pole placement on the oracle's model at the start gains. Returns an empty tuple
    when the iteration does not reach the targets within a tenth of the thresholds.
    """
    from groundtune.core.placement import LinearModel, place_gains

    cfg = scenario.tuner_config()
    tau = _truth_hold(scenario)
    start = np.asarray(scenario.start_gains or [0.0] * len(cfg.gain_names), dtype=np.float64)
    _, theta0, _ = truth_at(scenario, start, tau)
    k = start.copy()
    if cfg.feedback is not None and len(theta0) == 6:
        model = LinearModel(np.array([[theta0[0], theta0[1]], [theta0[3], theta0[4]]]),
                            np.array([[theta0[2]], [theta0[5]]]))
        k = place_gains(model, cfg.feedback, tuple(float(x) for x in start), cfg.targets[0],
                        cfg.targets[1])
    goal = np.asarray(cfg.targets)
    for _ in range(iterations):
        g0 = np.asarray(truth_at(scenario, k, tau)[0])
        if within(g0, goal, 0.1 * np.asarray(cfg.thresholds)):
            return tuple(float(x) for x in k)
        jac = np.column_stack([(np.asarray(truth_at(scenario, k + step * e, tau)[0]) - g0) / step
                               for e in np.eye(k.size)])
        if not np.all(np.isfinite(jac)):
            break
        k = k + np.linalg.lstsq(jac, goal - g0, rcond=None)[0]
    return ()


# --- the driver ---------------------------------------------------------------------------------


@dataclass
class _Flight:
    """Mutable state of one in-process session (private to :func:`run_session`)."""

    scenario: Scenario
    sim: Any
    machine: ses.Session
    window: ShortPeriodRecord | None = None
    idents: dict[int, Identification] = field(default_factory=dict)
    attempts: dict[int, int] = field(default_factory=dict)
    airspeed: dict[int, tuple[float, float]] = field(default_factory=dict)
    rejections: list[tuple[int, str]] = field(default_factory=list)
    refusals: list[str] = field(default_factory=list)
    retrim: bool = False
    identify_overrides: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    flown: int = 0
    offset_s: float = 0.0  # vehicle time before the current simulation (retrim mode)
    departed: str | None = None  # why the airframe left its envelope (the flight is over)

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
    strategy : a variant spec for :func:`apply_strategy` (``"paper"``: the scenario as is).
    truth_every : also compute the oracle at every accepted maneuver's gains (~0.05 s each).
    truth_target : the oracle's target gains if already known (else computed, cached per
        process).
    retrim : diagnostic, not a flight: fly every maneuver from a fresh trim at the current
        gains (a new simulation seeded from ``seed`` and the maneuver count) instead of one
        continuous flight; isolates what the flight condition's drift between and during
        maneuvers does to the estimates.

    Returns
    -------
    RunRecord
    """
    from sitl_bridge.sim import Simulation

    wall = time.perf_counter()
    sc = apply_strategy(scenario, strategy) if strategy != "paper" else scenario
    _, id_over = split_identify_overrides(strategy)
    flight = _Flight(sc, Simulation(sc.sim_config(), seed=seed),
                     ses.Session(sc.session_config(mode="sim")), retrim=retrim,
                     identify_overrides=id_over, seed=seed)
    _drive(flight)
    if truth_target is None:
        truth_target = _cached_target(sc)
    return _build_record(flight, strategy, seed, truth_every, truth_target,
                         time.perf_counter() - wall)


_TARGET_CACHE: dict[str, tuple[float, ...]] = {}


def _cached_target(sc: Scenario) -> tuple[float, ...]:
    key = repr(sorted((k, repr(v)) for k, v in sc.raw.items() if k not in ("stop", "strategy")))
    if key not in _TARGET_CACHE:
        try:
            _TARGET_CACHE[key] = target_gains(sc)
        except GroundtuneError:
            _TARGET_CACHE[key] = ()
    return _TARGET_CACHE[key]


def _drive(flight: _Flight) -> None:
    sim, machine = flight.sim, flight.machine
    gains = dict(zip(flight.scenario.gain_names, sim.gains, strict=True))
    queue: deque[ses.Event] = deque([ses.Start(flight.now, tuple(gains.items()))])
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
    current = dict(zip(flight.scenario.gain_names, sim.gains, strict=True))
    current.update({n: float(v) for n, v in values})
    sim.set_gains(current.get("SAS_KALPHA", 0.0), current.get("SAS_KQ", 0.0))
    return [ses.ParamConfirmed(flight.now, n, float(v)) for n, v in values]


def _fly(flight: _Flight, cmd: ses.StartExcitation) -> ses.Event:
    from sitl_bridge.sim import fly_maneuver

    if flight.retrim:
        _retrim(flight)
    sim, plan = flight.sim, cmd.excitation
    spec = ExcitationSpec(plan.shape, plan.amplitude_rad, plan.duration_s,  # type: ignore[arg-type]
                          plan.f_min_hz, plan.f_max_hz, plan.sign_pair_gap_s)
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
    sim = Simulation(flight.scenario.sim_config(k_alpha=ka, k_q=kq), seed=seed)
    flight.offset_s += float(old.time_s)  # the session's clock stays monotonic
    flight.sim = sim


def _identify(flight: _Flight, cmd: ses.Identify) -> ses.Event:
    now = flight.now
    if flight.window is None:
        return ses.EstimateFailed(now, cmd.maneuver, "no maneuver window recorded")
    try:
        options = replace(flight.scenario.identify_options(cmd.tau_s),
                          **flight.identify_overrides)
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
    tau_hold = _truth_hold(sc)
    estimates = tuple(_estimate(flight, r, tau_hold if truth_every else False)
                      for r in history)
    stop = out.stop
    final = _final_gains(stop, history, machine)
    t_metrics, t_theta, _ = truth_at(sc, final, tau_hold)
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
        truth_tau_s=truth_delay(sc), truth_target_gains=truth_target,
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
        t_metrics, t_theta, _ = truth_at(sc, rec.plan.gains, hold)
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
