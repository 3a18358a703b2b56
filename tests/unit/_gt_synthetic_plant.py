"""A synthetic closed-loop short period with analytically known metrics, for tuner tests.

Open loop: zeta = 0.80, omega_n = 7.30 rad/s (the paper's airframe values). SAS
``delta = eta - k_alpha*alpha - k_q*q``, so ``A_cl(k) = A - b [k_alpha, k_q]``. The "identified"
metrics are the exact ones plus Gaussian noise of known covariance R; the identified model can
be given a known error (b scaled) so that pole placement misses and Gauss-Newton has work.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from scipy.optimize import fsolve

from groundtune.core.placement import FeedbackTerm, LinearModel
from groundtune.core.safety import SafetyLimits
from groundtune.core.strategies.configs import ModelBasedConfig, PaperConfig, StatisticalConfig
from groundtune.core.strategies.registry import strategy_config
from groundtune.core.tuner import (
    MetricEstimate,
    Observation,
    Stop,
    TunerConfig,
    TunerState,
    decide,
    record,
)

A_OL = np.array([[-2.0, 1.0], [-33.93, -9.68]])
B = np.array([-0.1, -40.0])
FEEDBACK = (FeedbackTerm(0, -1.0), FeedbackTerm(1, -1.0))
NAMES = ("zeta", "omega_n_rad_s")
GAINS = ("SAS_KALPHA", "SAS_KQ")
TAU_S = 0.049


def a_closed(k: Sequence[float]) -> np.ndarray:
    """Closed-loop A at gains k."""
    return A_OL - np.outer(B, np.asarray(k, dtype=float))


def true_metrics(k: Sequence[float]) -> np.ndarray:
    """Exact [zeta, omega_n] at gains k (det/trace)."""
    a = a_closed(k)
    wn = math.sqrt(np.linalg.det(a))
    return np.array([-np.trace(a) / (2.0 * wn), wn])


def gains_for(zeta: float, omega_n: float) -> np.ndarray:
    """The exact gains giving (zeta, omega_n), by root finding (independent of the tuner)."""
    sol = fsolve(lambda k: true_metrics(k) - [zeta, omega_n], x0=[0.0, 0.05], xtol=1e-13)
    return np.asarray(sol)


@dataclass
class NoisyPlant:
    """Flies a 'maneuver' at gains k: exact metrics + N(0, R), optional model error."""

    rel_sigma: tuple[float, float] = (0.025, 0.02)
    b_error: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self.flown: list[tuple[float, ...]] = []

    def cov(self, gamma: np.ndarray) -> np.ndarray:
        return np.diag((np.asarray(self.rel_sigma) * gamma) ** 2)

    def fly(self, gains: Sequence[float]) -> Observation:
        self.flown.append(tuple(gains))
        gamma = true_metrics(gains)
        r = self.cov(gamma)
        noisy = gamma + self.rng.multivariate_normal(np.zeros(2), r)
        model = LinearModel(a_closed(gains), B * self.b_error)
        return Observation(MetricEstimate(NAMES, noisy, r), tau_s=TAU_S, tau_se_s=0.001,
                           model=model, input_rms_rad=0.02)


_STRATEGY_KEYS = {f.name for kind in (PaperConfig, StatisticalConfig, ModelBasedConfig)
                  for f in dataclasses.fields(kind)}


def config(**overrides: object) -> TunerConfig:
    """The paper-like tuner configuration on the synthetic plant.

    ``strategy`` names the strategy (``stop="statistical"`` makes ``paper`` the
    ``statistical`` one, as a scenario's ``[stop] rule`` does); the strategy's own keys go to
    its config type.
    """
    name = str(overrides.pop("strategy", "paper"))
    if name == "paper" and overrides.pop("stop", "threshold") == "statistical":
        name = "statistical"
    own = {k: overrides.pop(k) for k in list(overrides) if k in _STRATEGY_KEYS}
    base: dict[str, object] = dict(
        gain_names=GAINS, metric_names=NAMES, targets=(0.7, 5.0), thresholds=(0.02, 0.02),
        lower=(-1.0, -0.3), upper=(1.0, 0.3), max_step=(0.3, 0.1),
        perturbation_floor=(0.002, 0.001), feedback=FEEDBACK, max_maneuvers=12,
        strategy=strategy_config(name, own),
    )
    base.update(overrides)
    return TunerConfig(**base)  # type: ignore[arg-type]


def limits(**overrides: object) -> SafetyLimits:
    """Safety limits matching :func:`config`."""
    base: dict[str, object] = dict(gain_names=GAINS, lower=(-1.0, -0.3), upper=(1.0, 0.3),
                                   max_step=(0.3, 0.1))
    base.update(overrides)
    return SafetyLimits(**base)  # type: ignore[arg-type]


# --- an in-process vehicle that executes session commands --------------------------------

from groundtune.protocol import session as ses  # noqa: E402

WINDOW_S = 13.0


def excitation() -> ses.ExcitationPlan:
    """A 10-s multisine with 1.5 s lead and tail."""
    return ses.ExcitationPlan("multisine", 0.035, 10.0, 0.2, 2.0, 1.5, 1.5)


def session_config(**overrides: object) -> ses.SessionConfig:
    """Session configuration on the synthetic plant."""
    tuner_over = overrides.pop("tuner", {})
    safety_over = overrides.pop("safety", {})
    base: dict[str, object] = dict(
        tuner=config(**tuner_over),  # type: ignore[arg-type]
        safety=limits(**safety_over),  # type: ignore[arg-type]
        excitation=excitation(), start_gains=(0.0, 0.0))
    base.update(overrides)
    return ses.SessionConfig(**base)  # type: ignore[arg-type]


@dataclass
class FakeVehicle:
    """Executes commands like app.py would; hooks inject faults.

    ``on_write(cmd) -> bool``: False drops the echo (the value is still set).
    ``on_excite(cmd) -> Event | None``: an event to feed instead of the window.
    ``on_identify(cmd) -> Event | None``: likewise instead of the estimate.
    """

    plant: NoisyPlant
    params: dict[str, float]
    t_s: float = 0.0

    def __post_init__(self) -> None:
        self.events: list[ses.Event] = []
        self.commands: list[ses.Command] = []
        self.writes: list[tuple[tuple[str, float], ...]] = []
        self.on_write = lambda cmd: True
        self.on_excite = lambda cmd: None
        self.on_identify = lambda cmd: None
        self.journal: Any = None  # a groundtune.session.journal.JournalWriter, or None

    def gains(self) -> tuple[tuple[str, float], ...]:
        return tuple((n, self.params[n]) for n in GAINS)

    def run(self, session: ses.Session, first: ses.Event | None = None,
            max_events: int = 500) -> ses.Outcome:
        queue: list[ses.Event] = [first or ses.Start(self.t_s, self.gains())]
        while queue and len(self.events) < max_events:
            ev = queue.pop(0)
            self.events.append(ev)
            cmds = session.handle(ev)
            if self.journal is not None:
                self.journal.record(ev, cmds, session.state)
            self.commands.extend(cmds)
            for cmd in cmds:
                queue.extend(self._execute(cmd, session))
            if not queue and session.state not in ses.TERMINAL_STATES:
                deadline = session.next_deadline()
                if deadline is not None:
                    self.t_s = max(self.t_s, deadline)
                    queue.append(ses.Tick(self.t_s))
        assert session.outcome is not None, f"session stuck in {session.state}"
        return session.outcome

    def _execute(self, cmd: ses.Command, session: ses.Session) -> list[ses.Event]:
        if isinstance(cmd, (ses.WriteGains, ses.RevertGains)):
            self.writes.append(cmd.values)
            self.params.update(dict(cmd.values))  # the write lands ...
            if not self.on_write(cmd):
                return []  # ... but its echo is lost
            return [ses.ParamConfirmed(self.t_s, n, v) for n, v in cmd.values]
        if isinstance(cmd, ses.Wait):
            self.t_s = max(self.t_s, cmd.until_s)
            return [ses.Tick(self.t_s)]
        if isinstance(cmd, ses.StartExcitation):
            injected = self.on_excite(cmd)
            if injected is not None:
                return [injected]
            self.t_s += WINDOW_S
            return [ses.ManeuverWindowReady(self.t_s, cmd.maneuver, self.t_s - WINDOW_S,
                                            self.t_s)]
        if isinstance(cmd, ses.Identify):
            injected = self.on_identify(cmd)
            if injected is not None:
                return [injected]
            obs = self.plant.fly(tuple(self.params[n] for n in GAINS))
            return [ses.EstimateReady(self.t_s, cmd.maneuver, obs)]
        return []


class Flyer(Protocol):
    """Anything that flies a maneuver at some gains and returns what was identified."""

    def fly(self, gains: tuple[float, ...]) -> Observation: ...


def fly_session(cfg: TunerConfig, plant: Flyer, start: tuple[float, ...] = (0.0, 0.0),
                limit: int = 100) -> tuple[TunerState, Stop]:
    """Let the strategy decide and the plant fly until the stop (at most ``limit`` maneuvers)."""
    state = TunerState(start)
    for _ in range(limit):
        d = decide(cfg, state)
        if isinstance(d, Stop):
            return state, d
        state = record(state, d, plant.fly(d.gains))
    raise AssertionError(f"the {cfg.strategy.name} strategy never stopped")
