"""The Cramer-Rao bound on the metrics for one maneuver of a scenario at the target gains.

:func:`information_bound`: output error in the frequency domain on alpha, q and a_z with the
SITL's white sensor noise, the delay known, and the flight time it implies for a +-2 sigma band
inside the threshold: the physical limit the strategies are compared with
(``groundtune montecarlo``, ``bench/strategies.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundtune.errors import ScenarioError
from groundtune.evaluation.sim_setup import sim_config, sim_gains
from groundtune.evaluation.targets import target_gains, truth_at, truth_hold
from groundtune.evaluation.variants import Variant
from groundtune.session.scenario import Scenario

__all__ = ["InformationBound", "information_bound"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class InformationBound:
    """Cramer-Rao bound for one maneuver at the target gains.

    Attributes
    ----------
    gains : the target gains (the oracle meets the targets there).
    metric_names, metrics : the oracle's metrics at those gains.
    sigma_one : per metric, the bound on sigma from one maneuver.
    threshold_abs : per metric, threshold x |target|.
    maneuvers_needed : per metric, maneuvers so that 2 sigma / sqrt(N) <= threshold (>= 1).
    window_s : seconds of one maneuver [s]; flight_s : window_s x max(maneuvers_needed) [s].
    theta_sigma : the bound on the LOES parameters' sigma from one maneuver.
    """

    gains: tuple[float, ...]
    metric_names: tuple[str, ...]
    metrics: tuple[float, ...]
    sigma_one: tuple[float, ...]
    threshold_abs: tuple[float, ...]
    maneuvers_needed: tuple[float, ...]
    window_s: float
    flight_s: float
    theta_sigma: tuple[float, ...]


def information_bound(scenario: Scenario, gains: Sequence[float] | None = None
                      ) -> InformationBound:
    """Cramer-Rao bound on the metrics for one maneuver at ``gains`` (default: the target gains).

    Output error in the frequency domain on the harmonic grid of the maneuver's record inside
    the identification band: outputs alpha, q and a_z of the LOES ``(sI - A)^-1 B e^{-s tau}``
    driven by the noise-free stick, with the SITL's white sensor noise (per-bin power
    ``sigma^2 dt T``); the LOES is the oracle's at ``gains``, the delay known. Fisher
    information ``F = sum 2 Re(J^H J) / P`` over bins and outputs; cov(theta) >= F^-1; the
    metrics' bound by the unscented transform of the identifier.

    Raises
    ------
    ScenarioError
        If the target gains are unknown (the oracle could not be matched to the targets).
    """
    setup = Variant(scenario)
    k = tuple(gains) if gains is not None else target_gains(setup)
    if not k:
        raise ScenarioError(f"{scenario.name}: no gains meet the targets on the truth oracle")
    metrics, theta_t, tau_t = truth_at(setup, k, truth_hold(setup))
    theta = np.asarray(theta_t, dtype=np.float64)
    info = _fisher(scenario, k, theta, tau_t)
    cov: FloatArray = np.asarray(np.linalg.inv(info), dtype=np.float64)
    from groundtune.core.metrics import estimate_metrics

    gam = estimate_metrics(theta, cov, scenario.identification["metric_set"])
    sigma = np.sqrt(np.diag(gam.cov))
    thr = np.asarray([m.threshold * abs(m.target) for m in scenario.metrics])
    needed = np.maximum((2.0 * sigma / thr) ** 2, 1.0)
    exc = scenario.excitation
    window = exc["lead_s"] + exc["duration_s"] + exc["tail_s"]
    return InformationBound(
        tuple(float(x) for x in k), tuple(gam.names), tuple(float(v) for v in metrics),
        tuple(float(s) for s in sigma), tuple(float(t) for t in thr),
        tuple(float(x) for x in needed), window, float(window * np.max(np.ceil(needed))),
        tuple(float(s) for s in np.sqrt(np.diag(cov))))


def _fisher(scenario: Scenario, gains: Sequence[float], theta: FloatArray, tau: float
            ) -> FloatArray:
    from sitl_bridge.config import DEFAULT_SENSOR_SIGMA

    freq, eta_f, dt, span, v0 = _stick_spectrum(scenario, gains)
    cfg = sim_config(scenario)
    sig = np.array([DEFAULT_SENSOR_SIGMA[c] for c in ("alpha_rad", "q_rad_s", "az_g")])
    power = (sig * cfg.noise_scale) ** 2 * dt * span
    if not np.all(power > 0):
        raise ScenarioError(f"{scenario.name}: noise_scale 0 gives no information bound")
    jac = np.stack([_d_outputs(theta, i, freq, eta_f, tau, v0) for i in range(theta.size)],
                   axis=-1)  # (bins, outputs, params)
    info = np.zeros((theta.size, theta.size))
    for j in range(3):
        block = jac[:, j, :]
        info += 2.0 * np.real(block.conj().T @ block) / power[j]
    return info


def _stick_spectrum(scenario: Scenario, gains: Sequence[float]
                    ) -> tuple[FloatArray, NDArray[np.complex128], float, float, float]:
    from groundtune.core.fourier import finite_fourier
    from groundtune.core.identify import frequency_grid
    from sitl_bridge.sim import Simulation, fly_maneuver

    k_alpha, k_q = sim_gains(scenario.gain_names, gains)
    cfg = sim_config(scenario, noise_scale=0.0, k_alpha=k_alpha, k_q=k_q)
    exc = scenario.excitation
    rec = fly_maneuver(Simulation(cfg, seed=0), scenario.excitation_spec(),
                       lead_s=exc["lead_s"], tail_s=exc["tail_s"])
    freq = frequency_grid(rec, scenario.identify_options())
    eta = (rec.eta_rad - rec.eta_rad[0]).reshape(-1, 1)
    eta_f = finite_fourier(eta, rec.dt_s, freq)[:, 0]
    return freq, eta_f, rec.dt_s, rec.duration_s, rec.v0_m_s


def _outputs(theta: FloatArray, freq: FloatArray, eta_f: NDArray[np.complex128], tau: float,
             v0: float) -> NDArray[np.complex128]:
    """(bins, 3) LOES alpha [rad], q [rad/s], a_z [g] spectra."""
    g = 9.80665
    la, lq, le, ma, mq, me = theta
    s = 2j * np.pi * freq
    u = eta_f * np.exp(-s * tau)
    det = (s - la) * (s - mq) - lq * ma
    alpha = ((s - mq) * le + lq * me) * u / det
    q = (ma * le + (s - la) * me) * u / det
    az = (v0 / g) * (la * alpha + (lq - 1.0) * q + le * u) / g
    return np.column_stack([alpha, q, az])


def _d_outputs(theta: FloatArray, i: int, freq: FloatArray, eta_f: NDArray[np.complex128],
               tau: float, v0: float) -> NDArray[np.complex128]:
    h = 1e-6 * max(1.0, abs(float(theta[i])))
    up, dn = theta.copy(), theta.copy()
    up[i] += h
    dn[i] -= h
    diff = _outputs(up, freq, eta_f, tau, v0) - _outputs(dn, freq, eta_f, tau, v0)
    return np.asarray(diff / (2.0 * h))
