"""Replay's output: the table, the JSON document and the Rerun recording of a replay.

- :func:`format_table`: one line per maneuver (τ̂, γ), then θ, each ± 2σ.
- :func:`to_json`: the replay as one JSON-ready dict (recording stats, every window).
- :func:`log_to_rerun`: the identified maneuvers logged to a Rerun recording (``--rrd``), with
  the roles and targets of the session journal when there is one.
- :func:`serve_until_interrupted`: the recording served with the Rerun web viewer on 127.0.0.1
  until Ctrl-C (``--serve``).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from groundtune.commands._replay_identify import ReplayResult
from groundtune.core.maneuvers import Window
from groundtune.errors import GroundtuneError

__all__ = ["format_table", "to_json", "log_to_rerun", "serve_until_interrupted"]


def _pm(value: float, sigma: float, digits: int = 4) -> str:
    return f"{value:.{digits}g} ± {2.0 * sigma:.2g}"


def format_table(result: ReplayResult) -> str:
    """Human-readable table: one line per maneuver (τ̂, γ), then θ, each ± 2σ."""
    lines = [f"{result.path}: {len(result.maneuvers)} maneuver(s), profile {result.profile}; "
             "bands are ± 2σ"]
    for m in result.maneuvers:
        w = m.window
        head = f"{w.label or w.source:<8} {w.t0_s:8.2f}-{w.t1_s:8.2f} s"
        ident = m.identification
        if ident is None:
            lines.append(f"{head}  refused: {m.error}")
            continue
        gse = np.sqrt(np.diag(ident.metrics.cov))
        gam = "  ".join(f"{n} = {_pm(v, s)}" for n, v, s in
                        zip(ident.metrics.names, ident.metrics.values, gse, strict=True))
        lines.append(f"{head}  tau = {_pm(ident.delay.tau_s, ident.delay.se_s)} s  {gam}")
        tse = np.sqrt(np.diag(ident.loes.cov))
        lines.append("    theta: " + ", ".join(
            f"{n} = {_pm(v, s)}" for n, v, s in zip(ident.loes.names, ident.loes.theta, tse,
                                                     strict=True)))
    return "\n".join(lines)


def to_json(result: ReplayResult) -> dict[str, Any]:
    st = result.stats
    return {
        "file": result.path,
        "profile": result.profile,
        "tlog": {"messages": st.messages, "corrupt_regions": st.corrupt_regions,
                 "skipped_bytes": st.skipped_bytes, "truncated_tail_bytes":
                 st.truncated_tail_bytes, "time_jumps": st.time_jumps,
                 "unknown_messages": st.unknown_messages},
        "maneuvers": [
            {"label": m.window.label, "source": m.window.source, "t0_s": m.window.t0_s,
             "t1_s": m.window.t1_s, "ok": m.ok, "error": m.error,
             "identification": m.identification.to_dict() if m.identification else None}
            for m in result.maneuvers
        ],
    }


# ---------------------------------------------------------------------------------------------
# Rerun recording (--rrd)

_Span = tuple[int, str, float, float]  # maneuver number, role, t0 [s], t1 [s]


def _journal_context(journal: Path | None) -> tuple[list[_Span], tuple[float, float, float] | None]:
    """Windows with their maneuver number and role, and (zeta, omega_n, threshold), from a
    session journal; nothing when there is no usable journal."""
    if journal is None or not journal.is_file():
        return [], None
    from groundtune.session.history import session_history, zeta_wn_target
    from groundtune.session.journal import read_journal

    try:
        history = session_history(read_journal(journal))
    except (GroundtuneError, KeyError, TypeError, ValueError) as err:
        print(f"groundtune: warning: {journal}: not used for roles ({err})", file=sys.stderr)
        return [], None
    spans = [(w.number, w.role, w.t0_s, w.t1_s) for w in history.windows]
    tgt = zeta_wn_target(history.config)
    return spans, None if tgt is None else (tgt[0], tgt[1], tgt[2])


def _match(window: Window, spans: list[_Span], position: int) -> tuple[int, str]:
    """The journal's (number, role) of the window overlapping most (> half), else (position,
    "baseline")."""
    best, best_overlap = (position, "baseline"), 0.5 * (window.t1_s - window.t0_s)
    for number, role, t0, t1 in spans:
        overlap = min(t1, window.t1_s) - max(t0, window.t0_s)
        if overlap > best_overlap:
            best, best_overlap = (number, role), overlap
    return best


def log_to_rerun(result: ReplayResult, rrd_path: str | Path, journal: Path | None = None,
                 spawn_viewer: bool = False) -> int:
    """Log every identified maneuver of a replay to a Rerun recording; returns how many.

    Roles and maneuver numbers come from ``journal`` (matched by window overlap) when given and
    readable; otherwise the maneuvers are numbered in file order with role "baseline".
    """
    from groundtune.viz.rerun_sink import RerunSink, SinkLayout

    spans, target = _journal_context(journal)
    sink = RerunSink(SinkLayout(target=target))
    sink.open("groundtune-replay", rrd_path=rrd_path, spawn_viewer=spawn_viewer)
    logged = 0
    try:
        if target is not None:
            sink.log_targets(*target)
        for position, m in enumerate(result.maneuvers, start=1):
            if m.identification is None or m.extraction.record is None:
                continue
            number, role = _match(m.window, spans, position)
            sink.log_maneuver(number, role, m.extraction.record, m.identification)
            logged += 1
    finally:
        sink.close()
    return logged


def serve_until_interrupted(rrd: Path, web_port: int) -> None:
    """Serve ``rrd`` with the Rerun web viewer on 127.0.0.1 until Ctrl-C (or SIGTERM)."""
    import signal
    import time
    from urllib.parse import quote

    from groundtune.viz.rerun_sink import start_web_server, stop_web_server

    proc = start_web_server(web_port + 1, web_port, rrd_path=rrd)
    proxy = quote(f"rerun+http://127.0.0.1:{web_port + 1}/proxy", safe="")
    print(f"groundtune: serving {rrd} at http://127.0.0.1:{web_port}/?url={proxy} "
          "(Ctrl-C to stop)", file=sys.stderr, flush=True)
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        while proc.poll() is None:
            time.sleep(0.2)
        print(f"groundtune: the web viewer server exited ({proc.returncode})", file=sys.stderr)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        stop_web_server(proc)
