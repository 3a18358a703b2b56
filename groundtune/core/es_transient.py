"""Transient terms of a finite record for the equivalent-system match (:mod:`.es_match`).

Over a record ``[0, T]`` the outputs' transforms are ``Y_c = G_c U + T_c``. The LOES part of
``T_c`` is ``C_c (sI - A)^-1 (x(0) - x(T) e^{-sT})``; here it is built

- from the measured outputs at the record's ends (:func:`end_transient`, the default ``"ends"``:
  q directly, alpha measured or, with no vane, from a_z through the output equation
  ``alpha_dot - q = (g / V0) a_z``); with ``phugoid`` the end state split into the short
  period's and the phugoid's (:func:`end_split`), whose continuation beyond ``T`` (a mode
  below the band, still ringing long after the stick stops: on the SITL a linear sweep leaves
  ~10 % of the peak pitch rate in it) is added as ``(s q_ph - w_p^2 theta_ph) / (s^2 +
  w_p^2)``,
- or from time-domain fits to the quiet lead and tail (:func:`window_transient`, ``"tails"``):
  the LOES free response from a state at the window's reference time plus a slow polynomial per
  channel (the phugoid seen over the window), whose expansion ``p/s + p'/s^2 + p''/s^3`` is
  added,
- or as free shapes fitted with the model (:func:`transient_basis`: ``"loes"``
  ``(b_0 + b_1 s) / D(s)``, ``"slowN"`` ``b_1 / s ... b_N / s^N``, each also times
  ``e^{-sT}`` off the record harmonics).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from groundtune.core.freqresp import FrequencyResponses
from groundtune.core.loes import G0_M_S2, characteristic_polynomial

__all__ = ["is_slow", "transient_basis", "loes_state", "end_split", "end_transient",
           "chained_end_transients", "EndState",
           "phugoid_rad_s", "window_transient", "SLOW_POLY_TERMS"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

_TAIL_MARGIN_S = 0.05  # the tail window starts this long after the delayed stick's last move
_MIN_WINDOW_SAMPLES = 6
SLOW_POLY_TERMS = 3  # slow part in the lead/tail windows: 1, dt, dt^2 (first N of them)


def is_slow(term: str) -> bool:
    return term.startswith("slow") and term[4:] in ("", "1", "2", "3", "4", "5", "6")


def transient_basis(theta: FloatArray, s: ComplexArray, duration_s: float,
                     on_harmonics: bool, terms: tuple[str, ...]) -> ComplexArray:
    """(M, n) transient shapes of one channel (module docstring)."""
    den = s * s - (theta[0] + theta[4]) * s + (theta[0] * theta[4] - theta[1] * theta[3])
    shapes: list[ComplexArray] = []
    if "loes" in terms:
        shapes += [1.0 / den, s / den]
    for term in terms:
        if term.startswith("slow"):
            order = int(term[4:] or 2)
            shapes += [s ** (-i) for i in range(1, order + 1)]
    if not on_harmonics:
        end = np.exp(-s * duration_s)
        shapes += [end * v for v in shapes]
    return np.asarray(np.column_stack(shapes), dtype=np.complex128)


def loes_state(theta: FloatArray, values: dict[str, float], stick: float, v0_m_s: float
                ) -> FloatArray:
    """LOES state [alpha, q] from measured output values (alpha from a_z if no vane)."""
    q = values["q"]
    if "alpha" in values:
        return np.array([values["alpha"], q])
    la, lq, le = theta[0], theta[1], theta[2]
    alpha = ((G0_M_S2 / v0_m_s) * values["az"] - (lq - 1.0) * q - le * stick) / la
    return np.array([alpha, q])


def phugoid_rad_s(v0_m_s: float) -> float:
    """Lanchester's phugoid frequency ``sqrt(2) g / V0`` [rad/s]."""
    return float(np.sqrt(2.0) * G0_M_S2 / v0_m_s)


