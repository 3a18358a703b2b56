"""The truth the evaluation scores against, and the gains where it meets the targets.

:func:`truth_at` is the one place the truth oracle (``sitl_bridge.truth.truth``) is called:
the metrics and LOES the oracle gives at some gains, for a :class:`~groundtune.evaluation.
variants.Variant` (its scenario, SITL set-up, excitation and identification settings, the
variant's overrides included). The truth is estimator-free (issue 14): the equivalent-system
match of the closed loop's q/η and a_z/η responses over the scenario's band
(:mod:`sitl_bridge.truth`), which ignores the estimator's held delay and maneuver shape; the
identifier's own noise-free limit is the diagnostic
:func:`groundtune.evaluation.estimator_limit.estimator_limit`.

:func:`target_gains` finds, by Newton on the oracle, the gains at which it meets the targets;
:func:`cached_target_gains` caches them per process, keyed by everything they depend on
(:attr:`Variant.key`: every scenario table, ``[strategy]`` and ``[stop]`` included).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from groundtune.errors import GroundtuneError
from groundtune.evaluation.run_record import within
from groundtune.evaluation.sim_setup import sim_config, sim_gains
from groundtune.evaluation.variants import Variant

__all__ = ["truth_at", "truth_delay", "truth_hold", "target_gains", "cached_target_gains"]


def truth_at(setup: Variant, gains: ArrayLike, tau_s: float | None
             ) -> tuple[tuple[float, ...], tuple[float, ...], float]:
    """The oracle at ``gains`` with the delay held at ``tau_s`` (None: estimated).

    Returns
    -------
    (metrics, theta, tau_s) ; NaN metrics and empty theta if the oracle failed.

    Raises
    ------
    ScenarioError
        For a gain name the SITL does not have.
    """
    # The estimator-free truth (issue 14); the identifier's own noise-free limit is the
    # diagnostic groundtune.evaluation.estimator_limit.
    from sitl_bridge.truth import truth

    scenario = setup.scenario
    values = np.asarray(gains, dtype=np.float64).reshape(-1)
    k_alpha, k_q = sim_gains(scenario.gain_names, tuple(float(g) for g in values))
    exc = scenario.excitation
    result = truth(k_alpha, k_q, config=sim_config(scenario),
                   excitation=scenario.excitation_spec(), options=setup.identify_options(tau_s),
                   lead_s=exc["lead_s"], tail_s=exc["tail_s"])
    return tuple(result.metrics), tuple(result.theta), float(result.tau_s)


def truth_delay(setup: Variant) -> float:
    """The oracle's delay at the start gains (what a noise-free maneuver 1 holds) [s]."""
    start = setup.scenario.start_gains or tuple(0.0 for _ in setup.scenario.gains)
    return truth_at(setup, start, None)[2]


def truth_hold(setup: Variant) -> float | None:
    """The delay the truth holds: maneuver 1's noise-free delay when the strategy holds it."""
    return truth_delay(setup) if setup.scenario.strategy["hold_tau"] else None


def target_gains(setup: Variant, *, iterations: int = 8, step: float = 1e-3
                 ) -> tuple[float, ...]:
    """Gains at which the oracle meets the targets (Newton on the oracle, finite differences).

    Starts from pole placement on the oracle's model at the start gains. Returns an empty tuple
    when the iteration does not reach the targets within a tenth of the thresholds.
    """
    from groundtune.core.placement import LinearModel, place_gains

    scenario = setup.scenario
    cfg = scenario.tuner_config()
    tau = truth_hold(setup)
    start = np.asarray(scenario.start_gains or [0.0] * len(cfg.gain_names), dtype=np.float64)
    _, theta0, _ = truth_at(setup, start, tau)
    k = start.copy()
    if cfg.feedback is not None and len(theta0) == 6:
        model = LinearModel(np.array([[theta0[0], theta0[1]], [theta0[3], theta0[4]]]),
                            np.array([[theta0[2]], [theta0[5]]]))
        k = place_gains(model, cfg.feedback, tuple(float(x) for x in start), cfg.targets[0],
                        cfg.targets[1])
    goal = np.asarray(cfg.targets)
    for _ in range(iterations):
        g0 = np.asarray(truth_at(setup, k, tau)[0])
        if within(g0, goal, 0.1 * np.asarray(cfg.thresholds)):
            return tuple(float(x) for x in k)
        jac = np.column_stack([(np.asarray(truth_at(setup, k + step * e, tau)[0]) - g0) / step
                               for e in np.eye(k.size)])
        if not np.all(np.isfinite(jac)):
            break
        k = k + np.linalg.lstsq(jac, goal - g0, rcond=None)[0]
    return ()


_TARGET_CACHE: dict[str, tuple[float, ...]] = {}


def cached_target_gains(setup: Variant) -> tuple[float, ...]:
    """:func:`target_gains` of ``setup``, cached per process by :attr:`Variant.key` (empty when
    the oracle fails)."""
    key = setup.key
    if key not in _TARGET_CACHE:
        try:
            _TARGET_CACHE[key] = target_gains(setup)
        except GroundtuneError:
            _TARGET_CACHE[key] = ()
    return _TARGET_CACHE[key]
