"""Replay's reading and identification: a recording's maneuvers, identified as the session did.

- :class:`ManeuverOutcome`, :class:`ReplayResult`: what a replay found (frozen).
- :data:`LOG_KINDS`, :func:`default_profile`, :func:`open_recording`: the reader and default
  vehicle profile of a .tlog, a DataFlash .bin or a ULog .ulg, by suffix.
- :func:`identify_windows`: extract and identify windows (the live path's code too).
- :func:`replay_tlog`: the given or detected windows of a recording.
- :func:`journal_windows`, :func:`replay_with_settings`: the session journal's windows, each
  from the messages the session had when it identified it, with the delay it held.

No output here (:mod:`groundtune.commands._replay_output`); the command line is
:mod:`groundtune.commands.replay`, which re-exports these names.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from groundtune.commands._id_settings import IdentificationSettings
from groundtune.commands._marker_plan import MARKER_LEAD_S, MARKER_TAIL_S, marker_window_options
from groundtune.core.identify import Identification, IdentifyOptions, identify
from groundtune.core.maneuvers import Window, WindowResult, explicit_windows
from groundtune.errors import GroundtuneError
from groundtune.link.profiles import load_profile
from groundtune.link.telemetry import Telemetry, extract_window, find_windows
from groundtune.link.tlog import TlogReader, TlogStats

if TYPE_CHECKING:
    from groundtune.protocol.session_commands import ExcitationPlan

__all__ = ["ManeuverOutcome", "ReplayResult", "replay_tlog", "identify_windows",
           "open_recording", "default_profile", "LOG_KINDS", "replay_with_settings",
           "journal_windows"]


@dataclass(frozen=True)
class ManeuverOutcome:
    """One window: its checks, and the identification or the reason there is none."""

    window: Window
    extraction: WindowResult
    identification: Identification | None
    error: str | None

    @property
    def ok(self) -> bool:
        return self.identification is not None


@dataclass(frozen=True)
class ReplayResult:
    path: str
    profile: str
    stats: TlogStats
    maneuvers: tuple[ManeuverOutcome, ...]


def identify_windows(
    tel: Telemetry,
    windows: list[Window],
    *,
    options: IdentifyOptions | None = None,
    dt_s: float = 0.02,
    v0_m_s: float | None = None,
) -> list[ManeuverOutcome]:
    """Extract and identify each window (the same code path for live and replayed data)."""
    opts = options if options is not None else IdentifyOptions()
    out = []
    for w in windows:
        res = extract_window(tel, w, dt_s=dt_s, v0_m_s=v0_m_s, band_hz=opts.band_hz)
        if res.record is None:
            out.append(ManeuverOutcome(w, res, None, "; ".join(res.reasons)))
            continue
        try:
            ident = identify(res.record, opts)
        except GroundtuneError as err:
            out.append(ManeuverOutcome(w, res, None, f"{type(err).__name__}: {err}"))
            continue
        out.append(ManeuverOutcome(w, res, ident, None))
    return out


#: Recording kinds by file suffix: (reader description, default profile).
LOG_KINDS: dict[str, tuple[str, str]] = {
    ".bin": ("ArduPilot DataFlash log", "ardupilot_dataflash"),
    ".ulg": ("PX4 ULog file", "px4_ulog"),
}


def default_profile(path: str | Path) -> str:
    """The profile a recording of this suffix is read with when none is given."""
    return LOG_KINDS.get(Path(path).suffix.lower(), ("tlog", "sitl"))[1]


def open_recording(path: str | Path, system_id: int = 1) -> Any:
    """A reader of ``path`` by its suffix (.bin DataFlash, .ulg ULog, else tlog): an iterable
    of pymavlink-like messages with a ``stats`` attribute (:class:`TlogStats`)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".bin":
        from groundtune.link.dataflash import DataflashReader

        return DataflashReader(path, system_id)
    if suffix == ".ulg":
        from groundtune.link.ulog import UlogReader

        return UlogReader(path, system_id)
    return TlogReader(path)


def replay_tlog(
    path: str | Path,
    *,
    profile: str | None = None,
    spans: list[tuple[float, float]] | None = None,
    detect: str = "auto",
    options: IdentifyOptions | None = None,
    dt_s: float = 0.02,
    v0_m_s: float | None = None,
) -> ReplayResult:
    """Read ``path`` (a tlog, a DataFlash .bin or a ULog .ulg) and identify its maneuvers
    (``spans``: explicit windows [s]); the profile defaults by suffix (:func:`default_profile`)."""
    prof = load_profile(profile if profile is not None else default_profile(path))
    tel = Telemetry(prof)
    reader = open_recording(path, prof.system_id)
    for entry in reader:
        tel.feed(getattr(entry, "msg", entry))
    windows = explicit_windows(spans) if spans else find_windows(tel, detect)
    outcomes = identify_windows(tel, windows, options=options, dt_s=dt_s, v0_m_s=v0_m_s)
    return ReplayResult(str(path), prof.name, reader.stats, tuple(outcomes))