def end_split(theta: FloatArray, fr: FrequencyResponses, pitch_start: float = 0.0
              ) -> tuple[FloatArray, float, float] | None:
    """(LOES state [alpha, q], phugoid pitch rate q_ph, pitch theta_ph) at the record's end.

    The end state is the short period's plus the phugoid's, which holds alpha (``alpha_ph =
    0``, so ``a_z,ph = -(V0 / g) q_ph``) and rotates at Lanchester's frequency ``w_p``
    (:func:`phugoid_rad_s`): ``q_ph' = -w_p^2 theta_ph``, with ``theta_ph`` the pitch change
    over the record plus ``pitch_start``, the phugoid's pitch at the record's start (0 from
    rest; a record that continues another starts in that one's phugoid) (the short period
    returns the attitude to the phugoid's). The measured q,
    a_z (alpha when used) and the end rate of q then fix ``alpha_sp, q_sp, q_ph`` (least
    squares when over-determined). None without the end rate or pitch (then :func:`loes_state`
    of the measured values alone).
    """
    if fr.q_end_rate is None or fr.pitch_end is None or "q" not in fr.channels:
        return None
    la, lq, le, ma, mq, me = (float(v) for v in theta)
    k, eta, end = fr.v0_m_s / G0_M_S2, fr.stick_end, fr.end_values
    w2 = phugoid_rad_s(fr.v0_m_s) ** 2
    rows = {"q": ([0.0, 1.0, 1.0], 0.0), "alpha": ([1.0, 0.0, 0.0], 0.0),
            "az": ([k * la, k * (lq - 1.0), -k], k * le * eta)}
    mat = [rows[c][0] for c in fr.channels] + [[ma, mq, 0.0]]
    rhs = [float(end[i]) - rows[c][1] for i, c in enumerate(fr.channels)]
    pitch = pitch_start + fr.pitch_end
    rhs.append(fr.q_end_rate + w2 * pitch - me * eta)
    z = np.linalg.lstsq(np.array(mat), np.array(rhs), rcond=None)[0]
    return np.array([z[0], z[1]]), float(z[2]), pitch


EndState = tuple[FloatArray, float, float]  # LOES state [alpha, q], phugoid q_ph, theta_ph


def end_transient(theta: FloatArray, fr: FrequencyResponses, phugoid: bool = True,
                  start: EndState | None = None) -> ComplexArray:
    """(M, C) transient of the LOES from its states at the record's ends (measured values),
    with the phugoid's continuation beyond the end (:func:`end_split`) when ``phugoid`` and it
    is known (False: an airframe without one, e.g. a simulated 2-state LOES). ``start``: the
    state the record starts in (:func:`chained_end_transients`; None: rest, or the measured
    start values)."""
    return _transient_and_end(theta, fr, phugoid, start)[0]


def chained_end_transients(theta: FloatArray, records: tuple[FrequencyResponses, ...],
                           phugoid: bool = True) -> list[ComplexArray]:
    """:func:`end_transient` of each record, a record that ``continues`` the previous one
    starting in that one's end state (the short period's and, with ``phugoid``, the phugoid's:
    the second window of a sign pair starts in the phugoid the first half excited)."""
    out: list[ComplexArray] = []
    previous: EndState | None = None
    for fr in records:
        transient, previous = _transient_and_end(theta, fr, phugoid,
                                                 previous if fr.continues else None)
        out.append(transient)
    return out


def _transient_and_end(theta: FloatArray, fr: FrequencyResponses, phugoid: bool,
                       start: EndState | None) -> tuple[ComplexArray, EndState]:
    s = 1j * fr.omega
    start_values = dict(zip(fr.channels, (float(v) for v in fr.start_values), strict=True))
    end = dict(zip(fr.channels, (float(v) for v in fr.end_values), strict=True))
    x0 = start[0] if start is not None else loes_state(theta, start_values, 0.0, fr.v0_m_s)
    q_ph0, pitch0 = (start[1], start[2]) if start is not None and phugoid else (0.0, 0.0)
    split = end_split(theta, fr, pitch0) if phugoid else None
    xt = loes_state(theta, end, fr.stick_end, fr.v0_m_s) if split is None else split[0]
    la, lq, ma, mq = theta[0], theta[1], theta[3], theta[4]
    den = characteristic_polynomial(theta, s)
    at_end = np.exp(-s * fr.duration_s)
    drive = x0[:, None] - xt[:, None] * at_end[None, :]  # (2, M)
    x_alpha = ((s - mq) * drive[0] + lq * drive[1]) / den
    x_q = (ma * drive[0] + (s - la) * drive[1]) / den
    k = fr.v0_m_s / G0_M_S2
    table = {"alpha": x_alpha, "q": x_q, "az": k * (la * x_alpha + (lq - 1.0) * x_q)}
    if split is not None:  # the phugoid's pitch rate: (s q_ph - w^2 theta) / (s^2 + w^2) from
        w2 = phugoid_rad_s(fr.v0_m_s) ** 2  # its start state, minus its continuation beyond T
        q_ph = ((s * q_ph0 - w2 * pitch0) - at_end * (s * split[1] - w2 * split[2])) / (s * s + w2)
        table["q"] = table["q"] + q_ph
        table["az"] = table["az"] - k * q_ph
    state: EndState = (xt, split[1], split[2]) if split is not None else (xt, 0.0, 0.0)
    return (np.asarray(np.column_stack([table[c] for c in fr.channels]), dtype=np.complex128),
            state)


