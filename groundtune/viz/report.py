"""Static report of a tuning session: the paper's Figures 4-8 as PNG and one HTML page.

The data come from a session journal (:func:`groundtune.session.journal.read_journal`): the plans
the
strategy decided, the estimates fed back (``EstimateReady`` observations: θ with covariance, γ with
covariance R, the identified closed-loop model), the stop decision and the outcome.
:func:`report_data` collects them into a frozen :class:`ReportData`; the ``figure_*`` functions
turn that into matplotlib figures; :func:`write_report` saves the PNGs and the HTML page.

Figures (numbered as in Grauer's Learn-to-Fly paper):

- Fig. 4 ``fig4_time_histories.png``: α, q, a_z, stick η and elevator δ of every maneuver window
  on vehicle time (needs the recorded signals, e.g. from the session's tlog);
- Fig. 5 ``fig5_splane.png``: s-plane pole migration: open-loop poles, closed-loop poles of every
  maneuver coloured by role and numbered, the path of the nominal (baseline/update) poles, ±2σ
  contours from R, the target poles and the threshold region (ζ and ωn within ±threshold);
- Fig. 6 ``fig6_theta.png``: LOES parameters θ and the delay τ, ±2σ, per maneuver;
- Fig. 7 ``fig7_metrics.png``: metrics γ ±2σ per maneuver against the targets and thresholds;
- Fig. 8 ``fig8_gains.png``: gains flown per maneuver, ±2σ where the update has cov(k) = M⁻¹.

The pieces: :mod:`groundtune.viz.report_data` (journal -> :class:`ReportData`),
:mod:`groundtune.viz.report_figures` (the figures; matplotlib only through
``matplotlib.figure.Figure``, Agg on save), this module (PNG, the HTML page, the files).
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from groundtune.viz.report_data import ReportData
from groundtune.viz.report_figures import (
    DPI,
    Series,
    figure_gains,
    figure_metrics,
    figure_splane,
    figure_theta,
    figure_time_histories,
)
from groundtune.viz.splane import N_SIGMA

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["ReportFiles", "FIGURE_FILES", "render_png", "html_page", "write_report"]

#: Figure key -> PNG file name.
FIGURE_FILES: dict[str, str] = {
    "fig4": "fig4_time_histories.png",
    "fig5": "fig5_splane.png",
    "fig6": "fig6_theta.png",
    "fig7": "fig7_metrics.png",
    "fig8": "fig8_gains.png",
}
_CAPTIONS: dict[str, str] = {
    "fig4": "Fig. 4 - maneuver time histories (vehicle time)",
    "fig5": "Fig. 5 - s-plane pole migration",
    "fig6": "Fig. 6 - LOES parameter estimates θ and delay τ, ±2σ",
    "fig7": "Fig. 7 - metrics γ ±2σ against the targets",
    "fig8": "Fig. 8 - gains per maneuver, ±2σ",
}

@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote: figure key -> PNG path, the HTML page, skip notes."""

    figures: dict[str, Path]
    html: Path
    notes: tuple[str, ...]


