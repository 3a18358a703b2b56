"""Frequency responses of the short-period outputs to the stick, on the raw sample times.

The outputs ``y_c`` (q [rad/s], a_z [g], and alpha [rad] when a vane exists) are referenced to
the measured stick ``eta`` [rad]: at each frequency of the grid the finite Fourier transforms

    Y_c(omega) = integral_0^T y_c(t) exp(-j omega t) dt,   U(omega) = same for eta,

give the input-referenced response ``G_c = Y_c / U``. Sensor noise and gusts uncorrelated with
the stick average out of ``Y_c / U`` instead of entering as regressors, so they do not bias it.

Its parts: :mod:`.fr_samples` (a signal's samples at their own times, their transform without
resampling, trim and end values), :mod:`.fr_grid` (the excited frequencies and the
log-frequency quadrature of the truth's grid); this module builds :class:`FrequencyResponses`
from them (:func:`frequency_responses`) and pools records (:func:`pool_responses`). The parts'
public names are re-exported here.

**The finite record.** Over a record that does not hold whole periods in steady state the ratio
is not yet the frequency response: ``Y_c = G_c U + T_c`` with the transient ``T_c`` of the
states at both ends (``C (sI - A)^-1 (x(0) - x(T) exp(-sT))``), and the slow phugoid adds its
own. :mod:`.es_match` models ``T_c`` while it fits the LOES; this module only supplies the
transforms, the naive ratio (a diagnostic) and the noise.

**Variance convention.** White sensor noise of variance ``sigma_c^2`` per sample gives the
bin noise power ``E|N_c(omega)|^2 = sigma_c^2 sum_n w_n^2`` (circular at omega != 0) and
``var(G_c) = E|N_c|^2 / |U|^2``. ``sigma_c`` comes from the signal's spectrum above half the
Nyquist frequency of its median step (:func:`groundtune.core.fourier.white_noise_sigma`:
valid for noise that is white at the sample rate); :mod:`.es_match` can use the fit residuals
instead. The Monte Carlo runs of ``tests/unit/test_es_match.py`` (coverage) and
``tests/unit/test_fr_noise.py`` (closed loop) check this noise through the match.

**Closed loop.** A SAS that feeds the measured states back, ``delta = eta + sum_j c_j x_j^m``,
injects their sensor noise where the stick enters: the output noise referenced to the stick is
``N = n + G F`` with ``F = sum_j c_j n_j`` and ``G`` the closed loop per unit stick, so inside
the band it is coloured (on q 4-6x the white power below 1 Hz at the paper's gains, measured)
and correlated across the channels. The feedback is found from the data
(:func:`.loop_noise.feedback_coefficients`: the reported elevator regressed on the stick and
the measured alpha and q); ``feedback_power = sum_j c_j^2 P_j`` and ``feedback_cross_c =
c_c P_c`` for an output that is itself fed back, each ``P_j`` the white per-bin power of
sensor ``j``.
:mod:`.es_match` carries them through the matched LOES.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from groundtune.core.fr_grid import (
    TRUTH_POINTS,
    excitation_grid,
    log_weights,
    truth_grid_projection,
)
from groundtune.core.fr_samples import (
    QUIET_FRACTION,
    TRIM_SPAN_S,
    Samples,
    end_fit,
    end_value,
    noise_sigma,
    nonuniform_transform,
    pitch_change,
    quiet_samples,
    start_value,
    stick_activity,
    trapezoid_weights,
)
from groundtune.core.loop_noise import feedback_coefficients
from groundtune.errors import DataError

__all__ = [
    "TRIM_SPAN_S",
    "TRUTH_POINTS",
    "QUIET_FRACTION",
    "OUTPUT_CHANNELS",
    "Samples",
    "FrequencyResponses",
    "nonuniform_transform",
    "trapezoid_weights",
    "log_weights",
    "truth_grid_projection",
    "excitation_grid",
    "frequency_responses",
    "pool_responses",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

OUTPUT_CHANNELS: tuple[str, ...] = ("q", "az", "alpha")


@dataclass(frozen=True)
class FrequencyResponses:
    """Transforms of stick and outputs on the grid, the naive ratios and their noise.

    Attributes
    ----------
    freq_hz : (M,) grid [Hz].
    duration_s : T, the span of the stick record [s] (time origin: its first sample).
    on_record_harmonics : True when the grid is ``k / T`` (then ``exp(-j omega T) = 1``).
    channels : output names, a subset of :data:`OUTPUT_CHANNELS` in that order.
    input_f : (M,) stick transform U [rad s].
    output_f : (M, C) output transforms Y_c.
    response : (M, C) naive ratio Y_c / U (transient included).
    noise_power : (C,) per-bin white-noise power E|N_c|^2 of the output transforms.
    noise_sigma : (C,) the per-sample white-noise sigma it comes from.
    log_weight : (M,) share of log-frequency of each point (sums to ln(f_M / f_1)).
    v0_m_s : trim airspeed [m/s] (the a_z output equation needs it).
    start_values, end_values : (C,) each output at the record's start (0: the start value is
        the trim) and end (quadratic fit over the last :data:`TRIM_SPAN_S`), trim removed.
    stick_end : the stick at the end (same fit), trim removed [rad].
    stick_active_s : (first, last) time from ``t_0`` at which the stick leaves its start
        value and last differs from its end value (by more than :data:`QUIET_FRACTION` of
        its peak excursion): the record's quiet lead and tail lie outside [s].
    quiet : per channel, ``(t - t_0, value - trim)`` of the samples in the quiet lead and tail.
    feedback_power : per-bin power ``E|F|^2`` of the fed-back sensor noise ``F`` (module
        docstring, closed loop); 0 when no feedback was found.
    feedback_cross : (C,) ``E[N_c conj(F)]``, the output noise shared with ``F`` (a fed-back
        sensor that is also an output channel); zeros(0) means none.
    feedback : the feedback found, ``(state, coefficient)`` (:mod:`.loop_noise`).
    band_hz : the band the grid was built for (None: unknown, e.g. a hand-made record).
    q_end_rate : dq/dt at the record's end (the same fit as ``end_values``) [rad/s^2], and
    pitch_end : ``integral_0^T (q - trim) dt``, the pitch attitude change over the record [rad]
        (the phugoid's end state, :mod:`.es_transient`); None without a q channel.
    trim_values : (C,) the trim removed from each output; stick_trim : the stick's [rad].
    continues : the record starts where the previous record of a pool ends (its first sample
        is that record's last, e.g. the second window of a sign pair) and is referenced to
        that record's trim: its start state is the previous record's end state
        (:func:`.es_transient.end_transient`), not rest.
    """

    freq_hz: FloatArray
    duration_s: float
    on_record_harmonics: bool
    channels: tuple[str, ...]
    input_f: ComplexArray
    output_f: ComplexArray
    response: ComplexArray
    noise_power: FloatArray
    noise_sigma: FloatArray
    log_weight: FloatArray
    v0_m_s: float
    start_values: FloatArray
    end_values: FloatArray
    stick_end: float
    stick_active_s: tuple[float, float]
    quiet: tuple[tuple[FloatArray, FloatArray], ...]
    feedback_power: float = 0.0
    feedback_cross: FloatArray = field(default_factory=lambda: np.zeros(0))
    feedback: tuple[tuple[str, float], ...] = ()
    band_hz: tuple[float, float] | None = None
    q_end_rate: float | None = None
    pitch_end: float | None = None
    trim_values: FloatArray = field(default_factory=lambda: np.zeros(0))
    stick_trim: float = 0.0
    continues: bool = False

    @property
    def omega(self) -> FloatArray:
        """Angular frequencies [rad/s]."""
        return np.asarray(2.0 * np.pi * self.freq_hz, dtype=np.float64)

    @property
    def variance(self) -> FloatArray:
        """(M, C) variance E|G_hat - G|^2 of the ratios from the white sensor noise."""
        return np.asarray(self.noise_power[None, :] / np.abs(self.input_f[:, None]) ** 2)


def frequency_responses(
    stick: Samples,
    outputs: Mapping[str, Samples],
    band_hz: tuple[float, float],
    v0_m_s: float,
    excited_hz: tuple[float, ...] | None = None,
    grid_hz: FloatArray | None = None,
    elevator: Samples | None = None,
    fed_back: Mapping[str, Samples] | None = None,
    continues: FrequencyResponses | None = None,
    noise_var: Mapping[str, float] | None = None,
) -> FrequencyResponses:
    """Transforms, naive ratios and noise of the outputs referenced to the stick.

    Parameters
    ----------
    stick : the measured stick eta [rad] at its own times.
    outputs : ``{"q": ..., "az": ..., "alpha": ...}`` (any subset with q or a_z), each at its
        own times; ``az`` in g (body z, down positive).
    band_hz : (f_min, f_max) [Hz].
    v0_m_s : trim airspeed [m/s].
    excited_hz : the excitation's frequencies (a multisine's harmonics) or None (:mod:`.fr_grid`).
        The Nyquist check applies to the grid's top.
    grid_hz : use exactly this grid instead (the grid of another record of a pool).
    elevator, fed_back : the reported elevator and the measured states a SAS may feed back
        (``{"alpha": ..., "q": ...}``) on the stick's times, for the closed-loop noise (module
        docstring); None: the output noise is taken as white.
    continues : the previous record of a pool when this one starts at its last sample: this
        one is then referenced to that record's trim and marked ``continues`` (its start is
        not at rest; :attr:`FrequencyResponses.continues`).
    noise_var : the white-noise variance of an output or fed-back state (``"q"``, ``"az"``,
        ``"alpha"``) as it enters its samples' times, when those samples were interpolated
        from others (:attr:`.record.ShortPeriodRecord.noise_var`: the raw samples' in-band
        density). A signal not in it: its sigma from its own spectrum (:func:`noise_sigma`),
        which reads an interpolation's smoothing as missing noise (10-Hz streams on a 50-Hz
        grid: about a tenth of the scatter, issue 15).

    Raises
    ------
    DataError
        Unknown channel, too few frequencies, a frequency above Nyquist, no stick power.
    """
    unknown = [c for c in outputs if c not in OUTPUT_CHANNELS]
    if unknown or not outputs:
        raise DataError(f"output channels {unknown or '(none)'}; valid: "
                        f"{', '.join(OUTPUT_CHANNELS)}")
    channels = tuple(c for c in OUTPUT_CHANNELS if c in outputs)
    t0 = float(stick.t_s[0])
    duration = float(stick.t_s[-1] - t0)
    if grid_hz is None:
        freq, on_harmonics = excitation_grid(duration, band_hz, excited_hz)
    else:
        freq = np.asarray(grid_hz, dtype=np.float64)
        on_harmonics = bool(np.allclose(freq * duration, np.round(freq * duration), atol=1e-6))
    for name, s in (("eta", stick), *outputs.items()):
        nyquist = 0.5 / float(np.median(np.diff(s.t_s)))
        if freq[-1] > nyquist:
            raise DataError(f"band top {freq[-1]:.4g} Hz is above the Nyquist frequency "
                            f"{nyquist:.4g} Hz of signal {name}")
    if continues is not None and continues.channels != channels:
        raise DataError("a continuing record needs the channels of the record it continues")
    trim = ({c: float(continues.trim_values[i]) for i, c in enumerate(channels)}
            if continues is not None else {c: start_value(outputs[c]) for c in channels})
    stick_trim = continues.stick_trim if continues is not None else start_value(stick)
    active = stick_activity(stick, t0)
    u = nonuniform_transform(stick.t_s, stick.values - stick_trim, freq, t0)
    if not np.all(np.abs(u) > 0.0):
        raise DataError("the stick has no power at some excited frequency: no excitation")
    y = np.column_stack([
        nonuniform_transform(outputs[c].t_s, outputs[c].values - trim[c], freq, t0)
        for c in channels])
    known = noise_var or {}
    sigma = np.array([_sigma(c, outputs[c], known) for c in channels])
    power = np.array([sigma[i] ** 2 * float(np.sum(trapezoid_weights(outputs[c].t_s) ** 2))
                      for i, c in enumerate(channels)])
    loop = _feedback(stick, elevator, fed_back) if elevator and fed_back else {}
    loop_power = {j: _sigma(j, fed_back[j], known) ** 2 * float(np.sum(trapezoid_weights(
        fed_back[j].t_s) ** 2)) for j in loop} if fed_back else {}
    return FrequencyResponses(
        feedback_power=float(sum(c * c * loop_power[j] for j, c in loop.items())),
        feedback_cross=np.array([loop.get(c, 0.0) * loop_power.get(c, 0.0) for c in channels]),
        feedback=tuple(loop.items()),
        freq_hz=freq, duration_s=duration, on_record_harmonics=on_harmonics, channels=channels,
        input_f=u, output_f=y, response=np.asarray(y / u[:, None], dtype=np.complex128),
        noise_power=power, noise_sigma=sigma, log_weight=log_weights(freq, band_hz),
        v0_m_s=float(v0_m_s),
        stick_active_s=active,
        quiet=tuple(quiet_samples(outputs[c], trim[c], t0, active) for c in channels),
        start_values=(continues.end_values.copy() if continues is not None
                      else np.zeros(len(channels))),
        end_values=np.array([end_value(outputs[c]) - trim[c] for c in channels]),
        stick_end=end_value(stick) - stick_trim,
        trim_values=np.array([trim[c] for c in channels]), stick_trim=stick_trim,
        continues=continues is not None,
        band_hz=(float(band_hz[0]), float(band_hz[1])),
        q_end_rate=end_fit(outputs["q"])[1] if "q" in outputs else None,
        pitch_end=(pitch_change(outputs["q"], trim["q"], t0, t0 + duration)
                   if "q" in outputs else None))


def _sigma(name: str, s: Samples, known: Mapping[str, float]) -> float:
    """The white-noise sigma of signal ``name``: given, or from its own spectrum."""
    if name in known:
        return float(np.sqrt(known[name]))
    return noise_sigma(s)


def _feedback(stick: Samples, elevator: Samples, states: Mapping[str, Samples]
              ) -> dict[str, float]:
    """:func:`.loop_noise.feedback_coefficients` when every signal is on the stick's times."""
    t = stick.t_s
    names = [j for j in ("alpha", "q") if j in states]
    if any(s.t_s.shape != t.shape or not np.allclose(s.t_s, t)
           for s in (elevator, *(states[j] for j in names))):
        return {}
    return feedback_coefficients(stick.values, elevator.values,
                                 {j: states[j].values for j in names})


