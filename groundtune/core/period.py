"""Cut a pre-rolled multisine's record at its analysed period (issue 14).

A pre-rolled multisine (``ExcitationSpec.preroll_s``) plays the period's last ``preroll_s``
before one period ``T``: the period starts near periodic steady state, and the multisine's
lines are exact DFT bins of it. The frequency-response identifier takes the responses on
exactly that period, referenced to the trim of the quiet lead before the pre-roll and starting
in the pre-roll's measured end state (:func:`.identify_fr.identify_frequency_response_period`).
``IdentifyOptions.period_s = (start, T)``: the period's start in the record (the session cuts a
maneuver's record from ``lead_s`` before its excitation, so ``start = lead_s + preroll_s``)
and its length.
"""

from __future__ import annotations

from groundtune.core.record import ShortPeriodRecord
from groundtune.errors import DataError

__all__ = ["Period", "split_period"]

Period = tuple[float, float]  # (the analysed period's start in the record, T) [s]


def split_period(record: ShortPeriodRecord, period: Period
                 ) -> tuple[ShortPeriodRecord, ShortPeriodRecord]:
    """(lead and pre-roll, the period): ``[0, start]`` and ``[start, start + T]`` on the
    record's samples (nearest), sharing the sample at ``start``.

    Raises
    ------
    DataError
        ``start`` or ``T`` not positive, or the record ends before the period does.
    """
    start, length = (float(x) for x in period)
    if not (start > 0.0 and length > 0.0):
        raise DataError(f"period (start, T) = {period!r} s: need start > 0 and T > 0")
    dt = record.dt_s
    i0, n = int(round(start / dt)), int(round(length / dt))
    if i0 < 1 or i0 + n > record.t_s.size - 1:
        raise DataError(f"record of {record.duration_s:.4g} s ends before the period "
                        f"[{start:g}, {start + length:g}] s")
    return record.cut(0, i0 + 1), record.cut(i0, n + 1)
