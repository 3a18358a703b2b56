"""How faithfully the vehicle flew a streamed stick signal.

When the ground station streams the excitation (MANUAL_CONTROL once per loop iteration), the
vehicle holds each value until the next message arrives: a staircase whose steps are the
ground station's cadence in vehicle time, with a hold as long as any stall of its loop or the
radio. The identifier uses the stick the vehicle reports, so the staircase is measured; yet a
coarse one biases the estimate (measured in ``tests/e2e/test_sign_pair_session.py``: at 5x on a
loaded machine, holds of 0.06 s on average and up to 0.34 s, 20 % rms off the planned signal,
moved maneuver 1's zeta -1.4 % on average against +0.3 % at 2x, where the stream was faithful).

:func:`stick_fidelity` compares the reported stick with the planned signal at the lag that fits
best (the link's latency) and returns the relative rms of the difference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundtune.core.excitation import ExcitationSignal, sample
from groundtune.errors import DataError

FloatArray = NDArray[np.float64]

__all__ = ["StickFidelity", "stick_fidelity", "FIDELITY_WARN"]

#: Relative rms of the reported stick's difference from the planned signal above which a
#: session warns that the streamed maneuver was not flown as planned. Measured at the
#: scenario's 50-Hz telemetry: a faithful stream (2x, loaded machine) 0.05-0.07; a staircase
#: that biased zeta by 1-2 % (5x, loaded) 0.20.
FIDELITY_WARN = 0.12


@dataclass(frozen=True)
class StickFidelity:
    """The reported stick against the planned signal.

    Attributes
    ----------
    lag_s : the lag of the reported stick behind the plan that fits best [s].
    relative_rms : rms(reported - planned) / rms(planned) over the played span at that lag.
    longest_hold_s : the longest time the reported stick stayed at one value while the planned
        signal moved [s].
    """

    lag_s: float
    relative_rms: float
    longest_hold_s: float

    @property
    def faithful(self) -> bool:
        return self.relative_rms <= FIDELITY_WARN


def stick_fidelity(t_s: FloatArray, eta_rad: FloatArray, signal: ExcitationSignal,
                   start_s: float, max_lag_s: float = 0.5, step_s: float = 0.005
                   ) -> StickFidelity:
    """Compare the reported stick ``eta_rad(t_s)`` (absolute: the value at ``start_s`` is taken
    as the trim) with ``signal`` planned to start at ``start_s``; lags 0..``max_lag_s``.

    Raises
    ------
    DataError
        When fewer than 10 samples fall inside the played span, or the plan is flat.
    """
    t = np.asarray(t_s, dtype=np.float64)
    eta = np.asarray(eta_rad, dtype=np.float64)
    if t.shape != eta.shape or t.ndim != 1:
        raise DataError(f"t_s and eta_rad must be 1-D of one length, got {t.shape}, {eta.shape}")
    before = t <= start_s
    trim = float(eta[before][-1]) if np.any(before) else float(eta[0])
    played = float(signal.t_s[-1])
    best: tuple[float, float] | None = None
    for lag in np.arange(0.0, max_lag_s + 0.5 * step_s, step_s):
        rel = t - start_s - lag
        inside = (rel >= 0.0) & (rel <= played)
        if np.count_nonzero(inside) < 10:
            continue
        planned = sample(signal, rel[inside])
        scale = float(np.sqrt(np.mean(planned**2)))
        if scale <= 0.0:
            raise DataError("the planned signal is flat")
        value = float(np.sqrt(np.mean((eta[inside] - trim - planned) ** 2))) / scale
        if best is None or value < best[1]:
            best = (float(lag), value)
    if best is None:
        raise DataError("fewer than 10 stick samples inside the played span")
    return StickFidelity(best[0], best[1], _longest_hold(t, eta, signal, start_s + best[0]))


def _longest_hold(t: FloatArray, eta: FloatArray, signal: ExcitationSignal,
                  start_s: float) -> float:
    """The longest run of equal reported values while the plan moved by more than the
    reported resolution."""
    rel = t - start_s
    inside = (rel >= 0.0) & (rel <= float(signal.t_s[-1]))
    tt, ee = t[inside], eta[inside]
    if tt.size < 2:
        return 0.0
    planned = sample(signal, rel[inside])
    resolution = float(np.min(np.abs(np.diff(ee))[np.diff(ee) != 0.0], initial=np.inf))
    longest, k0 = 0.0, 0
    for k in range(1, tt.size + 1):
        if k == tt.size or ee[k] != ee[k0]:
            moved = float(np.ptp(planned[k0:k])) if k > k0 else 0.0
            if moved > 4.0 * resolution:
                longest = max(longest, float(tt[k - 1] - tt[k0]) + float(np.median(np.diff(tt))))
            k0 = k
    return longest
