"""Short-period LOES and its delay by weighted frequency-response matching (equivalent system).

The LOES of :mod:`groundtune.core.loes` (``theta = [L_alpha, L_q, L_eta, M_alpha, M_q, M_eta]``,
the stick delayed by the equivalent delay ``tau``) has, with ``s = j omega`` and
``D(s) = s^2 - (L_alpha + M_q) s + (L_alpha M_q - L_q M_alpha)``,

    alpha/eta = (L_eta s + L_q M_eta - M_q L_eta) / D(s) e^{-s tau}
    q/eta     = (M_eta s + M_alpha L_eta - L_alpha M_eta) / D(s) e^{-s tau}
    a_z/eta   = (V0 / g) (s alpha/eta - q/eta)       [g/rad]

(the output equation ``alpha_dot - q = (g / V0) Delta a_z`` of :mod:`.loes`). From q and a_z
alone all six parameters are identifiable (a_z fixes the scale of the unmeasured alpha), so no
vane is needed; alpha/eta is an optional third channel.

**Cost** (the truth's, MIL-STD-1797A): over the channels and the excited frequencies,

    J = sum_c sum_k w_k [ (20 log10 |G_hat / G|)^2 + 0.01745 (angle(G_hat / G) [deg])^2 ],

with ``quadrature = "spline"`` the residuals interpolated in ``ln f`` from the
excited frequencies to the truth's own log-spaced grid (:func:`.freqresp.truth_grid_projection`;
the sparse record harmonics at the band's low edge, where the phugoid's influence makes the
LOES misfit change fastest, moved zeta by up to 1.1 % as cells), or (``"cells"``, the
default) with
``w_k`` the point's share of log-frequency (:func:`.freqresp.log_weights`); ``weighting =
"inverse_variance"`` (cells) multiplies ``w_k`` by the bin's inverse variance (normalised
to mean 1 per channel), which trades that definition for efficiency at noise. ``cost``
reports ``J`` per point (like the truth's).

**Transients.** Over a finite record ``Y_c = G_c U + T_c``, with the LOES transient
``T_c = C_c (sI - A)^-1 (x(0) - x(T) e^{-sT})`` from its states at the record's ends. As the
paper's end term does for equation error, ``x(0)`` and ``x(T)`` come from the *measured*
outputs at the ends (``terms = ("ends",)``, the default): q directly, alpha measured or, with
no vane, from a_z through the output equation; with ``phugoid = True`` the end state is
split into the short period's and the phugoid's, whose continuation beyond the record is
added (:func:`.es_transient.end_split`; without it the phugoid's transient moved zeta by -2 %
on a linear sweep; with it the second window of a sign pair continues the first, starting
in its trim and end state, :func:`.es_transient.chained_end_transients`: assumed at rest it
starts in the phugoid the first half excited, and the pair's zeta fell 1.1 % noise-free at
0.1 deg at the paper's gains, continued -0.1 %). Both are off by default: with them the
paper_fr_pair campaign measured 90/100 successes against 96 (before the continuation; at
1 deg the airframe's odd-order response, +0.6 % on zeta, is no longer offset by the
estimator's own -0.6 %; the end split adds +0.25 % of noise-induced bias). Then
``G_hat_c = (Y_c - T_c) / U``, with no free parameter that could absorb model mismatch.
``"tails"`` instead fits the quiet lead and tail in the time domain (the LOES free response
from a state at the end plus a slow polynomial per channel, the phugoid seen over the
window), and adds the slow part's expansion ``p(T)/s + p'(T)/s^2 + p''(T)/s^3`` to the LOES
end term; measured no better on the SITL than ``"ends"``, so not the default. Optional free
terms (fitted linearly for each (theta, tau) on the linearised cost, i.e. variable
projection): ``"loes"`` adds ``(b_0 + b_1 s) / D(s)`` per channel, ``"slowN"`` adds
``b_1 / s + ... + b_N / s^N`` (slow modes seen from the band), each also times ``e^{-sT}`` off the
record harmonics. Measured on the SITL (bench/invariance.py), free terms absorb the LOES
misfit (the cost falls far below the truth's) and bias zeta low, so they are off by default.

**Pooling (sign-alternated pairs).** The SITL airframe's response at the scenarios' 1° stick
has an even-order (quadratic) part ~10 % of the linear one, spread over the whole band; on one
record it moves the fitted zeta by -7 % / +8 % at the paper gains for a +1° / -1° multisine (the
error flips with the stick's sign and grows in proportion to the amplitude). It is the same
for equal and opposite inputs, so :func:`match_loes_pooled` fits the pooled response
``sum_k (Y_k - T_k) conj(U_k) / sum_k |U_k|^2`` of several records (each with its own measured
end transient ``T_k``; :func:`.freqresp.pool_responses`): for a +/- pair of the same maneuver
the even-order part cancels exactly and zeta, omega_n come within 1 % of the linear truth.

**Start.** ``tau`` on a grid over ``[0, max_delay]`` (or around a given start), each with the
linear equation-error fit of theta on the naive responses (alpha/eta synthesised from q and
a_z when no vane is used); the match runs from the best three local minima of that cost over
``tau`` (``J`` is multimodal in ``tau``) and keeps the lowest final cost; ``tau`` stays in
its window. The naive responses at weakly excited frequencies are mostly leakage and
transient; when the best fit is no stable short-period pair (det A <= 0 or trace A >= 0), the
match runs again from the starts of the well-excited points only (input power at least
:data:`_START_POWER_FLOOR` of the largest) and keeps the lowest-cost valid fit (a 5-sine
record on 27 record harmonics: det A < 0 from the first starts, the truth within 1 % from
these).

**Covariance.** Gauss-Newton sandwich on the weighted residuals:
``cov = H^-1 J^T S J H^-1``, ``H = J^T J``, ``J`` the Jacobian of the projected residuals
in (theta, tau) and ``S`` the residuals' noise covariance. A bin's output noise ``N`` is
circular with cross-power ``E[N_c conj(N_d)]``; its relative error ``N_c / (G_c U)`` gives
the log-magnitude and phase residuals (``var(ln |G_hat|) = var(angle) = P_c / (2 |G_c U|^2)``
on the diagonal, and the channels' covariance off it; :func:`_residual_covariance`).

- ``noise = "sensor"``: the sensor noise, carried through the loop: ``N = n + G F``, ``n`` the
  outputs' white sensor noise (from the spectrum above the band), ``F`` the fed-back sensor
  noise that enters with the stick (found from the reported elevator, :mod:`.freqresp`), ``G``
  the matched LOES. Without feedback it is white and independent per channel. Measured at the
  paper's gains on the SITL in calm air (bench/fr_noise.py): sigma / scatter 0.94 (zeta), 1.03
  (omega_n); the white-only model gave 0.64 on zeta (q's noise is 4-6x white below 1 Hz there).
  Gusts are not sensor noise: in turbulence this model is optimistic (sigma / scatter 0.4).
- ``noise = "residual"``: white, per channel, the output-error residual power
  ``sum_k |Y_c - T_c - G_c U|^2 / (2M - p_c)``: counts everything the fit leaves, the LOES
  misfit included (calm air sigma / scatter 2.5-3.2, so conservative there; 0.8-1.3 in
  turbulence, where gust noise dominates the misfit).
- ``noise = "residual_local"``: the residuals' cross-power per bin, averaged over neighbouring
  bins (:func:`.loop_noise.local_residual_cross`): coloured and correlated across channels like
  a gust response (for turbulence; in calm air it counts the misfit as noise, like
  ``"residual"``). Measured in docs/turbulence.md.

A local-polynomial (LPM) noise estimate from the residuals was tried and measured dominated by
the misfit, which is not smooth from bin to bin near the band's bottom (2.4x on zeta).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy import optimize

from groundtune.core.es_transient import (
    chained_end_transients,
    end_transient,
    is_slow,
    transient_basis,
    window_transient,
)
from groundtune.core.freqresp import FrequencyResponses, pool_responses, truth_grid_projection
from groundtune.core.loes import G0_M_S2
from groundtune.core.loop_noise import closed_loop_noise, local_residual_cross
from groundtune.errors import IdentificationError

__all__ = [
    "PHASE_WEIGHT",
    "WEIGHTINGS",
    "NOISE_MODELS",
    "MatchOptions",
    "MatchResult",
    "loes_responses",
    "match_loes",
    "match_loes_pooled",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

PHASE_WEIGHT = 0.01745  # MIL-STD-1797A: 1 deg^2 of phase weighs 0.01745 dB^2
WEIGHTINGS: tuple[str, ...] = ("log_grid", "inverse_variance")
NOISE_MODELS: tuple[str, ...] = ("residual", "sensor", "residual_local")
QUADRATURES: tuple[str, ...] = ("cells", "spline")
_DB_PER_NEPER = 20.0 / np.log(10.0)
_DEG_PER_RAD = 180.0 / np.pi
_TAU_GRID_STEP_S = 0.004
_STARTS = 3  # local minima of the start cost over tau from which the match is run
_START_POWER_FLOOR = 0.05  # the well-excited points' input power, relative to the largest


@dataclass(frozen=True)
class MatchOptions:
    """Settings of :func:`match_loes`.

    Attributes
    ----------
    max_delay_s : the delay search window is ``[0, max_delay_s]``.
    tau_start_s : start the delay there (window ``+-0.1 s`` around it, inside ``[0, max]``);
        None: a grid over the whole window.
    weighting : ``"log_grid"`` (the truth's cost) or ``"inverse_variance"``.
    noise : ``"residual"`` or ``"sensor"`` (see the module docstring).
    transient : model the record's transients (see the module docstring); False gives the
        naive ratio ``Y / U`` (a diagnostic).
    terms : the transient terms: ``"ends"`` (measured end states), ``"loes"``, ``"slowN"``.
    quadrature : how the cost over the excited frequencies approximates the truth's log grid:
        ``"cells"`` (each point weighted by its share of log-frequency) or ``"spline"`` (the
        residuals interpolated to the truth's grid, :func:`.freqresp.truth_grid_projection`;
        with ``"inverse_variance"`` weighting the cells are used).
    phugoid : the end transient includes the phugoid's continuation beyond the record
        (:func:`.es_transient.end_split`). ``quadrature="spline", phugoid=True`` make the
        noise-free identifier agree with the truth within 0.5 % over every maneuver of
        bench/invariance.py in the linear range; not the defaults yet (see the module
        docstring).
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


def loes_responses(theta: FloatArray, tau_s: float, s: ComplexArray, v0_m_s: float,
                   channels: tuple[str, ...]) -> ComplexArray:
    """(M, C) LOES frequency responses of the channels to the stick (module docstring)."""
    la, lq, le, ma, mq, me = (float(v) for v in theta)
    den = s * s - (la + mq) * s + (la * mq - lq * ma)
    g_alpha = (le * s + (lq * me - mq * le)) / den
    g_q = (me * s + (ma * le - la * me)) / den
    table = {"alpha": g_alpha, "q": g_q, "az": (v0_m_s / G0_M_S2) * (s * g_alpha - g_q)}
    delay = np.exp(-s * tau_s)
    return np.asarray(np.column_stack([table[c] * delay for c in channels]), dtype=np.complex128)


@dataclass(frozen=True)
class _Problem:
    """The data of one match and the residuals of (theta, tau)."""

    fr: FrequencyResponses
    weight: FloatArray  # (M, C) cost weight of each point
    transient: bool
    terms: tuple[str, ...] = ("ends",)
    pooled: tuple[FrequencyResponses, ...] = ()  # the records behind a pooled ``fr``
    projection: FloatArray | None = None  # (N, M) spline quadrature; None: weighted cells
    phugoid: bool = True  # the end transient holds the phugoid's continuation

    def end_terms(self, theta: FloatArray) -> ComplexArray:
        """(M, C) the LOES end transient of ``fr`` (pooled like the outputs when pooled)."""
        if not self.pooled:
            return end_transient(theta, self.fr, self.phugoid)
        ends = chained_end_transients(theta, self.pooled, self.phugoid)
        total = sum(t * np.conj(r.input_f)[:, None] for t, r in zip(ends, self.pooled,
                                                                    strict=True))
        return np.asarray(total / self.fr.input_f[:, None], dtype=np.complex128)

    @property
    def s(self) -> ComplexArray:
        return np.asarray(1j * self.fr.omega, dtype=np.complex128)

    def corrected(self, p: FloatArray) -> tuple[ComplexArray, ComplexArray, int]:
        """(G_hat, G, transient parameters per channel) at p = [theta, tau]."""
        fr, s = self.fr, self.s
        model = loes_responses(p[:6], float(p[6]), s, fr.v0_m_s, fr.channels)
        if not self.transient:
            return fr.response, model, 0
        if "tails" in self.terms:
            windows = window_transient(p[:6], fr, float(p[6]))
            ends = windows if windows is not None else end_transient(p[:6], fr, self.phugoid)
            if len(self.terms) == 1:
                return (fr.output_f - ends) / fr.input_f[:, None], model, 0
            fr = replace(fr, output_f=fr.output_f - ends)
        elif "ends" in self.terms:
            ends = self.end_terms(p[:6])
            if self.terms == ("ends",):
                return (fr.output_f - ends) / fr.input_f[:, None], model, 0
            fr = replace(fr, output_f=fr.output_f - ends)
        basis = transient_basis(p[:6], s, fr.duration_s, fr.on_record_harmonics,
                                 self.terms)
        g_hat = np.empty_like(model)
        for c in range(len(fr.channels)):
            forced = model[:, c] * fr.input_f
            g_hat[:, c] = (fr.output_f[:, c] - basis @ self._coefficients(
                basis, forced, fr.output_f[:, c], self.weight[:, c])) / fr.input_f
        return g_hat, model, basis.shape[1]

    @staticmethod
    def _coefficients(basis: ComplexArray, forced: ComplexArray, y: ComplexArray,
                      weight: FloatArray) -> FloatArray:
        """Real transient coefficients minimising the linearised weighted log cost."""
        rel = basis / forced[:, None]
        target = (y - forced) / forced
        root = np.sqrt(weight)[:, None]
        a = np.vstack([_DB_PER_NEPER * root * rel.real,
                       np.sqrt(PHASE_WEIGHT) * _DEG_PER_RAD * root * rel.imag])
        b = np.concatenate([_DB_PER_NEPER * root[:, 0] * target.real,
                            np.sqrt(PHASE_WEIGHT) * _DEG_PER_RAD * root[:, 0] * target.imag])
        scale = np.linalg.norm(a, axis=0)
        scale[scale == 0.0] = 1.0
        sol = np.linalg.lstsq(a / scale, b, rcond=1e-10)[0]
        return np.asarray(sol / scale, dtype=np.float64)

    def residuals(self, p: FloatArray) -> FloatArray:
        """Weighted [dB; sqrt(0.01745) deg] residuals of every channel and point."""
        g_hat, model, _ = self.corrected(p)
        log_ratio = np.log(g_hat / model)
        root = np.sqrt(self.weight)
        db = _DB_PER_NEPER * log_ratio.real * root
        ph = np.sqrt(PHASE_WEIGHT) * _DEG_PER_RAD * np.angle(g_hat / model) * root
        if self.projection is not None:
            db, ph = self.projection @ db, self.projection @ ph
        return np.asarray(np.concatenate([db.T.ravel(), ph.T.ravel()]), dtype=np.float64)


def _weights(fr: FrequencyResponses, weighting: str) -> FloatArray:
    base = np.repeat(fr.log_weight[:, None], len(fr.channels), axis=1)
    if weighting == "log_grid":
        return np.asarray(base, dtype=np.float64)
    rel_var = fr.variance / np.maximum(np.abs(fr.response) ** 2, 1e-300)
    inv = 1.0 / np.maximum(rel_var, 1e-300)
    return np.asarray(base * inv / np.mean(inv, axis=0), dtype=np.float64)


def _equation_error_start(fr: FrequencyResponses, tau_s: float) -> tuple[FloatArray, float]:
    """theta by linear equation error on the naive responses at ``tau_s``, and its cost."""
    s = 1j * fr.omega
    g = {c: fr.response[:, i] for i, c in enumerate(fr.channels)}
    if "alpha" in g:
        g_alpha = g["alpha"]
    elif "az" in g:
        g_alpha = (g["q"] + (G0_M_S2 / fr.v0_m_s) * g["az"]) / s
    else:
        raise IdentificationError("the match needs a_z or alpha beside q (channels given: "
                                  f"{', '.join(fr.channels)})")
    x = np.column_stack([g_alpha, g["q"], np.exp(-s * tau_s)])
    w = np.sqrt(fr.log_weight)[:, None]
    theta, cost = [], 0.0
    for z in (s * g_alpha, s * g["q"]):
        scale = w[:, 0] / np.abs(z)
        a = np.vstack([(x * scale[:, None]).real, (x * scale[:, None]).imag])
        b = np.concatenate([(z * scale).real, (z * scale).imag])
        sol, *_ = np.linalg.lstsq(a, b, rcond=None)
        theta.extend(sol)
        cost += float(np.sum((a @ sol - b) ** 2))
    return np.asarray(theta, dtype=np.float64), cost


def _window(options: MatchOptions) -> tuple[float, float]:
    if options.tau_start_s is None:
        return 0.0, options.max_delay_s
    lo = max(0.0, options.tau_start_s - 0.1)
    return lo, min(options.max_delay_s, max(options.tau_start_s + 0.1, lo + 0.02))


def _starts(fr: FrequencyResponses, window: tuple[float, float]) -> list[FloatArray]:
    """The best :data:`_STARTS` local minima over tau of the equation-error start's cost."""
    taus = np.arange(window[0], window[1] + 1e-12, _TAU_GRID_STEP_S)
    fits = [_equation_error_start(fr, float(t)) for t in taus]
    cost = np.array([c for _, c in fits])
    lower_left = np.concatenate([[True], cost[1:] <= cost[:-1]])
    lower_right = np.concatenate([cost[:-1] <= cost[1:], [True]])
    local = [int(i) for i in np.nonzero(lower_left & lower_right)[0]]
    best = sorted(local, key=lambda i: cost[i])[:_STARTS]
    return [np.concatenate([fits[i][0], [taus[i]]]) for i in best]


def _solve(problem: _Problem, p0: FloatArray, window: tuple[float, float]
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
             pooled: tuple[FrequencyResponses, ...]) -> _Problem:
    if options.quadrature == "cells" or options.weighting != "log_grid":
        return _Problem(fr, _weights(fr, options.weighting), options.transient, options.terms,
                        pooled, phugoid=options.phugoid)
    if fr.band_hz is None:
        raise IdentificationError("the spline quadrature needs the record's band (band_hz)")
    return _Problem(fr, np.ones((fr.freq_hz.size, len(fr.channels))), options.transient,
                    options.terms, pooled, truth_grid_projection(fr.freq_hz, fr.band_hz),
                    options.phugoid)


def _match(problem: _Problem, options: MatchOptions) -> MatchResult:
    fr = problem.fr
    if "q" not in fr.channels:
        raise IdentificationError(f"the match needs q; channels given: {', '.join(fr.channels)}")
    window = _window(options)
    sols = [_solve(problem, p0, window) for p0 in _starts(fr, window)]
    if not any(_short_period_pair(r) for r in sols):
        sols += [_solve(problem, p0, window) for p0 in _starts(_well_excited(fr), window)]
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


def _well_excited(fr: FrequencyResponses) -> FrequencyResponses:
    """``fr`` at the points whose input power is at least :data:`_START_POWER_FLOOR` of the
    largest (for the starts only: the fields they read); ``fr`` itself when fewer than six."""
    power = np.abs(fr.input_f) ** 2
    keep = power >= _START_POWER_FLOOR * float(np.max(power))
    if np.count_nonzero(keep) < 6 or np.all(keep):
        return fr
    return replace(fr, freq_hz=fr.freq_hz[keep], input_f=fr.input_f[keep],
                   output_f=fr.output_f[keep], response=fr.response[keep],
                   log_weight=fr.log_weight[keep])


def _check_interior(tau: float, window: tuple[float, float], cost: float) -> None:
    span = window[1] - window[0]
    if (tau - window[0] < 1e-4 * span and window[0] > 0.0) or window[1] - tau < 1e-4 * span:
        raise IdentificationError(
            f"the match cost J(theta, tau) = {cost:.4g} has no interior minimum in the delay "
            f"window [{window[0]:.4g}, {window[1]:.4g}] s (tau ran to {tau:.4g} s)")


def _result(problem: _Problem, p: FloatArray, jac: FloatArray, window: tuple[float, float],
            noise: str) -> MatchResult:
    fr = problem.fr
    g_hat, model, n_lin = problem.corrected(p)
    forced = model * fr.input_f[:, None]
    cross = _noise_cross(fr, model, (g_hat - model) * fr.input_f[:, None], n_lin, noise)
    points = _residual_covariance(cross, forced, problem.weight)
    if problem.projection is None:
        cov, total_w = _sandwich(jac, points), float(np.sum(fr.log_weight))
    else:  # the projected residuals P r: their covariance P S P^T, blockwise
        big = np.kron(np.eye(2 * len(fr.channels)), problem.projection)
        cov = _sandwich(jac, big @ points @ big.T)
        total_w = float(np.sum(problem.projection.sum(axis=1) ** 2))  # N h
    r = problem.residuals(p).reshape(2, len(fr.channels), -1)
    channel_cost = np.sum(r**2, axis=(0, 2)) / total_w
    power = np.real(np.einsum("mcc->c", cross)) / cross.shape[0]
    return MatchResult(theta=p[:6].copy(), tau_s=float(p[6]), cov=cov,
                       cost=float(np.sum(channel_cost)), channel_cost=channel_cost,
                       channels=fr.channels, freq_hz=fr.freq_hz, response=g_hat, model=model,
                       noise_power=np.asarray(power, dtype=np.float64), window_s=window,
                       noise_cross=cross)


def _noise_cross(fr: FrequencyResponses, model: ComplexArray, resid: ComplexArray, n_lin: int,
                 noise: str) -> ComplexArray:
    """(M, C, C) noise cross-power ``E[N_c conj(N_d)]`` of the output transforms per bin.

    ``"sensor"``: ``N = n + G F`` (module docstring), ``G`` the matched LOES; ``"residual"``:
    white, independent channels of the residuals' power; ``"residual_local"``: the residuals'
    local cross-power per bin.
    """
    m, c = resid.shape
    if noise == "residual_local":
        return local_residual_cross(resid, 7.0 + n_lin * c)
    if noise == "residual":
        dof = max(2 * m - n_lin - 7.0 / c, 1.0)
        power = np.sum(np.abs(resid) ** 2, axis=0) / dof
        return np.asarray(np.repeat(np.diag(power).astype(np.complex128)[None], m, axis=0))
    cross = fr.feedback_cross if fr.feedback_cross.size == c else np.zeros(c)
    return closed_loop_noise(fr.noise_power, fr.feedback_power, cross, model)


def _residual_covariance(cross: ComplexArray, forced: ComplexArray, weight: FloatArray
                         ) -> FloatArray:
    """Covariance of the weighted [dB; phase] residual vector from the bins' noise cross-power.

    The relative error ``e_c = N_c / (G_c U)`` of a bin is circular: its real (log-magnitude)
    and imaginary (phase) parts have ``cov(Re e_c, Re e_d) = cov(Im e_c, Im e_d) = Re x / 2``
    and ``cov(Re e_c, Im e_d) = -Im x / 2``, ``x = E[e_c conj(e_d)]``; bins are independent.
    """
    m, c = forced.shape
    rel = cross / (forced[:, :, None] * np.conj(forced[:, None, :]))
    root = np.sqrt(weight)
    scale = np.concatenate([_DB_PER_NEPER * root, np.sqrt(PHASE_WEIGHT) * _DEG_PER_RAD * root],
                           axis=1)  # (M, 2C): [dB channels, phase channels]
    half = 0.5 * rel
    block = np.block([[half.real, -half.imag], [half.imag, half.real]])  # (M, 2C, 2C)
    block = block * scale[:, :, None] * scale[:, None, :]
    full = np.zeros((2 * c * m, 2 * c * m))
    rows = (np.arange(2 * c)[None, :] * m + np.arange(m)[:, None])  # (M, 2C) residual index
    full[rows[:, :, None], rows[:, None, :]] = block
    return full


def _sandwich(jac: FloatArray, var: FloatArray) -> FloatArray:
    """``H^-1 J^T S J H^-1`` with ``H = J^T J`` and ``S`` the residuals' covariance."""
    h_inv = np.linalg.pinv(jac.T @ jac, rcond=1e-13)
    middle = jac.T @ var @ jac
    cov = h_inv @ middle @ h_inv
    return np.asarray(0.5 * (cov + cov.T), dtype=np.float64)
