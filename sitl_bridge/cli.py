"""``python -m sitl_bridge``: the SITL command line.

Subcommands:

- ``trim [--airspeed M_S] [--altitude M] [--json]``: the straight-and-level trim (α, δe,
  throttle) and the open-loop modes (short period, phugoid, Dutch roll, roll, spiral);
- ``truth --gains KA KQ [excitation/identification options] [--json]``: the truth oracle;
- ``serve ...``: the MAVLink vehicle (``sitl_bridge.server.cli``); also what runs when no
  subcommand is given.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from sitl_bridge.config import SimConfig
from sitl_bridge.model.linearization import AirframeModes, Mode, airframe_modes, linearize
from sitl_bridge.sim import default_plant, default_trim

__all__ = ["main", "build_parser", "trim_report", "truth_report"]

SUBCOMMANDS = ("trim", "truth", "serve")


def _mode_dict(mode: Mode) -> dict[str, float]:
    return {"omega_n_rad_s": mode.omega_n, "zeta": mode.zeta,
            "time_constant_s": mode.time_constant_s}


def _modes_dict(modes: AirframeModes) -> dict[str, dict[str, float]]:
    return {name: _mode_dict(getattr(modes, name))
            for name in ("short_period", "phugoid", "dutch_roll", "roll", "spiral")}


def trim_report(airspeed_m_s: float, altitude_m: float) -> dict[str, Any]:
    """Trim and open-loop modes as a JSON-ready dictionary (SI, plus degrees for reading)."""
    trim = default_trim(airspeed_m_s, altitude_m)
    modes = airframe_modes(linearize(default_plant(), trim))
    return {
        "airspeed_m_s": trim.airspeed_m_s, "altitude_m": trim.altitude_m,
        "alpha_rad": trim.alpha_rad, "alpha_deg": math.degrees(trim.alpha_rad),
        "delta_trim_rad": trim.delta_trim_rad, "delta_trim_deg": math.degrees(trim.delta_trim_rad),
        "throttle": trim.throttle, "thrust_n": trim.thrust_n, "residual": trim.residual,
        "modes": _modes_dict(modes),
    }


def truth_report(args: argparse.Namespace) -> dict[str, Any]:
    """The truth oracle for the parsed ``truth`` options, JSON-ready."""
    from groundtune.core.excitation import ExcitationSpec
    from groundtune.core.identify import IdentifyOptions
    from sitl_bridge.truth import truth

    cfg = SimConfig(airspeed_m_s=args.airspeed, altitude_m=args.altitude)
    exc = ExcitationSpec(args.shape, math.radians(args.amplitude_deg), args.duration,
                         args.band[0], args.band[1])
    opts = IdentifyOptions(band_hz=(args.band[0], args.band[1]), tau_s=args.tau)
    res = truth(args.gains[0], args.gains[1], config=cfg, excitation=exc, options=opts,
                lead_s=args.lead, tail_s=args.tail)
    fr = res.fr_match
    return {
        "k_alpha": res.k_alpha, "k_q": res.k_q,
        "zeta": res.metrics[0], "omega_n_rad_s": res.metrics[1], "tau_s": res.tau_s,
        "theta": dict(zip(res.theta_names, res.theta, strict=True)),
        "poles": [[p.real, p.imag] for p in res.poles], "error": res.error,
        "fr_match": {"zeta": fr.zeta, "omega_n_rad_s": fr.omega_n, "tau_s": fr.tau_s,
                     "cost": fr.cost},
        "open_loop": _modes_dict(res.open_loop),
        "excitation": {"shape": exc.shape, "amplitude_rad": exc.amplitude_rad,
                       "duration_s": exc.duration_s, "band_hz": list(args.band)},
    }


def _print(report: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(report, indent=2))
        return
    for key, value in report.items():
        if isinstance(value, dict):
            print(f"{key}:")
            for k, v in value.items():
                print(f"  {k:16s} {v}")
        else:
            print(f"{key:18s} {value}")


def _add_condition(p: argparse.ArgumentParser) -> None:
    p.add_argument("--airspeed", type=float, default=24.384, help="true airspeed [m/s]")
    p.add_argument("--altitude", type=float, default=304.8, help="altitude [m]")
    p.add_argument("--json", action="store_true", help="print JSON")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (with ``serve`` when sitl_bridge.server.cli is present)."""
    parser = argparse.ArgumentParser(prog="sitl_bridge", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command")
    p_trim = sub.add_parser("trim", help="trim and open-loop modes")
    _add_condition(p_trim)
    p_trim.set_defaults(func=lambda a: _print(trim_report(a.airspeed, a.altitude), a.json))
    p_truth = sub.add_parser("truth", help="truth oracle (closed-loop LOES) at given gains")
    _add_condition(p_truth)
    p_truth.add_argument("--gains", type=float, nargs=2, required=True, metavar=("KA", "KQ"),
                         help="k_alpha [rad/rad] and k_q [s]")
    p_truth.add_argument("--shape", default="multisine",
                         choices=("multisine", "sweep", "3211", "doublet"))
    p_truth.add_argument("--amplitude-deg", type=float, default=1.0)
    p_truth.add_argument("--duration", type=float, default=10.0, help="excitation length [s]")
    p_truth.add_argument("--band", type=float, nargs=2, default=(0.1, 2.0),
                         metavar=("FMIN", "FMAX"), help="band [Hz] of excitation and fit")
    p_truth.add_argument("--tau", type=float, default=None, help="hold the delay [s]")
    p_truth.add_argument("--lead", type=float, default=1.0)
    p_truth.add_argument("--tail", type=float, default=1.0)
    p_truth.set_defaults(func=lambda a: _print(truth_report(a), a.json))
    try:
        from sitl_bridge.server import cli as server_cli
    except ImportError:  # the MAVLink server is optional for trim/truth
        pass
    else:
        server_cli.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; with no subcommand it runs ``serve``."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    if not args_in or (args_in[0] not in SUBCOMMANDS and args_in[0] not in ("-h", "--help")):
        args_in = ["serve", *args_in]
    parser = build_parser()
    args = parser.parse_args(args_in)
    if getattr(args, "func", None) is None:
        parser.error("the serve subcommand is not available (sitl_bridge.server.cli missing)")
    result = args.func(args)
    return int(result) if isinstance(result, int) else 0
