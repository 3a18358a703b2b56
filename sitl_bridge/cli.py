"""``python -m sitl_bridge``: the SITL command line.

Subcommands:

- ``trim [--airspeed M_S] [--altitude M] [--json]``: the straight-and-level trim (α, δe,
  throttle) and the open-loop modes (short period, phugoid, Dutch roll, roll, spiral);
- ``truth [--scenario F | --journal J] [--gains KA KQ | --gain NAME=V ...] [--band F0 F1]
  [--method linear|nonlinear|both] [--json]``: the truth (equivalent-system match of q/η and a_z/η);
- ``ardupilot-physics ...`` / ``px4-hil ...``: the airframe as real firmware's physics
  (:mod:`sitl_bridge.firmware`);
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

SUBCOMMANDS = ("trim", "truth", "serve", "ardupilot-physics", "px4-hil")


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


def _truth_inputs(args: argparse.Namespace) -> tuple[SimConfig, dict[str, float],
                                                      tuple[float, float], float, str]:
    """(config, named gains, band [Hz], amplitude [rad], source) from the truth options."""
    from sitl_bridge.truth import DEFAULT_BAND_HZ
    from sitl_bridge.truth.scenario_settings import truth_settings, truth_settings_from_journal

    gains: dict[str, float] = {}
    journal = getattr(args, "journal", None)
    if args.scenario is not None or journal is not None:
        st = (truth_settings(args.scenario) if args.scenario is not None
              else truth_settings_from_journal(str(journal)))
        cfg, band, amp, source = st.config, st.band_hz, st.amplitude_rad, st.source
        gains.update(st.start_gains)
    else:
        cfg = SimConfig(airspeed_m_s=args.airspeed, altitude_m=args.altitude)
        band, amp, source = DEFAULT_BAND_HZ, math.radians(1.0), "defaults"
    if args.gains is not None:
        gains.update({"SAS_KALPHA": args.gains[0], "SAS_KQ": args.gains[1]})
    for item in args.gain or ():
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise SystemExit(f"--gain needs NAME=VALUE, got {item!r}")
        gains[name] = float(value)
    if args.band is not None:
        band = (args.band[0], args.band[1])
    if args.amplitude_deg is not None:
        amp = math.radians(args.amplitude_deg)
    return cfg, gains, band, amp, source


def _match_dict(m: Any) -> dict[str, Any]:
    return {"zeta": m.zeta, "omega_n_rad_s": m.omega_n, "tau_s": m.tau_s, "cost": m.cost,
            "cost_by_response": dict(m.cost_by_response), "method": m.method,
            "responses": list(m.responses), "band_hz": list(m.band_hz),
            "grid_points": len(m.omega_rad_s),
            "theta": dict(zip(m.parameter_names[:-1], m.theta, strict=True))}


def truth_report(args: argparse.Namespace) -> dict[str, Any]:
    """The truth for the parsed ``truth`` options, JSON-ready.

    The linearized loop (``--method linear``, the default) knows the SAS gains only; other named
    gains need ``--method nonlinear``. ``both`` adds the nonlinear confirmation and the relative
    differences.
    """
    from sitl_bridge.truth import linear_truth, nonlinear_truth, open_loop_model

    cfg, gains, band, amp, source = _truth_inputs(args)
    responses = tuple(args.responses)
    other = sorted(set(gains) - {"SAS_KALPHA", "SAS_KQ"})
    if other and args.method != "nonlinear":
        raise SystemExit(f"the linearized loop knows only SAS_KALPHA and SAS_KQ, got {other}; "
                         "use --method nonlinear for other loops' gains")
    ka, kq = gains.get("SAS_KALPHA", cfg.k_alpha), gains.get("SAS_KQ", cfg.k_q)
    report: dict[str, Any] = {"source": source, "gains": gains, "band_hz": list(band),
                              "responses": list(responses), "delay": "free (matched)",
                              "method": f"equivalent-system match ({args.method} loop)"}
    main_match = None
    if args.method in ("linear", "both"):
        main_match = linear_truth(cfg, band, k_alpha=ka, k_q=kq, responses=responses,
                                  n_points=args.points)
        report["truth"] = _match_dict(main_match)
    if args.method in ("nonlinear", "both"):
        nl = nonlinear_truth(cfg, gains, band, amplitude_rad=amp, responses=responses,
                             n_points=args.points).match
        key = "truth" if main_match is None else "confirmation"
        report[key] = _match_dict(nl) | {"amplitude_deg": math.degrees(amp)}
        if main_match is not None:
            report["relative_difference"] = {
                "zeta": nl.zeta / main_match.zeta - 1.0,
                "omega_n_rad_s": nl.omega_n / main_match.omega_n - 1.0}
    report["open_loop"] = _modes_dict(airframe_modes(open_loop_model(cfg)))
    report["estimator_limit"] = ("a diagnostic of groundtune's identifier, not the truth: "
                                 "python -m groundtune.evaluation.estimator_limit")
    return report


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
    p_truth = sub.add_parser("truth", help="the truth: equivalent-system match of the loop")
    _add_condition(p_truth)
    p_truth.add_argument("--scenario", default=None,
                         help="scenario TOML: band, condition, [sitl], amplitude, start gains")
    p_truth.add_argument("--journal", default=None, metavar="JOURNAL.jsonl",
                         help="the scenario a session flew, from its journal header (when no "
                         "--scenario is given)")
    p_truth.add_argument("--gains", type=float, nargs=2, default=None, metavar=("KA", "KQ"),
                         help="SAS_KALPHA [rad/rad] and SAS_KQ [s]")
    p_truth.add_argument("--gain", action="append", metavar="NAME=VALUE",
                         help="a named vehicle parameter (repeatable; nonlinear method)")
    p_truth.add_argument("--band", type=float, nargs=2, default=None, metavar=("FMIN", "FMAX"),
                         help="band [Hz] (default: the scenario's, else 0.2 2.0)")
    p_truth.add_argument("--responses", nargs="+", default=["q", "az"],
                         choices=("alpha", "q", "az"), help="matched jointly (default q az)")
    p_truth.add_argument("--method", default="linear", choices=("linear", "nonlinear", "both"),
                         help="linearized loop, noise-free nonlinear loop, or both")
    p_truth.add_argument("--amplitude-deg", type=float, default=None,
                         help="nonlinear: peak stick [deg] (default: the scenario's, else 1)")
    p_truth.add_argument("--points", type=int, default=40, help="log-grid points")
    p_truth.set_defaults(func=lambda a: _print(truth_report(a), a.json))
    from sitl_bridge.firmware.cli import register as register_firmware

    register_firmware(sub)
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
