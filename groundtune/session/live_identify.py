"""The live driver's identification role: a maneuver's window in, an estimate event out.

:class:`IdentificationHandling` is mixed into :class:`groundtune.session.live_driver.LiveDriver`.
It cuts the maneuver's window out of the telemetry, identifies it with the scenario's settings
(the attitude equivalent system through the ArduPilot/PX4 link), reports and journals the
estimate, logs it to the Rerun sink, and during a maneuver logs the running estimate from the
samples so far ("live" poles).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from groundtune.core.excitation import ExcitationSignal
from groundtune.core.identify import Identification, identify
from groundtune.core.maneuvers import Window
from groundtune.core.mismatch import mismatch_warning
from groundtune.core.stick_fidelity import stick_fidelity
from groundtune.core.tuner import observation_from_identification
from groundtune.errors import GroundtuneError
from groundtune.link.telemetry import Telemetry, extract_window
from groundtune.protocol import session as ses
from groundtune.session.autopilot_link import AutopilotLink
from groundtune.session.journal import JournalWriter
from groundtune.session.link_health import scenario_unused_signals
from groundtune.session.scenario import Scenario

_LIVE_PERIOD_S = 1.0  # wall seconds between live estimates during a maneuver, at least
_LIVE_DUTY = 0.1  # live estimates take at most this fraction of the wall time
_LIVE_MIN_S = 4.0  # vehicle seconds of a maneuver before the first live estimate


class IdentificationHandling:
    """Identifying maneuvers, and the live estimate during one (a mixin of the live driver)."""

    tel: Telemetry
    session: ses.Session
    scenario: Scenario
    journal: JournalWriter
    sink: Any
    autopilot: AutopilotLink | None
    _roles: dict[int, str]
    say: Callable[[str], None]
    _next_live: float
    _live_logged: set[int]
    #: (maneuver, signal, vehicle start time) of the latest maneuver this ground station streamed
    _streamed: tuple[int, ExcitationSignal, float] | None = None
    _streaming: tuple[ExcitationSignal, float] | None

    if TYPE_CHECKING:  # provided by the driver
        def now(self) -> float: ...
        def feed(self, event: ses.Event) -> None: ...

    def _identify(self, cmd: ses.Identify) -> None:
        if self.autopilot is not None:
            self._identify_attitude(cmd)
            return
        v0 = float(self.scenario.flight.get("airspeed_m_s", 0.0)) or None
        try:
            res = extract_window(self.tel, Window(cmd.start_s, cmd.end_s), v0_m_s=v0,
                                 band_hz=self.scenario.identify_options(cmd.tau_s).band_hz,
                                 unused=scenario_unused_signals(self.scenario))
        except GroundtuneError as err:  # e.g. a signal the profile lacks: no estimate, no raise
            self.feed(ses.EstimateFailed(self.now(), cmd.maneuver, f"{type(err).__name__}: {err}"))
            return
        if res.record is None:
            self.feed(ses.EstimateFailed(self.now(), cmd.maneuver, "; ".join(res.reasons)))
            return
        unfaithful = self._stick_fidelity(cmd.maneuver, res.record.t_s, res.record.eta_rad)
        if unfaithful:
            self.feed(ses.EstimateFailed(self.now(), cmd.maneuver, unfaithful))
            return
        try:
            idn = identify(res.record, self.scenario.identify_options(cmd.tau_s, cmd.excitation))
        except GroundtuneError as err:
            self.feed(ses.EstimateFailed(self.now(), cmd.maneuver, f"{type(err).__name__}: {err}"))
            return
        self._report_identification(cmd.maneuver, idn)
        if self.sink is not None:
            self.sink.log_maneuver(cmd.maneuver + 1, self._roles.get(cmd.maneuver, "update"),
                                   res.record, idn)
        self.tel.forget_before(cmd.start_s - 30.0)
        rms = float(np.std(res.record.eta_rad))
        self.feed(ses.EstimateReady(self.now(), cmd.maneuver,
                                    observation_from_identification(idn, rms)))

    def _stick_fidelity(self, maneuver: int, t_s: Any, eta_rad: Any) -> str:
        """For a maneuver this ground station streamed: how faithfully the vehicle flew it
        (journaled). The reason to fly it again when it is not faithful (a stall or a radio
        outage held the stick: :mod:`groundtune.core.stick_fidelity`), else ""."""
        if self._streamed is None or self._streamed[0] != maneuver:
            return ""
        _, signal, start = self._streamed
        try:
            fid = stick_fidelity(t_s, eta_rad, signal, start)
        except GroundtuneError:
            return ""
        self.journal.note("stick_fidelity", maneuver=maneuver, lag_s=fid.lag_s,
                          relative_rms=fid.relative_rms, longest_off_s=fid.longest_off_s,
                          faithful=fid.faithful)
        if fid.faithful:
            return ""
        return (f"the vehicle did not fly the streamed stick as planned: {fid.reason()} (a "
                "ground-station stall or a radio outage; a sign pair flown unevenly keeps the "
                "airframe's even-order response in the estimate)")

    def _identify_attitude(self, cmd: ses.Identify) -> None:
        assert self.autopilot is not None
        event, idn = self.autopilot.estimate_event(cmd, self.now())
        if idn is not None:
            self._report_identification(cmd.maneuver, idn)  # type: ignore[arg-type]
            self.tel.forget_before(cmd.start_s - 30.0)
        self.feed(event)

    def _report_identification(self, maneuver: int, idn: Identification) -> None:
        m = idn.metrics
        sig = np.sqrt(np.diag(m.cov))
        text = ", ".join(f"{n} {v:.3f}±{2 * s:.3f}" for n, v, s in zip(m.names, m.values, sig,
                                                                        strict=True))
        self.say(f"  identified: tau {idn.delay.tau_s * 1e3:.1f} ms, {text} (2σ)")
        warning = mismatch_warning(idn)
        if warning is not None:
            self.say(f"  {warning}")
            self.journal.note("mismatch_warning", maneuver=maneuver, match_cost=idn.match_cost)
        self.journal.note("identification", maneuver=maneuver, method=idn.method,
                          tau_s=idn.delay.tau_s,
                          tau_se_s=idn.delay.se_s, theta_names=list(idn.loes.names),
                          theta=list(map(float, idn.loes.theta)),
                          theta_cov=np.asarray(idn.loes.cov).tolist(),
                          metric_names=list(m.names), metrics=list(map(float, m.values)),
                          metric_cov=np.asarray(m.cov).tolist())

    def _live_estimate(self, maneuver: int, t_start: float, *, window_done: bool = False,
                       flown: ses.ExcitationPlan | None = None) -> None:
        """About once a wall second, the estimate from the maneuver's samples so far; never more
        than ``_LIVE_DUTY`` of the wall time, so that on a loaded machine it runs less often
        instead of starving the reading of telemetry. Every maneuver gets one: when its window
        is done and none was logged yet (a loaded or sped-up run polls a maneuver only a few
        times), the estimate is made from the whole maneuver whatever the period says. An
        attempt on too little data yet does not wait the period out. None while this ground
        station streams the stick: an estimate takes ~50 ms of wall time, a 0.25-s hold of the
        stick at 5x, every maneuver (a sign pair flown unevenly:
        :mod:`groundtune.core.stick_fidelity`)."""
        if self.sink is None or (self._streaming is not None and not window_done):
            return  # while this ground station streams the stick, nothing may hold it
        owed = window_done and maneuver not in self._live_logged
        if time.monotonic() < self._next_live and not owed:
            return
        started = time.monotonic()
        logged = False
        try:
            logged = self._log_live_estimate(t_start, flown)
        finally:
            spent = time.monotonic() - started
            period = _LIVE_PERIOD_S if logged else 0.0
            self._next_live = time.monotonic() + max(period, spent / _LIVE_DUTY)
        if logged:
            self._live_logged.add(maneuver)

    def _log_live_estimate(self, t_start: float, flown: ses.ExcitationPlan | None = None) -> bool:
        """Log the estimate from ``t_start`` to now (``flown``: the maneuver's plan, one signal
        or a sign pair); False when there is too little data yet."""
        now = self.now()
        span = now - t_start
        if span < _LIVE_MIN_S:
            return False
        state = self.session.tuner_state
        opts = self.scenario.identify_options(state.tau_hold_s if state is not None else None,
                                              flown)
        f_lo, f_hi = opts.band_hz
        opts = dataclasses.replace(opts, band_hz=(max(f_lo, 2.0 / span), f_hi))
        try:
            res = extract_window(self.tel, Window(t_start, now), band_hz=opts.band_hz,
                                 unused=scenario_unused_signals(self.scenario))
            if res.record is None:
                return False
            self.sink.log_live_estimate(now, identify(res.record, opts))
        except GroundtuneError:
            return False  # too little data yet: the final estimate decides
        return True