def journal_windows(journal: Path
                    ) -> list[tuple[Window, float | None, float, ExcitationPlan | None]]:
    """The windows the session identified, each with the delay it held, the wall-clock time
    [s, Unix] the session issued the identification at (the journal's ``Identify`` commands, in
    order; the time is that of the journal line, to the millisecond) and the plan the maneuver
    flew (``Identify.excitation``: one signal or a sign pair; None: the scenario's)."""
    import datetime as dt

    from groundtune.protocol import session as ses
    from groundtune.session.journal import decode

    out = []
    for line in Path(journal).read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except ValueError:
            continue  # a truncated last line (read_journal tells the rest)
        if rec.get("kind") != "event":
            continue
        issued = dt.datetime.fromisoformat(rec["wall_utc"]).timestamp()
        for cmd in (decode(c) for c in rec.get("commands", ())):
            if isinstance(cmd, ses.Identify):
                out.append((Window(cmd.start_s, cmd.end_s, label=f"m{cmd.maneuver + 1}",
                                   source="journal"), cmd.tau_s, issued, cmd.excitation))
    return out


def replay_with_settings(
    path: str | Path,
    settings: IdentificationSettings,
    *,
    profile: str | None = None,
    spans: list[tuple[float, float]] | None = None,
    detect: str = "auto",
    dt_s: float = 0.02,
    v0_m_s: float | None = None,
) -> ReplayResult:
    """Identify the maneuvers of ``path`` (a tlog, .bin or .ulg) exactly as the session did.

    With a journal (and no explicit ``spans``): the journal's windows, each with the delay the
    session held for it, at the scenario's trim airspeed, on the live path's extraction
    (:func:`identify_windows`), from the messages the session had received when it identified
    the window (a message of the window that arrived later is in the tlog but was not in the
    session's estimate), so the estimates equal the journal's. Without one: the given or
    detected windows; when the scenario holds the delay, maneuver 1's estimate is held for the
    later ones, as a session would.
    """
    prof = load_profile(profile if profile is not None else default_profile(path))
    tel = Telemetry(prof)
    reader = open_recording(path, prof.system_id)
    v0 = v0_m_s if v0_m_s is not None else settings.v0_m_s
    opts = settings.options
    if settings.journal is not None and not spans and isinstance(reader, TlogReader):
        return _replay_as_flown(path, prof.name, tel, reader, settings, dt_s, v0)
    for entry in reader:
        tel.feed(getattr(entry, "msg", entry))
    found = explicit_windows(spans) if spans else find_windows(
        tel, detect, lead_s=MARKER_LEAD_S, tail_s=MARKER_TAIL_S)
    outcomes: list[ManeuverOutcome] = []
    held: float | None = None
    plan = settings.scenario.excitation_plan()
    for window in found:
        tau = opts.tau_s if opts.tau_s is not None else (held if settings.hold_tau else None)
        cut = (marker_window_options(opts, plan, window) if window.source == "excitation"
               else opts)  # a pair's halves, a pre-rolled period: from the marker's start
        one = identify_windows(tel, [window], options=replace(cut, tau_s=tau), dt_s=dt_s,
                               v0_m_s=v0)[0]
        if held is None and one.identification is not None:
            held = one.identification.delay.tau_s
        outcomes.append(one)
    return ReplayResult(str(path), prof.name, reader.stats, tuple(outcomes))


_ISSUE_SLACK_S = 0.001  # the journal's wall clock is written to the millisecond


def _replay_as_flown(path: str | Path, profile: str, tel: Telemetry, reader: TlogReader,
                     settings: IdentificationSettings, dt_s: float, v0: float | None
                     ) -> ReplayResult:
    """Each journal window identified from the messages the session had received when it
    identified it (tlog time <= the journal line's), with the delay it held."""
    entries = iter(reader)
    pending = next(entries, None)
    outcomes: list[ManeuverOutcome] = []
    assert settings.journal is not None
    for window, tau, issued, flown in journal_windows(settings.journal):
        while pending is not None and pending.t_unix_s <= issued + _ISSUE_SLACK_S:
            tel.feed(pending.msg)
            pending = next(entries, None)
        held = settings.options.tau_s if settings.options.tau_s is not None else tau
        options = replace(settings.options, tau_s=held)
        if flown is not None:  # one signal, a sign pair or a pre-rolled period, as flown
            options = replace(options, sign_pair_s=flown.sign_pair_s, period_s=flown.period_s,
                              excited_hz=flown.period_lines_hz or options.excited_hz)
        outcomes.extend(identify_windows(tel, [window], options=options, dt_s=dt_s,
                                         v0_m_s=v0))
    for entry in [pending, *entries]:  # the rest, for the stats
        if entry is not None:
            tel.feed(entry.msg)
    return ReplayResult(str(path), profile, reader.stats, tuple(outcomes))
