"""Black-box truth of a running autopilot's pitch-attitude loop at given gains.

The truth of the attitude metric set (theta/theta_cmd as a second-order equivalent system with
delay) for an autopilot whose control law we do not know: the loop is **measured** and the
measurement is **matched**, with no estimator of groundtune's in between.

Two ways to reach the autopilot:

- ``--surrogate`` (in process): the scenario's surrogate personality (ArduPlane- or PX4-style
  loop in :mod:`sitl_bridge.personalities`) in the noise-free, calm-air nonlinear simulation
  (:func:`groundtune.evaluation.attitude_truth.measure_attitude_truth`: the definition the
  surrogate's sessions are judged by).
- ``--connect URL`` (over MAVLink): any running autopilot that speaks the scenario's profile:
  real ArduPlane or PX4 SITL flying our physics (``python -m sitl_bridge ardupilot-physics`` /
  ``px4-hil``, calm air, no noise of ours, except PX4's required minimum), or the surrogate
  served by ``sitl_bridge serve``. The named gains are written (PARAM_SET, echo verified), the
  scenario's mode is set (DO_SET_MODE, confirmed by HEARTBEAT), and the scenario's own multisine
  is played from the ground station as a **periodic** stick (RC_CHANNELS_OVERRIDE for
  ArduPilot, MANUAL_CONTROL for PX4, paced on vehicle time) ``periods`` times in a row after a
  faded-in pre-roll; the first ``discard`` periods are dropped. The response at each excited
  harmonic is the ratio of the DFTs of the *reported* pitch attitude (ATTITUDE.pitch) and of the
  pitch demand the autopilot formed from the *reported* stick (RC_CHANNELS.chan2 / the
  MANUAL_CONTROL echo) over the periods kept, a linear trend removed. Afterwards the stick is
  released, the mode and the gains are restored. In lock-step with our physics the vehicle's
  clock is the physics clock, so the load of the machine changes nothing but the wall time.

Both are matched by the same estimator-free fit
(:func:`groundtune.evaluation.attitude_truth.match_second_order`: the MIL-STD-1797A mismatch
cost on the excited harmonics, free delay). ``period_spread`` (the largest relative change of
the response between the first and the last period kept) says whether the loop was in steady
state and how much noise was left.

Usage::

    python bench/firmware_truth.py --scenario scenarios/arduplane_pitch.toml --surrogate \
        --gain PTCH_RATE_P=0.13 --gain PTCH2SRV_TCONST=0.43
    python bench/firmware_truth.py --scenario scenarios/arduplane_pitch.toml \
        --connect tcp:127.0.0.1:5760 --gain PTCH_RATE_P=0.13 --gain PTCH2SRV_TCONST=0.43

Prints one JSON object, then a table. Never asserts anything.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from groundtune.core.excitation import ExcitationSignal, generate
from groundtune.core.maneuvers import Window
from groundtune.errors import LinkError, ScenarioError
from groundtune.evaluation.attitude_truth import match_second_order, measure_attitude_truth
from groundtune.session.scenario import Scenario, load_scenario

__all__ = ["BlackBoxTruth", "LinkSession", "open_link", "periodic_signal",
           "response_at_harmonics", "measure_surrogate", "measure_over_link", "main"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
STICK_STEP_S = 0.02  # vehicle seconds between stick frames (the ground station's 50 Hz)
_PREROLL_S = 4.5  # faded-in periodic pre-roll before the first period


@dataclass(frozen=True)
class BlackBoxTruth:
    """The matched theta/theta_cmd equivalent system of one measured loop at named gains."""

    source: str
    gains: dict[str, float]
    zeta: float
    omega_n_rad_s: float
    tau_s: float
    gain: float
    cost_per_point: float
    periods: int
    discard: int
    period_s: float
    period_spread: float
    harmonics: int
    band_hz: tuple[float, float]
    wall_s: float

    def relative_error(self, targets: Mapping[str, float]) -> dict[str, float]:
        """metric / target - 1 for each named target (zeta, omega_n_rad_s)."""
        values = {"zeta": self.zeta, "omega_n_rad_s": self.omega_n_rad_s}
        return {name: values[name] / float(t) - 1.0 for name, t in targets.items()}


def _band(scenario: Scenario) -> tuple[float, float]:
    e, ident = scenario.excitation, scenario.identification
    return (max(float(ident["band_hz"][0]), float(e["f_min_hz"])),
            min(float(ident["band_hz"][1]), float(e["f_max_hz"])))


def periodic_signal(one: ExcitationSignal, periods: int) -> ExcitationSignal:
    """``one`` (a period that starts and ends at zero) played ``periods`` times in a row."""
    if periods < 1:
        raise ScenarioError(f"periods must be >= 1, got {periods!r}")
    dt = float(one.t_s[1] - one.t_s[0])
    u = np.concatenate([np.tile(one.u_rad[:-1], periods), [0.0]])
    t = np.arange(u.size, dtype=np.float64) * dt
    return ExcitationSignal(t, np.asarray(u, dtype=np.float64), one.spec, one.freqs_hz)


def _detrend(x: FloatArray, t: FloatArray) -> FloatArray:
    basis = np.column_stack([np.ones_like(t), t - t.mean()])
    return np.asarray(x - basis @ np.linalg.lstsq(basis, x, rcond=None)[0], dtype=np.float64)


def _ratio(t: FloatArray, u: FloatArray, y: FloatArray, freq: FloatArray) -> ComplexArray:
    e = np.exp(-2j * np.pi * np.outer(freq, t))
    return np.asarray((e @ _detrend(y, t)) / (e @ _detrend(u, t)), dtype=np.complex128)


def response_at_harmonics(t_s: FloatArray, cmd: FloatArray, theta: FloatArray,
                          freq_hz: FloatArray, period_s: float, periods: int
                          ) -> tuple[ComplexArray, float]:
    """theta/cmd at ``freq_hz`` over ``periods`` whole periods starting at ``t_s[0]``, and the
    period spread max |G_last - G_first| / |G| (0 with one period)."""
    t = np.asarray(t_s, dtype=np.float64) - float(t_s[0])
    inside = t < periods * period_s - 1e-9
    t, u, y = t[inside], np.asarray(cmd)[inside], np.asarray(theta)[inside]
    g = _ratio(t, u, y, freq_hz)
    if periods < 2:
        return g, 0.0
    first = t < period_s - 1e-9
    last = t >= (periods - 1) * period_s - 1e-9
    g1 = _ratio(t[first], u[first], y[first], freq_hz)
    g2 = _ratio(t[last], u[last], y[last], freq_hz)
    return g, float(np.max(np.abs(g2 - g1) / np.abs(g)))


def measure_surrogate(scenario: Scenario, gains: Mapping[str, float], *,
                      periods: int = 4) -> BlackBoxTruth:
    """The scenario's surrogate personality in process (noise-free, calm air, first period
    dropped)."""
    wall = time.monotonic()
    t = measure_attitude_truth(scenario, gains, periods=periods)
    return BlackBoxTruth("surrogate in process", dict(gains), t.zeta, t.omega_n_rad_s, t.tau_s,
                         t.gain, t.cost_per_point, periods, 1,
                         float(scenario.excitation["duration_s"]), float("nan"),
                         int(t.freq_hz.size), _band(scenario), time.monotonic() - wall)


@dataclass
class LinkSession:
    """The ground station's pieces of one MAVLink connection (profile, params, telemetry)."""

    conn: Any
    params: Any
    tel: Any
    link: Any


