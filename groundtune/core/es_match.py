"""Short-period LOES and its delay by weighted frequency-response matching (equivalent system).

The match's public face: :class:`MatchOptions`, :class:`MatchResult`, :func:`match_loes` and
:func:`match_loes_pooled` (and, re-exported from :mod:`.es_problem`, :func:`loes_responses` and
:data:`PHASE_WEIGHT`). Its parts, each module's docstring with what was measured of it:

- :mod:`.es_problem`    the LOES responses, the transient-corrected responses ``G_hat`` and the
                        truth's weighted log cost (MIL-STD-1797A, cells or spline quadrature),
                        the transient terms (``"ends"``, ``phugoid``, ``"tails"``, free terms)
- :mod:`.es_transient`  the transients of a finite record themselves
- :mod:`.es_start`      the start: a grid over the delay, linear equation error at each
- :mod:`.es_covariance` the noise models (``"sensor"``, ``"residual"``, ``"residual_local"``)
                        and the Gauss-Newton sandwich covariance
- :mod:`.freqresp`      the responses matched, and their pooling

From q and a_z alone all six parameters are identifiable (a_z fixes the scale of the unmeasured
alpha), so no vane is needed; alpha/eta is an optional third channel.

**Pooling (sign-alternated pairs).** The SITL airframe's response at the scenarios' 1° stick
has an even-order (quadratic) part ~10 % of the linear one, spread over the whole band; on one
record it moves the fitted zeta by -7 % / +8 % at the paper gains for a +1° / -1° multisine (the
error flips with the stick's sign and grows in proportion to the amplitude). It is the same
for equal and opposite inputs, so :func:`match_loes_pooled` fits the pooled response
``sum_k (Y_k - T_k) conj(U_k) / sum_k |U_k|^2`` of several records (each with its own measured
end transient ``T_k``; :func:`.freqresp.pool_responses`): for a +/- pair of the same maneuver
the even-order part cancels exactly and zeta, omega_n come within 1 % of the linear truth.

**Solve.** From each start of :func:`.es_start.start_points`, bounded least squares on the
residuals of :class:`.es_problem.MatchProblem` with ``tau`` in its window; when no fit is a
stable short-period pair (det A <= 0 or trace A >= 0), again from the starts of the
well-excited points only (:func:`.es_start.well_excited`); the lowest-cost stable fit (any,
when none is) is kept, and a delay on the window's edge (no interior minimum) is refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import optimize

from groundtune.core.es_covariance import noise_cross, residual_covariance, sandwich
from groundtune.core.es_problem import PHASE_WEIGHT, MatchProblem, cost_weights, loes_responses
from groundtune.core.es_start import delay_window, start_points, well_excited
from groundtune.core.es_transient import is_slow
from groundtune.core.fr_grid import truth_grid_projection
from groundtune.core.freqresp import FrequencyResponses, pool_responses
from groundtune.errors import IdentificationError

__all__ = [
    "PHASE_WEIGHT",
    "WEIGHTINGS",
    "NOISE_MODELS",
    "QUADRATURES",
    "MatchOptions",
    "MatchResult",
    "loes_responses",
    "match_loes",
    "match_loes_pooled",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

WEIGHTINGS: tuple[str, ...] = ("log_grid", "inverse_variance")
NOISE_MODELS: tuple[str, ...] = ("residual", "sensor", "residual_local")
QUADRATURES: tuple[str, ...] = ("cells", "spline")


@dataclass(frozen=True)
class MatchOptions:
    """Settings of :func:`match_loes`.

    Attributes
    ----------
    max_delay_s : the delay search window is ``[0, max_delay_s]``.
    tau_start_s : start the delay there (window ``+-0.1 s`` around it, inside ``[0, max]``);
        None: a grid over the whole window.
    weighting : ``"log_grid"`` (the truth's cost) or ``"inverse_variance"`` (:mod:`.es_problem`).
    noise : ``"residual"``, ``"sensor"`` or ``"residual_local"`` (:mod:`.es_covariance`).
    transient : model the record's transients (:mod:`.es_problem`); False gives the
        naive ratio ``Y / U`` (a diagnostic).
    terms : the transient terms: ``"ends"`` (measured end states), ``"loes"``, ``"slowN"``.
    quadrature : how the cost over the excited frequencies approximates the truth's log grid:
        ``"cells"`` (each point weighted by its share of log-frequency) or ``"spline"`` (the
        residuals interpolated to the truth's grid, :func:`.fr_grid.truth_grid_projection`;
        with ``"inverse_variance"`` weighting the cells are used).
    phugoid : the end transient includes the phugoid's continuation beyond the record
        (:func:`.es_transient.end_split`). ``quadrature="spline", phugoid=True`` make the
        noise-free identifier agree with the truth within 0.5 % over every maneuver of
        bench/invariance.py in the linear range; not the defaults yet (see
        :mod:`.es_problem`, transients).
    """

    max_delay_s: float = 0.3
    tau_start_s: float | None = None
    weighting: str = "log_grid"
    noise: str = "residual"
    transient: bool = True
    terms: tuple[str, ...] = ("ends",)
    quadrature: str = "cells"
    phugoid: bool = False

    def __post_init__(self) -> None:
        if self.quadrature not in QUADRATURES:
            raise IdentificationError(f"unknown quadrature {self.quadrature!r}; valid: "
                                      f"{', '.join(QUADRATURES)}")
        if self.weighting not in WEIGHTINGS:
            raise IdentificationError(f"unknown weighting {self.weighting!r}; valid: "
                                      f"{', '.join(WEIGHTINGS)}")
        if self.noise not in NOISE_MODELS:
            raise IdentificationError(f"unknown noise model {self.noise!r}; valid: "
                                      f"{', '.join(NOISE_MODELS)}")
        bad = [t for t in self.terms if t not in ("ends", "tails", "loes") and not is_slow(t)]
        if bad:
            raise IdentificationError(f"unknown transient terms {bad}; valid: 'ends', 'loes', "
                                      "'slowN' (N = 1..6)")
        if not 0.0 < self.max_delay_s < 2.0:
            raise IdentificationError(f"max_delay_s must be in (0, 2) s, got {self.max_delay_s!r}")


@dataclass(frozen=True)
class MatchResult:
    """The matched LOES.

    Attributes
    ----------
    theta : (6,) LOES parameters; tau_s : equivalent delay [s] (fitted with the LOES).
    cov : (7, 7) covariance of ``[theta, tau]``.
    cost : mismatch cost per point (sum over channels), the truth's measure.
    channel_cost : (C,) the same per channel.
    channels : the channels matched.
    freq_hz : (M,) grid [Hz]; response : (M, C) transient-corrected G_hat; model : (M, C) G.
    noise_power : (C,) per-bin noise power P_c used for the covariance.
    window_s : the delay search window [s].
    """

    theta: FloatArray
    tau_s: float
    cov: FloatArray
    cost: float
    channel_cost: FloatArray
    channels: tuple[str, ...]
    freq_hz: FloatArray
    response: ComplexArray
    model: ComplexArray
    noise_power: FloatArray
    window_s: tuple[float, float]
    noise_cross: ComplexArray | None = None


def _solve(problem: MatchProblem, p0: FloatArray, window: tuple[float, float]
           ) -> optimize.OptimizeResult:
    lower = np.concatenate([np.full(6, -np.inf), [window[0]]])
    upper = np.concatenate([np.full(6, np.inf), [window[1]]])
    p0 = p0.copy()
    p0[6] = float(np.clip(p0[6], window[0] + 1e-6, window[1] - 1e-6))
    try:
        return optimize.least_squares(problem.residuals, p0, bounds=(lower, upper),
                                      x_scale="jac", jac="3-point", xtol=1e-12, ftol=1e-12,
                                      gtol=1e-12, max_nfev=400)
    except (ValueError, np.linalg.LinAlgError) as err:
        raise IdentificationError(f"frequency-response match failed: {err}") from err


def match_loes(fr: FrequencyResponses, options: MatchOptions = MatchOptions()) -> MatchResult:
    """Fit the LOES and its delay to the frequency responses (see the module docstring).

    Raises
    ------
    IdentificationError
        No q channel or neither a_z nor alpha, too few points, the fit failed, or the delay
        ended on the edge of its window (no interior minimum of the cost).
    """
    return _match(_problem(fr, options, ()), options)


def match_loes_pooled(records: tuple[FrequencyResponses, ...],
                      options: MatchOptions = MatchOptions()) -> MatchResult:
    """The match of several records on one grid, pooled (see the module docstring).

    Each record's transient comes from its own measured ends; the corrected responses are
    pooled as ``sum_k (Y_k - T_k) conj(U_k) / sum_k |U_k|^2``. One record: :func:`match_loes`.

    Raises
    ------
    IdentificationError
        As :func:`match_loes`, or transient terms other than ``("ends",)`` with several records.
    DataError
        The records' grids or channels differ.
    """
    if len(records) > 1 and options.transient and options.terms != ("ends",):
        raise IdentificationError(f"pooled records take the transient terms ('ends',) only, "
                                  f"got {options.terms}")
    return _match(_problem(pool_responses(records), options,
                           records if len(records) > 1 else ()), options)


def _problem(fr: FrequencyResponses, options: MatchOptions,
             pooled: tuple[FrequencyResponses, ...]) -> MatchProblem:
    if options.quadrature == "cells" or options.weighting != "log_grid":
        return MatchProblem(fr, cost_weights(fr, options.weighting), options.transient,
                            options.terms, pooled, phugoid=options.phugoid)
    if fr.band_hz is None:
        raise IdentificationError("the spline quadrature needs the record's band (band_hz)")
    return MatchProblem(fr, np.ones((fr.freq_hz.size, len(fr.channels))), options.transient,
                        options.terms, pooled, truth_grid_projection(fr.freq_hz, fr.band_hz),
                        options.phugoid)


def _match(problem: MatchProblem, options: MatchOptions) -> MatchResult:
    fr = problem.fr
    if "q" not in fr.channels:
        raise IdentificationError(f"the match needs q; channels given: {', '.join(fr.channels)}")
    window = delay_window(options.max_delay_s, options.tau_start_s)
    sols = [_solve(problem, p0, window) for p0 in start_points(fr, window)]
    if not any(_short_period_pair(r) for r in sols):
        sols += [_solve(problem, p0, window) for p0 in start_points(well_excited(fr), window)]
    valid = [r for r in sols if _short_period_pair(r)] or sols
    sol = min(valid, key=lambda r: float(r.cost) if np.all(np.isfinite(r.fun)) else np.inf)
    p = np.asarray(sol.x, dtype=np.float64)
    _check_interior(p[6], window, float(np.sum(sol.fun**2)))
    return _result(problem, p, np.asarray(sol.jac, dtype=np.float64), window, options.noise)


def _short_period_pair(sol: optimize.OptimizeResult) -> bool:
    """The fit's A matrix is a stable short period (det A > 0, trace A < 0, finite)."""
    if not np.all(np.isfinite(sol.fun)):
        return False
    l_alpha, l_q, _, m_alpha, m_q, _ = (float(v) for v in sol.x[:6])
    return l_alpha * m_q - l_q * m_alpha > 0.0 and l_alpha + m_q < 0.0


def _check_interior(tau: float, window: tuple[float, float], cost: float) -> None:
    span = window[1] - window[0]
    if (tau - window[0] < 1e-4 * span and window[0] > 0.0) or window[1] - tau < 1e-4 * span:
        raise IdentificationError(
            f"the match cost J(theta, tau) = {cost:.4g} has no interior minimum in the delay "
            f"window [{window[0]:.4g}, {window[1]:.4g}] s (tau ran to {tau:.4g} s)")


def _result(problem: MatchProblem, p: FloatArray, jac: FloatArray, window: tuple[float, float],
            noise: str) -> MatchResult:
    fr = problem.fr
    g_hat, model, n_lin = problem.corrected(p)
    forced = model * fr.input_f[:, None]
    cross = noise_cross(fr, model, (g_hat - model) * fr.input_f[:, None], n_lin, noise)
    points = residual_covariance(cross, forced, problem.weight)
    if problem.projection is None:
        cov, total_w = sandwich(jac, points), float(np.sum(fr.log_weight))
    else:  # the projected residuals P r: their covariance P S P^T, blockwise
        big = np.kron(np.eye(2 * len(fr.channels)), problem.projection)
        cov = sandwich(jac, big @ points @ big.T)
        total_w = float(np.sum(problem.projection.sum(axis=1) ** 2))  # N h
    r = problem.residuals(p).reshape(2, len(fr.channels), -1)
    channel_cost = np.sum(r**2, axis=(0, 2)) / total_w
    power = np.real(np.einsum("mcc->c", cross)) / cross.shape[0]
    return MatchResult(theta=p[:6].copy(), tau_s=float(p[6]), cov=cov,
                       cost=float(np.sum(channel_cost)), channel_cost=channel_cost,
                       channels=fr.channels, freq_hz=fr.freq_hz, response=g_hat, model=model,
                       noise_power=np.asarray(power, dtype=np.float64), window_s=window,
                       noise_cross=cross)
