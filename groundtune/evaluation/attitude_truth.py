"""Truth of the attitude metric set: theta/theta_cmd of the noise-free nonlinear loop, matched.

For a black-box pitch-attitude loop (the surrogate's ArduPlane- or PX4-style loop, or real
firmware flying our physics) the truth the tuner is judged by is estimator-free:

1. **Measure** the frequency response on the noise-free, calm-air nonlinear simulation with the
   named gains set, in the scenario's ``[vehicle] mode``: the scenario's own multisine (its
   harmonics of ``1/T``, phases, amplitude and sign as the ground station flies it: a pitch
   demand, nose up positive) played as a periodic signal ``periods`` times. At several degrees
   of pitch these loops are measurably nonlinear (the speed scaler and airspeed follow the
   motion): the same multisine with another phase set or the opposite sign moves zeta by 2-3 %,
   so the truth is defined on the very input the maneuvers fly; the first period is discarded, the
   ratio of the DFTs of theta and theta_cmd over the whole periods kept is the response at each
   excited harmonic (a least-squares linear trend removed from each signal first). The safety
   pilot is off; the autothrottle holds the speed.
2. **Match** ``K omega_n^2 e^{-s tau} / (s^2 + 2 zeta omega_n s + omega_n^2)`` to it by the
   MIL-STD-1797A mismatch cost (``(20 log10 |G/G_hat|)^2 + 0.01745 (phase error [deg])^2`` summed
   over the points), free delay; the cost per point is reported.

theta_cmd is the pitch demand the autopilot forms from its stick, before any trim offset:
ArduPlane's RC2 path (dead zone, PTCH_LIM_MAX_DEG / PTCH_LIM_MIN_DEG) or PX4's
``-stick * FW_MAN_P_MAX``, computed by the same functions the ground station uses on RC_CHANNELS
/ MANUAL_CONTROL (:mod:`groundtune.protocol.stick_stream`). Deterministic.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from groundtune.core.attitude_es import second_order_response
from groundtune.core.excitation import generate
from groundtune.errors import ScenarioError
from groundtune.evaluation.sim_setup import sim_config
from groundtune.protocol.stick_stream import arduplane_demand_of_pwm, px4_demand_of_x
from groundtune.session.scenario import Scenario

__all__ = ["AttitudeTruth", "measure_attitude_truth", "match_second_order", "demand_of_stick",
           "stick_of_demand"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
PHASE_WEIGHT = 0.01745
_STICK_FULL_RAD = math.radians(25.0)  # the surrogate's stick scale (profiles' range_deg)


@dataclass(frozen=True)
class AttitudeTruth:
    """The matched equivalent system of a measured theta/theta_cmd response."""

    zeta: float
    omega_n_rad_s: float
    tau_s: float
    gain: float
    cost_per_point: float
    freq_hz: FloatArray
    response: ComplexArray
    gains: tuple[tuple[str, float], ...]


def demand_of_stick(autopilot: str, eta_rad: FloatArray, params: Mapping[str, float]) -> FloatArray:
    """The pitch demand [rad] the autopilot forms from the surrogate's stick eta (push +)."""
    eta = np.asarray(eta_rad, dtype=np.float64)
    if autopilot == "arduplane":
        trim = float(params["RC2_TRIM"])
        n = np.clip(-eta / _STICK_FULL_RAD, -1.0, 1.0)
        n = -n if params.get("RC2_REVERSED", 0.0) else n
        span = np.where(n >= 0, float(params["RC2_MAX"]) - trim, trim - float(params["RC2_MIN"]))
        return arduplane_demand_of_pwm(np.round(trim + n * span), params)
    if autopilot == "px4":
        return px4_demand_of_x(np.round(1000.0 * eta / _STICK_FULL_RAD), params)
    raise ScenarioError(f"attitude truth needs autopilot arduplane or px4, got {autopilot!r}")


def stick_of_demand(autopilot: str, demand_rad: FloatArray,
                    params: Mapping[str, float]) -> FloatArray:
    """The surrogate's stick eta (push +) that asks for the pitch demand (nose up +): eta =
    -(demand / limit) x 25 deg, the limit PTCH_LIM_MAX_DEG / |PTCH_LIM_MIN_DEG| (ArduPlane) or
    FW_MAN_P_MAX (PX4). The dead zone is ignored here: the demand actually formed is recomputed
    from eta by :func:`demand_of_stick`."""
    d = np.degrees(np.asarray(demand_rad, dtype=np.float64))
    if autopilot == "arduplane":
        limit = np.where(d >= 0, float(params["PTCH_LIM_MAX_DEG"]),
                         abs(float(params["PTCH_LIM_MIN_DEG"])))
        n = np.clip(d / limit, -1.0, 1.0)
        n = -n if params.get("RC2_REVERSED", 0.0) else n
    else:
        n = np.clip(d / float(params["FW_MAN_P_MAX"]), -1.0, 1.0)
    return np.asarray(-n * _STICK_FULL_RAD, dtype=np.float64)