#: vehicle seconds between read reports: a SITL that waits for them (lead >= 2 reports) keeps
#: the ground station's stick within a few 20-ms frames of its schedule however busy we are
READ_REPORT_EVERY_S = 0.02


def open_link(url: str, scenario: Scenario, say: Callable[[str], None],
              timeout_s: float, report_reads: bool = False) -> LinkSession:
    from groundtune.link.connection import Connection
    from groundtune.link.params_io import ParamIO
    from groundtune.link.profiles import load_profile
    from groundtune.link.telemetry import Telemetry
    from groundtune.session.autopilot_link import AutopilotLink

    prof = load_profile(scenario.vehicle["profile"])
    conn = Connection(url)
    try:
        info = conn.wait_vehicle(timeout_s=timeout_s)
        params = ParamIO(conn, prof.param_encoding)
        tel = Telemetry(prof, params.read_calibration(prof.calibration_params()),
                        system_id=conn.target_system)
        conn.add_listener(tel.feed)
        if report_reads:  # a SITL served with --wait-for-reader waits for what we read
            from groundtune.session.builtin_sitl import ReadReporter

            conn.add_listener(ReadReporter(conn, every_s=READ_REPORT_EVERY_S))
        conn.request_streams(prof.streams_hz)
        link = AutopilotLink(conn, params, tel, scenario, say=say)
    except BaseException:
        conn.close()
        raise
    say(f"connected to {url}: {info}")
    return LinkSession(conn, params, tel, link)


def _fly_periodic(s: LinkSession, signal: ExcitationSignal, timeout_s: float) -> float:
    """Play ``signal`` from the next vehicle second (after the pre-roll); the start time [s]."""
    s.link.drain()
    s.conn.pump(0.5)
    now = s.tel.latest_time_s
    if now is None:
        raise LinkError("no timestamped telemetry from the vehicle: its clock is unknown")
    t0 = now + _PREROLL_S + 0.5
    s.link.stream(now, (signal, t0))
    end = t0 + float(signal.t_s[-1]) + 0.5
    wall_end = time.monotonic() + timeout_s
    while (s.tel.latest_time_s or 0.0) < end:
        if time.monotonic() > wall_end:
            raise LinkError(f"vehicle time reached {(s.tel.latest_time_s or 0.0):.1f} s of "
                            f"{end:.1f} s in {timeout_s:g} s wall: is it running?")
        s.conn.pump(0.05)
    return t0