def _output_rows(theta: FloatArray, channels: tuple[str, ...], v0_m_s: float) -> FloatArray:
    """(C, 2) rows mapping the LOES state to each output when the stick is at trim."""
    rows = {"alpha": [1.0, 0.0], "q": [0.0, 1.0],
            "az": [(v0_m_s / G0_M_S2) * theta[0], (v0_m_s / G0_M_S2) * (theta[1] - 1.0)]}
    return np.array([rows[c] for c in channels], dtype=np.float64)


def _free_response(a: FloatArray, dt: FloatArray) -> FloatArray:
    """(n, 2, 2) ``exp(A dt)`` for each dt (eigen-decomposition; expm if defective)."""
    lam, vec = np.linalg.eig(a)
    if abs(lam[0] - lam[1]) < 1e-6 * max(1.0, float(np.max(np.abs(lam)))):
        return np.array([expm(a * d) for d in dt])
    inv = np.linalg.inv(vec)
    e = np.exp(np.outer(dt, lam))  # (n, 2)
    return np.asarray(np.real(np.einsum("ij,nj,jk->nik", vec, e, inv)), dtype=np.float64)


def _window_state(theta: FloatArray, fr: FrequencyResponses, tau_s: float, end: bool
                  ) -> tuple[FloatArray, FloatArray] | None:
    """LOES state and slow-polynomial coefficients (C, 3) at the start or end of the record.

    Fits ``y_c(t) = C_c exp(A (t - t_ref)) x + a_c + b_c (t - t_ref) + c_c (t - t_ref)^2`` to
    the quiet lead (``t_ref = 0``) or tail (``t_ref = T``, from the delayed stick's last
    activity on); None if the window holds too few samples.
    """
    a = np.array([[theta[0], theta[1]], [theta[3], theta[4]]])
    rows = _output_rows(theta, fr.channels, fr.v0_m_s)
    n_ch = len(fr.channels)
    t_ref = fr.duration_s if end else 0.0
    blocks, targets = [], []
    for c, (t, y) in enumerate(fr.quiet):
        keep = t >= fr.stick_active_s[1] + tau_s + _TAIL_MARGIN_S if end else t <= \
            fr.stick_active_s[0]
        if np.count_nonzero(keep) < _MIN_WINDOW_SAMPLES:
            return None
        dt = t[keep] - t_ref
        state = np.einsum("j,njk->nk", rows[c], _free_response(a, dt))  # (n, 2)
        poly = np.zeros((dt.size, 3 * n_ch))
        powers = [np.ones_like(dt), dt, dt * dt][:SLOW_POLY_TERMS]
        poly[:, 3 * c : 3 * c + len(powers)] = np.column_stack(powers)
        blocks.append(np.hstack([state, poly]))
        targets.append(y[keep])
    mat, rhs = np.vstack(blocks), np.concatenate(targets)
    used = np.abs(mat).sum(axis=0) > 0.0
    mat = mat[:, used] if not np.all(used) else mat
    scale = np.linalg.norm(mat, axis=0)
    scale[scale == 0.0] = 1.0
    sol = np.zeros(used.size)
    sol[used] = np.linalg.lstsq(mat / scale, rhs, rcond=1e-10)[0] / scale
    return sol[:2], sol[2:].reshape(n_ch, 3)


def window_transient(theta: FloatArray, fr: FrequencyResponses, tau_s: float
                      ) -> ComplexArray | None:
    """(M, C) transient from the fitted lead and tail states (module docstring)."""
    s = 1j * fr.omega
    la, lq, ma, mq = theta[0], theta[1], theta[3], theta[4]
    den = characteristic_polynomial(theta, s)
    rows = _output_rows(theta, fr.channels, fr.v0_m_s)
    total = np.zeros((s.size, len(fr.channels)), dtype=np.complex128)
    for end, sign in ((False, 1.0), (True, -1.0)):
        fit = _window_state(theta, fr, tau_s, end)
        if fit is None:
            if end:
                return None
            continue  # no quiet lead: the record starts at rest by assumption
        x, poly = fit
        x_alpha = ((s - mq) * x[0] + lq * x[1]) / den
        x_q = (ma * x[0] + (s - la) * x[1]) / den
        phase = np.exp(-s * fr.duration_s) if end else np.ones_like(s)
        for c in range(len(fr.channels)):
            loes = rows[c, 0] * x_alpha + rows[c, 1] * x_q
            slow = poly[c, 0] / s + poly[c, 1] / s**2 + 2.0 * poly[c, 2] / s**3
            total[:, c] += sign * phase * (loes + slow)
    return total