# --- output ----------------------------------------------------------------------------------
def render_png(fig: Figure) -> bytes:
    """The figure as PNG bytes (Agg), at the module's resolution."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
                   for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _pm(value: float, sigma: float) -> str:
    return f"{value:+.4f}" if not np.isfinite(sigma) else f"{value:+.4f} ± {N_SIGMA * sigma:.4f}"


def _final_rows(data: ReportData) -> list[list[str]]:
    rows: list[list[str]] = []
    at = ""
    if data.final_gains is not None:
        sig = data.final_gain_sigmas or (float("nan"),) * len(data.final_gains)
        rows += [[n, _pm(g, s), ""] for n, g, s in zip(data.gain_names, data.final_gains, sig,
                                                        strict=True)]
    else:  # no stop decision: the last accepted maneuver, at the gains it flew
        last = data.maneuvers[-1]
        at = f"; maneuver {last.number} ({last.role}), the last accepted estimate"
        rows += [[n, f"{g:+.4f} ± n/a", f"flown in maneuver {last.number} ({last.role}); the "
                  "tuner did not stop"] for n, g in zip(data.gain_names, last.gains, strict=True)]
    for name, v, s, t, thr in zip(data.metric_names, data.final_metrics,
                                  data.final_metric_sigmas, data.targets, data.thresholds,
                                  strict=True):
        rows.append([name, _pm(v, s),
                     f"target {t:g} ± {100 * thr:g} % ({100 * (v / t - 1):+.1f} %){at}"])
    first = data.maneuvers[0]
    if np.isfinite(first.tau_s):
        se = f" ± {N_SIGMA * first.tau_se_s * 1e3:.2f}" if np.isfinite(first.tau_se_s) else ""
        rows.append(["tau", f"{first.tau_s * 1e3:.2f}{se} ms",
                     f"equivalent delay, identified in maneuver {first.number}"])
    return rows


def _maneuver_rows(data: ReportData) -> list[list[str]]:
    by_number = {p.number: p for p in data.maneuvers}
    rows = []
    for w in data.windows:
        p = by_number.get(w.number) if w.accepted else None
        gains = ", ".join(f"{g:+.4f}" for g in p.gains) if p else ""
        metrics = ", ".join(_pm(float(v), float(s)) for v, s in
                            zip(p.metrics, p.metric_sigmas, strict=True)) if p else ""
        rows.append([str(w.number), w.role, f"{w.t0_s:.2f}-{w.t1_s:.2f}", gains, metrics,
                     "used" if w.accepted else f"not used: {w.reason}"])
    return rows


_CSS = ("body{font-family:sans-serif;max-width:1200px;margin:2em auto;color:#222}"
        "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;"
        "padding:3px 8px;font-size:90%;text-align:left}th{background:#eee}"
        "img{max-width:100%;border:1px solid #ddd}figure{margin:2em 0}pre{background:#f6f6f6;"
        "padding:1em;overflow-x:auto}")


def html_page(data: ReportData, pngs: Mapping[str, bytes], notes: Sequence[str] = ()) -> str:
    """One self-contained HTML page: status, final table, maneuvers, figures (embedded PNG,
    each also linked to its file name in :data:`FIGURE_FILES`), and notes."""
    e = html.escape
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>groundtune report: "
             f"{e(data.title)}</title><style>{_CSS}</style></head><body>",
             f"<h1>groundtune session report: {e(data.title)}</h1>",
             f"<p>journal <code>{e(data.source)}</code></p><p><b>{e(data.status)}</b></p>",
             "<h2>Final values (±2σ)</h2>",
             _table(["quantity", "value", "note"], _final_rows(data)),
             "<h2>Maneuvers</h2>",
             _table(["#", "role", "window [s]", " ".join(data.gain_names),
                     " ".join(data.metric_names) + " (±2σ)", "estimate"], _maneuver_rows(data))]
    if data.summary_text:
        parts.append(f"<h2>Summary</h2><pre>{e(data.summary_text)}</pre>")
    for key, png in pngs.items():
        name = FIGURE_FILES[key]
        b64 = base64.b64encode(png).decode("ascii")
        parts.append(f"<figure id='{key}'><a href='{name}'><img alt='{name}' "
                     f"src='data:image/png;base64,{b64}'></a>"
                     f"<figcaption>{e(_CAPTIONS[key])} (<a href='{name}'>{name}</a>)"
                     "</figcaption></figure>")
    if notes:
        parts.append("<h2>Notes</h2><ul>" + "".join(f"<li>{e(n)}</li>" for n in notes) + "</ul>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(data: ReportData, out_dir: str | Path, series: Series | None = None,
                 *, notes: Sequence[str] = ()) -> ReportFiles:
    """Render Figs. 4-8 to PNG in ``out_dir`` and write ``report.html`` beside them.

    Fig. 4 needs ``series``; without it, it is skipped and the reason added to the notes.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    builders = {"fig5": figure_splane, "fig6": figure_theta, "fig7": figure_metrics,
                "fig8": figure_gains}
    all_notes = list(notes)
    pngs: dict[str, bytes] = {}
    if series is not None:
        pngs["fig4"] = render_png(figure_time_histories(data, series))
    elif not notes:
        all_notes.append("Fig. 4 skipped: no recorded signals given")
    for key, build in builders.items():
        pngs[key] = render_png(build(data))
    paths: dict[str, Path] = {}
    for key, png in pngs.items():
        paths[key] = out / FIGURE_FILES[key]
        paths[key].write_bytes(png)
    page = out / "report.html"
    page.write_text(html_page(data, pngs, all_notes), encoding="utf-8")
    return ReportFiles(paths, page, tuple(all_notes))