def measure_over_link(url: str, scenario: Scenario, gains: Mapping[str, float], *,
                      periods: int = 4, discard: int = 1, timeout_s: float = 600.0,
                      say: Callable[[str], None] = print,
                      report_reads: bool = False) -> BlackBoxTruth:
    """Measure a running autopilot over MAVLink (module docstring); gains and mode restored.
    ``report_reads``: send the read reports of ``sitl_bridge serve --wait-for-reader`` (then
    a stalled ground station holds the SITL's clock instead of delivering the stick late)."""
    if not 0 <= discard < periods:
        raise ScenarioError(f"need 0 <= discard < periods, got {discard!r}, {periods!r}")
    wall = time.monotonic()
    s = open_link(url, scenario, say, timeout_s=min(timeout_s, 30.0),
                  report_reads=report_reads)
    before: dict[str, float] = {}
    try:
        before = {name: s.params.read(name) for name in gains}
        for name, value in gains.items():
            s.params.write(name, float(value))
        s.link.prepare()
        one = generate(scenario.excitation_spec(), STICK_STEP_S)
        signal = periodic_signal(one, periods)
        period = float(one.t_s[-1])
        t0 = _fly_periodic(s, signal, timeout_s)
        rec = s.link.record(Window(t0 + discard * period, t0 + periods * period), STICK_STEP_S)
    finally:
        _restore(s, before, say)
    lo, hi = _band(scenario)
    freq = np.asarray([f for f in one.freqs_hz if lo - 1e-9 <= f <= hi + 1e-9])
    h, spread = response_at_harmonics(rec.t_s, rec.theta_cmd_rad, rec.theta_rad, freq,
                                      period, periods - discard)
    m = match_second_order(freq, h, tuple(sorted(gains.items())))
    return BlackBoxTruth(f"over MAVLink {url}", dict(gains), m.zeta, m.omega_n_rad_s, m.tau_s,
                         m.gain, m.cost_per_point, periods, discard, period, spread,
                         int(freq.size), (lo, hi), time.monotonic() - wall)


def _restore(s: LinkSession, before: Mapping[str, float], say: Callable[[str], None]) -> None:
    try:
        s.link.release(s.tel.latest_time_s or 0.0)
        s.link.restore()
        for name, value in before.items():
            s.params.write(name, value)
    except Exception as err:  # report, never hide the measurement's own error
        say(f"could not restore the vehicle completely: {err}")
    finally:
        s.conn.close()


def _gain(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        if not sep or not name:
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}") from None


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", required=True, help="an autopilot scenario TOML")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--surrogate", action="store_true",
                       help="the scenario's surrogate personality, in process")
    where.add_argument("--connect", metavar="URL", help="a running autopilot (MAVLink URL)")
    p.add_argument("--gain", type=_gain, action="append", default=[], metavar="NAME=VALUE",
                   help="a gain to measure at (default: the scenario's start values)")
    p.add_argument("--periods", type=int, default=4, help="periods played (default 4)")
    p.add_argument("--discard", type=int, default=1, help="periods dropped (default 1; link)")
    p.add_argument("--timeout", type=float, default=600.0, help="wall seconds (link)")
    p.add_argument("--report-reads", action="store_true",
                   help="send read reports (link to `sitl_bridge serve --wait-for-reader`)")
    return p


def _say(text: str) -> None:
    print(text, file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    scenario = load_scenario(Path(args.scenario))
    gains = dict(args.gain) or {g.name: g.start for g in scenario.gains}
    if args.surrogate:
        truth = measure_surrogate(scenario, gains, periods=args.periods)
    else:
        truth = measure_over_link(args.connect, scenario, gains, periods=args.periods,
                                  discard=args.discard, timeout_s=args.timeout, say=_say,
                                  report_reads=args.report_reads)
    targets = {m.name: m.target for m in scenario.metrics}
    out = asdict(truth) | {"scenario": scenario.name, "targets": targets,
                           "relative_error": truth.relative_error(targets)}
    if math.isnan(truth.period_spread):  # in process: not measured (strict JSON has no NaN)
        out["period_spread"] = None
    print(json.dumps(out, indent=2))
    print(f"{'metric':<16}{'truth':>10}{'target':>10}{'error':>9}")
    for name, err in out["relative_error"].items():
        print(f"{name:<16}{getattr(truth, name):>10.4f}{targets[name]:>10.4f}{err:>+9.2%}")
    spread = ("n/a" if math.isnan(truth.period_spread) else f"{truth.period_spread:.2%}")
    print(f"tau {truth.tau_s * 1000:.1f} ms, cost/point {truth.cost_per_point:.3g}, period "
          f"spread {spread}, {truth.harmonics} harmonics, "
          f"{truth.wall_s:.1f} s wall ({truth.source})")
    return 0 if all(math.isfinite(v) for v in (truth.zeta, truth.omega_n_rad_s)) else 1


if __name__ == "__main__":
    raise SystemExit(main())
