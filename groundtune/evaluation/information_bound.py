"""The Cramer-Rao bound on the metrics for one maneuver of a scenario at the target gains.

:func:`information_bound`: output error in the frequency domain with the SITL's white sensor
noise on the outputs the scenario's identifier uses (the measurement model of its method):

- ``frequency_response``: the ``[identification] channels`` (q and a_z, α too when listed), the
  delay a free parameter fitted with the LOES (as the identifier does);
- ``equation_error``: α, q and a_z, the delay known (held, as the paper's procedure does).

The sensor noise of the states the SAS feeds back (α, q) also drives the airframe through the
loop, so at nonzero gains the output noise is coloured and correlated across the outputs
(``m = T η + (I + T K) n``, :func:`_noise_map`); the Fisher information weighs each bin by the
inverse of that covariance.

It also gives the flight time implied for a ±2σ band inside the threshold: the physical limit
the strategies are compared with (``groundtune montecarlo``, ``bench/strategies.py``), and the
denominator of the per-maneuver scatter ÷ bound of ``bench/information_bound_scatter.py``.
Units: α [rad], q [rad/s], a_z [g] (``a_z = (V0/g)(α̇ − q)``, the kinematics of the identifier
and of the SITL's accelerometer), each with its sensor σ in the same unit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundtune.core.loes import G0_M_S2
from groundtune.errors import ScenarioError
from groundtune.evaluation.sim_setup import sim_config, sim_gains
from groundtune.evaluation.targets import target_gains, truth_at
from groundtune.evaluation.variants import Variant
from groundtune.session.scenario import Scenario

__all__ = ["InformationBound", "information_bound", "loes_outputs", "measurement_model",
           "OUTPUTS"]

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
    outputs : the measured outputs of the model (``alpha``, ``q``, ``az``).
    delay_free : the delay is a fitted parameter (its uncertainty is in the bound).
    method : the identification method whose measurement model this is.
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
    outputs: tuple[str, ...] = ("alpha", "q", "az")
    delay_free: bool = False
    method: str = "equation_error"


def information_bound(scenario: Scenario, gains: Sequence[float] | None = None
                      ) -> InformationBound:
    """Cramer-Rao bound on the metrics for one maneuver at ``gains`` (default: the target gains).

    Output error in the frequency domain on the harmonic grid of the maneuver's record inside
    the identification band: the outputs of the scenario's method (module docstring) of the
    LOES ``(sI - A)^-1 B e^{-s tau}`` driven by the noise-free stick, with the SITL's white
    sensor noise (per-bin power ``sigma^2 dt T``); the LOES and delay are the truth's at
    ``gains``. Fisher information ``F = sum 2 Re(J^H J) / P`` over bins and outputs over
    theta (and tau when the method fits it); cov(theta) >= the theta block of F^-1; the metrics'
    bound by the unscented transform of the identifier.

    Raises
    ------
    ScenarioError
        If the target gains are unknown (the truth could not be matched to the targets).
    """
    setup = Variant(scenario)
    k = tuple(gains) if gains is not None else target_gains(setup)
    if not k:
        raise ScenarioError(f"{scenario.name}: no gains meet the targets on the truth oracle")
    metrics, theta_t, tau_t = truth_at(setup, k, None)
    theta = np.asarray(theta_t, dtype=np.float64)
    method, outputs = measurement_model(scenario)
    delay_free = method == "frequency_response"
    info = _fisher(scenario, k, theta, tau_t, outputs, delay_free)
    cov_all: FloatArray = np.asarray(np.linalg.inv(info), dtype=np.float64)
    cov = cov_all[: theta.size, : theta.size]
    from groundtune.core.metrics import estimate_metrics

    gam = estimate_metrics(theta, cov, scenario.identification["metric_set"])
    sigma = np.sqrt(np.diag(gam.cov))
    thr = np.asarray([m.threshold * abs(m.target) for m in scenario.metrics])
    needed = np.maximum((2.0 * sigma / thr) ** 2, 1.0)
    window = scenario.excitation_plan().window_s  # both halves of a sign pair
    return InformationBound(
        tuple(float(x) for x in k), tuple(gam.names), tuple(float(v) for v in metrics),
        tuple(float(s) for s in sigma), tuple(float(t) for t in thr),
        tuple(float(x) for x in needed), window, float(window * np.max(np.ceil(needed))),
        tuple(float(s) for s in np.sqrt(np.diag(cov))), outputs, delay_free, method)


def measurement_model(scenario: Scenario) -> tuple[str, tuple[str, ...]]:
    """(method, measured outputs) of the scenario's identifier."""
    ident = scenario.identification
    method = str(ident.get("method", "equation_error"))
    if method == "frequency_response":
        chosen = {c.strip() for c in str(ident.get("channels", "q,az")).split(",")}
        return method, tuple(c for c in OUTPUTS if c in chosen)
    return method, OUTPUTS


