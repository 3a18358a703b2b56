"""Cut a sign-paired maneuver's record into its two halves' windows.

A sign pair (``[excitation] sign_pair_gap_s``, :mod:`.excitation`) plays ``u`` for ``T``,
nothing for the gap, then ``-u`` for ``T``, as one maneuver. The frequency-response identifier
pools the two halves (:func:`.identify_fr.identify_frequency_response_pooled`), so the
airframe's even-order response, the same in both, cancels (issue #14). The halves are cut at
the times the spec gives, relative to the excitation's start in the record
(``IdentifyOptions.sign_pair_s = (start, T, gap)``; the session cuts a maneuver's record from
``lead_s`` before its excitation marker, so ``start = lead_s``). Each window holds its half
with the same quiet margin before and after it: ``m = min(start, gap / 2, quiet after the
second half)``, so the first window's tail and the second's lead share the gap without
overlapping. Both windows have the same number of samples (the pooled match needs one grid).
"""

from __future__ import annotations

import numpy as np

from groundtune.core.record import ShortPeriodRecord
from groundtune.errors import DataError

__all__ = ["SignPair", "split_sign_pair", "pair_windows_s"]

SignPair = tuple[float, float, float]  # (excitation start in the record, half T, gap) [s]


def pair_windows_s(pair: SignPair, record_span_s: float) -> tuple[float, float, float]:
    """``(t0 of the first window, t0 of the second, window length)`` [s] from the record start.

    Raises
    ------
    DataError
        The record does not hold both halves (it ends before ``start + 2 T + gap``), or a
        value is not positive.
    """
    start, half, gap = (float(x) for x in pair)
    if not (start >= 0.0 and half > 0.0 and gap > 0.0):
        raise DataError(f"sign pair (start, T, gap) = {pair!r} s: need start >= 0, T > 0, gap > 0")
    after = record_span_s - (start + 2.0 * half + gap)
    if after < -1e-6:
        raise DataError(f"record of {record_span_s:.4g} s ends {-after:.3g} s before the second "
                        f"half of the sign pair (start {start:g} s, T {half:g} s, gap {gap:g} s)")
    margin = max(0.0, min(start, 0.5 * gap, after))
    return start - margin, start + half + gap - margin, half + 2.0 * margin


def split_sign_pair(record: ShortPeriodRecord, pair: SignPair
                    ) -> tuple[ShortPeriodRecord, ShortPeriodRecord]:
    """The record's two windows, ``+u`` first, each with the same number of samples."""
    dt = record.dt_s
    t0_a, t0_b, span = pair_windows_s(pair, record.duration_s)
    n = int(np.floor(span / dt + 1e-6)) + 1
    starts = (int(round(t0_a / dt)), int(round(t0_b / dt)))
    if starts[1] + n > record.t_s.size:  # rounding at the record's very end
        starts = (starts[0], record.t_s.size - n)
    return record.cut(starts[0], n), record.cut(starts[1], n)
