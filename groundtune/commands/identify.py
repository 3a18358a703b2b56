"""``groundtune identify FILE``: identify delay, short-period LOES and metrics from a CSV file.

The file format is that of :mod:`groundtune.session.csvio`. The identification settings come
from one place (:mod:`groundtune.commands._id_settings`): ``--scenario``, else the session
journal beside the file, else the default scenario; the report's first line (the JSON's
``settings``) names them. Bad files (missing column, non-monotonic
time, NaN, too short for the band) raise :class:`~groundtune.errors.DataError`, which the CLI
prints as one line with exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import numpy as np

from groundtune.commands._id_settings import (
    add_settings_arguments,
    describe,
    resolve_settings,
    settings_dict,
)
from groundtune.core.identify import Identification, identify
from groundtune.session.csvio import read_record

__all__ = ["register", "run_identify", "format_report"]


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``identify`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "identify",
        help="identify delay, short-period LOES and metrics from a CSV record",
        description="Identify the equivalent delay, the short-period LOES theta = [L_alpha, "
        "L_q, L_eta, M_alpha, M_q, M_eta] with cov(theta), and the metrics gamma with R, "
        "from a CSV file with columns t (s), alpha (rad), q (rad/s), az (g, down positive), "
        "eta (rad), delta (rad). The identification settings (method, band, delay, "
        "covariance) are those of --scenario, else of the session journal beside the file, "
        "else of the default scenario; single keys can be overridden.",
    )
    parser.add_argument("file", metavar="FILE", help="CSV record")
    parser.add_argument(
        "--v0",
        type=float,
        default=None,
        metavar="M_S",
        help="trim airspeed [m/s] (default: the file's '# v0_m_s = ...' line)",
    )
    add_settings_arguments(parser)
    parser.add_argument(
        "--df",
        type=float,
        default=None,
        metavar="HZ",
        help="frequency step [Hz] (default: the scenario's, harmonics of 1/T)",
    )
    parser.add_argument(
        "--alpha-equation",
        default=None,
        choices=("az", "alpha_dot"),
        help="form of the alpha equation of equation error (default az)",
    )
    parser.add_argument(
        "--eiv",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="errors-in-variables correction for the noise of alpha and q (default: on)",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object (tau, theta, cov, gamma, R, poles)",
    )
    parser.set_defaults(func=run_identify)
    return parser


def run_identify(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status (errors propagate to the CLI).

    The settings come from ``--scenario``, else the journal beside the file, else the default
    scenario (:mod:`groundtune.commands._id_settings`); the first line of the report (the
    ``settings`` object of the JSON) says which.
    """
    record = read_record(args.file, args.v0)
    settings = resolve_settings(args, args.file)
    delay = None
    if settings.options.method == "equation_error" and settings.options.tau_s is None:
        delay = "estimated (one record: nothing to hold; --tau S holds a value)"
    result = identify(record, settings.options)
    text = describe(settings, delay)
    if args.json:
        payload = {"file": str(args.file), "v0_m_s": record.v0_m_s,
                   "settings": settings_dict(settings, text), **result.to_dict()}
        json.dump(payload, sys.stdout)
        sys.stdout.write("\n")
    else:
        sys.stdout.write(text + "\n" + format_report(result) + "\n")
    return 0


def format_report(result: Identification) -> str:
    """Human-readable summary: delay, theta, gamma with their ±2σ bands (labelled, as ``tune``
    and ``replay`` print them), poles."""
    f = result.freq_hz
    lines = [
        f"record {result.duration_s:.3f} s, dt {result.dt_s:.4g} s, {f.size} frequencies "
        f"{f[0]:.4g}-{f[-1]:.4g} Hz",
        f"tau = {result.delay.tau_s:.5f} ± {2 * result.delay.se_s:.5f} s (2σ, "
        f"{'estimated' if result.delay.estimated else 'held'})",
    ]
    se = np.sqrt(np.diag(result.loes.cov))
    for name, value, s in zip(result.loes.names, result.loes.theta, se, strict=True):
        lines.append(f"  {name:>8} = {value:>10.4f} ± {2 * s:.4f} (2σ)")
    gse = np.sqrt(np.diag(result.metrics.cov))
    for name, value, s in zip(result.metrics.names, result.metrics.values, gse, strict=True):
        lines.append(f"  {name:>14} = {value:>9.4f} ± {2 * s:.4f} (2σ)")
    poles = ", ".join(f"{p.real:.3f}{p.imag:+.3f}j" for p in result.loes.poles)
    lines.append(f"  poles: {poles} rad/s")
    return "\n".join(lines)