OUTPUTS: tuple[str, ...] = ("alpha", "q", "az")
_SENSOR_KEYS = {"alpha": "alpha_rad", "q": "q_rad_s", "az": "az_g"}


def _fisher(scenario: Scenario, gains: Sequence[float], theta: FloatArray, tau: float,
            outputs: tuple[str, ...], delay_free: bool) -> FloatArray:
    from sitl_bridge.config import DEFAULT_SENSOR_SIGMA

    freq, eta_f, dt, span, v0 = _stick_spectrum(scenario, gains)
    cfg = sim_config(scenario)
    sig = np.array([DEFAULT_SENSOR_SIGMA[_SENSOR_KEYS[c]] for c in OUTPUTS]) * cfg.noise_scale
    if not np.all(sig > 0):
        raise ScenarioError(f"{scenario.name}: noise_scale 0 gives no information bound")
    params = np.append(theta, tau) if delay_free else theta
    cols = [OUTPUTS.index(c) for c in outputs]
    jac = np.stack([_d_outputs(params, i, freq, eta_f, v0, None if delay_free else tau)[:, cols]
                    for i in range(params.size)], axis=-1)  # (bins, outputs, params)
    noise = _noise_map(scenario, gains, theta, freq, tau, v0)[:, cols, :]  # (bins, out, 3)
    cov = np.einsum("bij,j,bkj->bik", noise, sig ** 2 * dt * span, noise.conj())
    info = np.zeros((params.size, params.size))
    for b in range(freq.size):
        weighted = np.linalg.solve(cov[b], jac[b])
        info += 2.0 * np.real(jac[b].conj().T @ weighted)
    return info


def _noise_map(scenario: Scenario, gains: Sequence[float], theta: FloatArray,
               freq: FloatArray, tau: float, v0: float) -> NDArray[np.complex128]:
    """(bins, 3, 3): measured (alpha, q, a_z) per unit sensor noise (n_alpha, n_q, n_az).

    The SAS feeds the measured states back, ``delta = eta + sum sign k (x + n_x)``, so the
    sensor noise of the fed-back states enters where the stick does and reaches every output
    through the closed loop ``T`` (the LOES per unit stick): ``m = T eta + (I + T K_n) n``
    with ``K_n`` the feedback row on the noise. Without feedback this is the identity (white,
    independent output noise).
    """
    per_unit = loes_outputs(theta, freq, np.ones(freq.size, dtype=np.complex128), tau, v0)
    row = np.zeros(len(OUTPUTS))
    feedback = scenario.tuner_config().feedback or ()
    for term, k in zip(feedback, gains, strict=False):
        row[term.state_index] += term.sign * float(k)  # states 0, 1 = alpha, q = OUTPUTS[:2]
    return np.eye(len(OUTPUTS))[None, :, :] + per_unit[:, :, None] * row[None, None, :]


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


def loes_outputs(theta: FloatArray, freq: FloatArray, eta_f: NDArray[np.complex128],
                 tau: float, v0: float) -> NDArray[np.complex128]:
    """(bins, 3) LOES alpha [rad], q [rad/s], a_z [g] spectra for the stick spectrum ``eta_f``.

    ``a_z = (V0 / g)(alpha_dot - q) = (V0 / g)(L_alpha alpha + (L_q - 1) q + L_eta u)`` in g
    (the identifier's kinematics; divided by g once).
    """
    la, lq, le, ma, mq, me = theta
    s = 2j * np.pi * freq
    u = eta_f * np.exp(-s * tau)
    det = (s - la) * (s - mq) - lq * ma
    alpha = ((s - mq) * le + lq * me) * u / det
    q = (ma * le + (s - la) * me) * u / det
    az = (v0 / G0_M_S2) * (la * alpha + (lq - 1.0) * q + le * u)
    return np.column_stack([alpha, q, az])


def _d_outputs(params: FloatArray, i: int, freq: FloatArray, eta_f: NDArray[np.complex128],
               v0: float, tau: float | None) -> NDArray[np.complex128]:
    """Derivative of the outputs by ``params[i]`` (``params`` = theta, or theta and tau when
    ``tau`` is None)."""
    h = 1e-6 * max(1.0, abs(float(params[i])))
    up, dn = params.copy(), params.copy()
    up[i] += h
    dn[i] -= h

    def out(p: FloatArray) -> NDArray[np.complex128]:
        return loes_outputs(p[:6], freq, eta_f, float(p[6]) if tau is None else tau, v0)

    return np.asarray((out(up) - out(dn)) / (2.0 * h))