def _detrend(x: FloatArray) -> FloatArray:
    n = np.arange(x.size, dtype=np.float64)
    coef = np.polyfit(n, x, 1)
    return np.asarray(x - np.polyval(coef, n), dtype=np.float64)


def measure_attitude_truth(scenario: Scenario, gains: Mapping[str, float], *,
                           band_hz: tuple[float, float] | None = None,
                           period_s: float | None = None, periods: int = 4,
                           amplitude_deg: float | None = None) -> AttitudeTruth:
    """Measure and match theta/theta_cmd of the scenario's loop at ``gains`` (module doc), in
    the scenario's ``[vehicle] mode`` (the mode the session flies)."""
    from sitl_bridge.sim import Simulation

    e = scenario.excitation
    lo, hi = band_hz or (max(scenario.identification["band_hz"][0], e["f_min_hz"]),
                         min(scenario.identification["band_hz"][1], e["f_max_hz"]))
    period_s = float(e["duration_s"]) if period_s is None else period_s
    amplitude_deg = float(e["amplitude_deg"]) if amplitude_deg is None else amplitude_deg
    mode = {"autopilot_mode": scenario.vehicle["mode"]} if scenario.vehicle["mode"] else {}
    cfg = sim_config(scenario, noise_scale=0.0, turbulence_w20_m_s=0.0, safety_pilot=False, **mode)
    if cfg.autopilot not in ("arduplane", "px4"):
        raise ScenarioError(f"{scenario.name}: [sitl] autopilot must be arduplane or px4 for "
                            f"the attitude truth, got {cfg.autopilot!r}")
    sim = Simulation(cfg, seed=0)
    sim.set_autopilot_params(dict(gains))
    sim.advance(2.0)
    dt = 1.0 / cfg.integration_rate_hz
    spec = dataclasses.replace(scenario.excitation_spec(), duration_s=period_s,
                               amplitude_rad=math.radians(amplitude_deg))
    signal = generate(spec, dt)
    freq = np.asarray([f for f in signal.freqs_hz if lo - 1e-9 <= f <= hi + 1e-9])
    one = stick_of_demand(cfg.autopilot, signal.u_rad[:-1], sim.autopilot_values)
    u = np.tile(one, periods)
    sim.start_input(np.arange(u.size) * dt, u)
    sim.start_recording()
    sim.advance(u.size * dt)
    rec = sim.stop_recording()
    t = np.array([r.t_s for r in rec])
    keep = t >= t[0] + period_s
    t_k = t[keep]
    n_keep = int(round((t_k[-1] - t_k[0]) / period_s)) * period_s
    sel = t_k < t_k[0] + n_keep - 1e-9
    eta = np.array([r.eta_rad for r in rec])[keep][sel]
    theta = np.array([r.pitch_rad for r in rec])[keep][sel]
    cmd = demand_of_stick(cfg.autopilot, eta, sim.autopilot_values)
    h = _ratio(_detrend(cmd), _detrend(theta), t_k[sel] - t_k[0], freq)
    return match_second_order(freq, h, tuple(sorted(gains.items())))


def _ratio(u: FloatArray, y: FloatArray, t: FloatArray, freq: FloatArray) -> ComplexArray:
    e = np.exp(-2j * np.pi * freq[:, None] * t[None, :])
    out: ComplexArray = np.asarray((e @ y) / (e @ u), dtype=np.complex128)
    return out


def match_second_order(freq_hz: FloatArray, response: ComplexArray,
                       gains: tuple[tuple[str, float], ...] = ()) -> AttitudeTruth:
    """Match the second-order command model to a measured response (MIL-STD mismatch cost)."""
    s: ComplexArray = np.asarray(2j * np.pi * np.asarray(freq_hz), dtype=np.complex128)
    w = np.sqrt(PHASE_WEIGHT)

    def resid(p: FloatArray) -> FloatArray:
        ratio = response / second_order_response(s, p[0], p[1], p[2], p[3])
        return np.concatenate([20.0 * np.log10(np.abs(ratio)),
                               w * np.degrees(np.angle(ratio))])

    best = None
    for z0 in (0.4, 0.7, 1.0):
        for w0 in (2.0, 4.0, 8.0):
            fit = least_squares(resid, [z0, w0, 0.05, 1.0],
                                bounds=([0.01, 0.1, 0.0, 0.01], [5.0, 60.0, 1.0, 10.0]))
            if best is None or fit.cost < best.cost:
                best = fit
    assert best is not None
    z, wn, tau, k = (float(v) for v in best.x)
    return AttitudeTruth(z, wn, tau, k, float(2.0 * best.cost / freq_hz.size),
                         np.asarray(freq_hz, dtype=np.float64), response, gains)
