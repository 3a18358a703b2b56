"""The residuals of the equivalent-system match (:mod:`.es_match`): model, correction, cost.

The LOES of :mod:`groundtune.core.loes` (``theta = [L_alpha, L_q, L_eta, M_alpha, M_q, M_eta]``,
the stick delayed by the equivalent delay ``tau``) has, with ``s = j omega`` and
``D(s) = s^2 - (L_alpha + M_q) s + (L_alpha M_q - L_q M_alpha)``,

    alpha/eta = (L_eta s + L_q M_eta - M_q L_eta) / D(s) e^{-s tau}
    q/eta     = (M_eta s + M_alpha L_eta - L_alpha M_eta) / D(s) e^{-s tau}
    a_z/eta   = (V0 / g) (s alpha/eta - q/eta)       [g/rad]

(the output equation ``alpha_dot - q = (g / V0) Delta a_z`` of :mod:`.loes`;
:func:`loes_responses`).

**Cost** (the truth's, MIL-STD-1797A): over the channels and the excited frequencies,

    J = sum_c sum_k w_k [ (20 log10 |G_hat / G|)^2 + 0.01745 (angle(G_hat / G) [deg])^2 ],

with ``quadrature = "spline"`` the residuals interpolated in ``ln f`` from the
excited frequencies to the truth's own log-spaced grid (:func:`.fr_grid.truth_grid_projection`;
the sparse record harmonics at the band's low edge, where the phugoid's influence makes the
LOES misfit change fastest, moved zeta by up to 1.1 % as cells), or (``"cells"``, the
default) with
``w_k`` the point's share of log-frequency (:func:`.fr_grid.log_weights`); ``weighting =
"inverse_variance"`` (cells) multiplies ``w_k`` by the bin's inverse variance (normalised
to mean 1 per channel), which trades that definition for efficiency at noise
(:func:`cost_weights`). ``cost`` reports ``J`` per point (like the truth's).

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
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from groundtune.core.es_transient import (
    chained_end_transients,
    end_transient,
    transient_basis,
    window_transient,
)
from groundtune.core.freqresp import FrequencyResponses
from groundtune.core.loes import G0_M_S2, loes_polynomials

__all__ = [
    "PHASE_WEIGHT",
    "DB_PER_NEPER",
    "DEG_PER_RAD",
    "MatchProblem",
    "cost_weights",
    "loes_responses",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

PHASE_WEIGHT = 0.01745  # MIL-STD-1797A: 1 deg^2 of phase weighs 0.01745 dB^2
DB_PER_NEPER = 20.0 / np.log(10.0)
DEG_PER_RAD = 180.0 / np.pi


def loes_responses(theta: FloatArray, tau_s: float, s: ComplexArray, v0_m_s: float,
                   channels: tuple[str, ...]) -> ComplexArray:
    """(M, C) LOES frequency responses of the channels to the stick (module docstring)."""
    n_alpha, n_q, den = loes_polynomials(theta, s)
    g_alpha = n_alpha / den
    g_q = n_q / den
    table = {"alpha": g_alpha, "q": g_q, "az": (v0_m_s / G0_M_S2) * (s * g_alpha - g_q)}
    delay = np.exp(-s * tau_s)
    return np.asarray(np.column_stack([table[c] * delay for c in channels]), dtype=np.complex128)


@dataclass(frozen=True)
class MatchProblem:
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
        a = np.vstack([DB_PER_NEPER * root * rel.real,
                       np.sqrt(PHASE_WEIGHT) * DEG_PER_RAD * root * rel.imag])
        b = np.concatenate([DB_PER_NEPER * root[:, 0] * target.real,
                            np.sqrt(PHASE_WEIGHT) * DEG_PER_RAD * root[:, 0] * target.imag])
        scale = np.linalg.norm(a, axis=0)
        scale[scale == 0.0] = 1.0
        sol = np.linalg.lstsq(a / scale, b, rcond=1e-10)[0]
        return np.asarray(sol / scale, dtype=np.float64)

    def residuals(self, p: FloatArray) -> FloatArray:
        """Weighted [dB; sqrt(0.01745) deg] residuals of every channel and point."""
        g_hat, model, _ = self.corrected(p)
        log_ratio = np.log(g_hat / model)
        root = np.sqrt(self.weight)
        db = DB_PER_NEPER * log_ratio.real * root
        ph = np.sqrt(PHASE_WEIGHT) * DEG_PER_RAD * np.angle(g_hat / model) * root
        if self.projection is not None:
            db, ph = self.projection @ db, self.projection @ ph
        return np.asarray(np.concatenate([db.T.ravel(), ph.T.ravel()]), dtype=np.float64)


def cost_weights(fr: FrequencyResponses, weighting: str) -> FloatArray:
    """(M, C) cost weight of each point: its log-frequency share, times the normalised inverse
    variance for ``"inverse_variance"`` (module docstring)."""
    base = np.repeat(fr.log_weight[:, None], len(fr.channels), axis=1)
    if weighting == "log_grid":
        return np.asarray(base, dtype=np.float64)
    rel_var = fr.variance / np.maximum(np.abs(fr.response) ** 2, 1e-300)
    inv = 1.0 / np.maximum(rel_var, 1e-300)
    return np.asarray(base * inv / np.mean(inv, axis=0), dtype=np.float64)
