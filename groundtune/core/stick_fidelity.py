"""How faithfully the vehicle flew a streamed stick signal.

When the ground station streams the excitation (MANUAL_CONTROL frames), the vehicle holds each
value until the next frame arrives: a staircase at the frame rate, with a hold as long as any
stall of the ground station or the radio. The identifier uses the stick the vehicle reports, so
the staircase is measured; yet a long hold breaks a sign pair's symmetry (``u``, then ``-u``
flown as its exact negative), and the airframe's even-order response, which the pair cancels,
stays in the estimate. Measured in process (noise-free, the quick start's pair at the open loop,
8 hold positions): one hold of 0.1 / 0.15 / 0.2 / 0.3 s moves zeta by 0.2 / 0.4 / 0.7 / 1.3 % rms
(at most 0.4 / 0.7 / 1.3 / 2.2 %), at 0.1 deg (a linear airframe) 0.2 % for two 0.3-s holds;
20 % of 50-Hz frames lost at random: 0.2 %. Live at 5x on a loaded machine, one ground-station
frame per 10-ms receive (holds of 0.06 s on average, up to 0.34 s) read maneuver 1's zeta -1.4 %
on average against +0.3 % at 2x.

:func:`stick_fidelity` compares the reported stick with the planned signal at the lag that fits
best (the link's latency) and the longest stretch off the plan; a maneuver is faithful when
they stay within :data:`FIDELITY_WARN` and :data:`MAX_HOLD_S`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from groundtune.core.excitation import ExcitationSignal, sample
from groundtune.errors import DataError

FloatArray = NDArray[np.float64]

__all__ = ["StickFidelity", "stick_fidelity", "FIDELITY_WARN", "MAX_HOLD_S"]

#: Relative rms of the reported stick's difference from the planned signal above which the
#: streamed maneuver was not flown as planned. Measured at the scenario's 50-Hz telemetry: a
#: 50-Hz stream 0.06-0.09 (2x and 5x, loaded machine); once per 10-ms receive at 5x 0.20.
FIDELITY_WARN = 0.12
#: The longest stretch off the plan [vehicle s] a maneuver may carry (in process, noise-free:
#: stretches of 0.1-0.2 s moved zeta by at most 0.7 %, of 0.26-0.32 s by up to 3.1 %, 1.06 s
#: by 5.7 %).
MAX_HOLD_S = 0.2
#: Off the plan: farther from it than this fraction of the plan's rms.
OFF_PLAN_FRACTION = 0.25


@dataclass(frozen=True)
class StickFidelity:
    """The reported stick against the planned signal.

    Attributes
    ----------
    lag_s : the lag of the reported stick behind the plan that fits best [s].
    relative_rms : rms(reported - planned) / rms(planned) over the played span at that lag.
    longest_off_s : the longest stretch in which the reported stick stayed off the plan [s]
        (a stall holds the stick while the plan moves on; see :func:`_longest_hold`).
    """

    lag_s: float
    relative_rms: float
    longest_off_s: float

    @property
    def faithful(self) -> bool:
        return self.relative_rms <= FIDELITY_WARN and self.longest_off_s <= MAX_HOLD_S

    def reason(self) -> str:
        """Why the maneuver is not faithful ("" when it is)."""
        parts = []
        if self.relative_rms > FIDELITY_WARN:
            parts.append(f"{100 * self.relative_rms:.0f} % rms off the plan "
                         f"(limit {100 * FIDELITY_WARN:.0f} %)")
        if self.longest_off_s > MAX_HOLD_S:
            parts.append(f"the stick stayed off the plan for {self.longest_off_s:.2f} s, held "
                         f"by a stall (limit {MAX_HOLD_S:.2f} s)")
        return "; ".join(parts)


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
    return StickFidelity(best[0], best[1],
                         _longest_hold(t, eta, signal, start_s + best[0], trim))


def _longest_hold(t: FloatArray, eta: FloatArray, signal: ExcitationSignal,
                  start_s: float, trim: float) -> float:
    """The longest stretch [s] in which the reported stick stayed off the plan by more than
    :data:`OFF_PLAN_FRACTION` of the plan's rms (at least three steps of the reported
    resolution): a stall holds the stick while the plan moves on. At a slow peak the reported
    value stays put for a while too (1 us is 5 % of a 1-deg stick), but on the plan."""
    rel = t - start_s
    inside = (rel >= 0.0) & (rel <= float(signal.t_s[-1]))
    tt, ee = t[inside], eta[inside] - trim
    if tt.size < 2:
        return 0.0
    planned = sample(signal, rel[inside])
    steps = np.abs(np.diff(eta))
    resolution = float(np.min(steps[steps > 0.0], initial=0.0))
    limit = max(OFF_PLAN_FRACTION * float(np.sqrt(np.mean(planned**2))), 3.0 * resolution)
    off = np.abs(ee - planned) > limit
    dt = float(np.median(np.diff(tt)))
    longest, run = 0.0, 0
    for flag in off:
        run = run + 1 if flag else 0
        longest = max(longest, run * dt)
    return longest