def pool_responses(records: tuple[FrequencyResponses, ...]) -> FrequencyResponses:
    """One equivalent record from several on the same grid (see :mod:`.es_match`, pooling).

    ``U_eff = sqrt(sum_k |U_k|^2)`` (real), ``Y_eff = sum_k Y_k conj(U_k) / U_eff``: the ratio
    ``Y_eff / U_eff`` is the pooled (H1) estimate ``sum_k Y_k conj(U_k) / sum_k |U_k|^2``, and
    white noise of equal power in every record keeps its power ``P`` in ``Y_eff``. For a pair
    of records whose stick inputs are equal and opposite the output's even-order (quadratic)
    part, the same in both, cancels exactly. The end values, quiet windows and activity of the
    first record are kept (the match computes each record's own transient). One record:
    returned as it is.
    """
    first = records[0]
    if len(records) == 1:
        return first
    for r in records[1:]:
        if r.channels != first.channels or not np.array_equal(r.freq_hz, first.freq_hz):
            raise DataError("pooled records need the same channels and frequency grid "
                            f"(got {r.channels} on {r.freq_hz.size} points, {first.channels} "
                            f"on {first.freq_hz.size})")
    u_eff = np.sqrt(sum(np.abs(r.input_f) ** 2 for r in records))
    y_eff = sum(r.output_f * np.conj(r.input_f)[:, None] for r in records) / u_eff[:, None]
    return replace(first, input_f=np.asarray(u_eff, dtype=np.complex128),
                   output_f=np.asarray(y_eff, dtype=np.complex128),
                   response=np.asarray(y_eff / u_eff[:, None], dtype=np.complex128),
                   noise_power=np.mean([r.noise_power for r in records], axis=0),
                   feedback_power=float(np.mean([r.feedback_power for r in records])),
                   feedback_cross=np.mean([r.feedback_cross for r in records], axis=0),
                   noise_sigma=np.sqrt(np.mean([r.noise_sigma**2 for r in records], axis=0)))
