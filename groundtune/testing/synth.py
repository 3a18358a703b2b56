"""A synthetic recorded flight with known truth, as MAVLink frames in the SITL's mapping.

A linear short-period model (known derivatives and a pure input delay) flies multisine stick
maneuvers; its sampled signals are encoded exactly as the SITL profile expects (AOA_SSA in deg,
ATTITUDE, SCALED_IMU in mG, RC_CHANNELS / SERVO_OUTPUT_RAW in µs, NAMED_VALUE_INT "EXC_ID",
VFR_HUD) and can be written as a .tlog. Used by tests and the replay benchmark; the samples are
returned beside the frames so that tests score against the truth, not against the reader.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from groundtune.link._mav import mavlink, new_codec
from groundtune.link.tlog import TlogWriter

__all__ = ["SynthConfig", "SynthFlight", "synth_flight", "write_synth_tlog"]

FloatArray = NDArray[np.float64]
G0 = 9.80665


@dataclass(frozen=True)
class SynthConfig:
    """Flight settings (times in vehicle seconds)."""

    duration_s: float = 30.0
    rate_hz: float = 50.0
    maneuvers: tuple[tuple[float, float], ...] = ((4.0, 14.0), (18.0, 28.0))
    amplitude_rad: float = math.radians(2.0)
    tau_s: float = 0.05
    v0_m_s: float = 24.384
    alpha_trim_rad: float = 0.05
    # alpha' = za*a + q + zd*d ; q' = ma*a + mq*q + md*d  (deltas from trim)
    za: float = -3.0
    zd: float = -0.3
    ma: float = -40.0
    mq: float = -4.0
    md: float = -30.0
    noise: float = 0.0
    seed: int = 0
    boot_unix_s: float = 1.8e9
    link_latency_s: float = 0.004


@dataclass(frozen=True)
class SynthFlight:
    """The frames (ground time, bytes) and the true signals at the sample times."""

    frames: list[tuple[float, bytes]]
    t_s: FloatArray
    truth: dict[str, FloatArray] = field(default_factory=dict)


def _stick(cfg: SynthConfig, t: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Multisine stick and the excitation number (0 outside maneuvers)."""
    eta, exc = np.zeros_like(t), np.zeros_like(t)
    freqs = np.array([0.3, 0.5, 0.8, 1.2, 1.7])
    phases = np.array([0.0, 1.1, 2.3, 0.7, 4.0])
    for k, (t0, t1) in enumerate(cfg.maneuvers):
        on = (t >= t0) & (t < t1)
        x = np.sum(np.sin(2 * np.pi * freqs[:, None] * (t[on] - t0) + phases[:, None]), axis=0)
        eta[on] = cfg.amplitude_rad * x / len(freqs) * 2.0
        exc[on] = k + 1
    return eta, exc


def _simulate(cfg: SynthConfig, t: FloatArray) -> dict[str, FloatArray]:
    sub = 8
    dt = 1.0 / (cfg.rate_hz * sub)
    tf = (np.arange(t.size * sub) * dt).astype(np.float64)
    eta_f, _ = _stick(cfg, tf)
    delta_f, _ = _stick(cfg, tf - cfg.tau_s)
    a = np.array([[cfg.za, 1.0], [cfg.ma, cfg.mq]])
    b = np.array([cfg.zd, cfg.md])
    x = np.zeros(2)
    xs = np.empty((tf.size, 2))
    for i in range(tf.size):
        xs[i] = x
        x = x + dt * (a @ x + b * delta_f[i])  # forward Euler at 400 Hz
    alpha, q = xs[::sub, 0], xs[::sub, 1]
    delta = delta_f[::sub]
    az = -1.0 + cfg.v0_m_s / G0 * (cfg.za * alpha + cfg.zd * delta)
    return {"alpha_rad": alpha + cfg.alpha_trim_rad, "q_rad_s": q, "az_g": az,
            "eta_rad": eta_f[::sub], "delta_rad": delta}


def _pwm(angle: FloatArray) -> FloatArray:
    """SITL mapping with MIN/TRIM/MAX 1000/1500/2000 and 25° full range (pwm > trim = nose up)."""
    return np.round(1500.0 - angle / math.radians(25.0) * 500.0)


def synth_flight(cfg: SynthConfig = SynthConfig()) -> SynthFlight:
    """Simulate and encode the flight (see the module doc)."""
    n = int(round(cfg.duration_s * cfg.rate_hz))
    t = (np.arange(n) + 1) / cfg.rate_hz
    truth = _simulate(cfg, t)
    rng = np.random.default_rng(cfg.seed)
    if cfg.noise > 0:
        for k, s in (("alpha_rad", 2e-3), ("q_rad_s", 5e-3), ("az_g", 1e-2)):
            truth[k] = truth[k] + cfg.noise * s * rng.standard_normal(n)
    _, exc = _stick(cfg, t)
    truth["eta_pwm"], truth["delta_pwm"] = _pwm(truth["eta_rad"]), _pwm(truth["delta_rad"])
    truth["excitation_id"] = exc
    codec = new_codec(1, 1)
    frames: list[tuple[float, bytes]] = []

    def put(ground_s: float, msg: mavlink.MAVLink_message) -> None:
        frames.append((ground_s, bytes(msg.pack(codec))))
        codec.seq = (codec.seq + 1) % 256

    put(cfg.boot_unix_s, codec.heartbeat_encode(1, 0, 0, 0, 4, 3))
    for i, name in enumerate(("RC2_MIN", "RC2_TRIM", "RC2_MAX", "STK_ELEV_MAX")):
        value = (1000.0, 1500.0, 2000.0, 25.0)[i]
        put(cfg.boot_unix_s, codec.param_value_encode(name.encode(), value, 9, 4, i))
    for i in range(n):
        _encode_tick(cfg, put, codec, t[i], {k: v[i] for k, v in truth.items()}, i)
    return SynthFlight(frames, t, truth)


def _encode_tick(
    cfg: SynthConfig, put: Callable[[float, Any], None], codec: Any, t: float,
    s: dict[str, float], i: int,
) -> None:
    g = cfg.boot_unix_s + t + cfg.link_latency_s
    ms, us = int(round(t * 1000)), int(round(t * 1e6))
    put(g, codec.attitude_encode(ms, 0.0, s["alpha_rad"], 0.0, 0.0, s["q_rad_s"], 0.0))
    put(g, codec.aoa_ssa_encode(us, math.degrees(s["alpha_rad"]), 0.0))
    put(g, codec.scaled_imu_encode(ms, 0, 0, int(round(s["az_g"] * 1000)), 0, 0, 0, 0, 0, 0))
    put(g, codec.rc_channels_encode(ms, 4, 1500, int(s["eta_pwm"]), 1500, 1500,
                                    *([0] * 14), 255))
    put(g, codec.servo_output_raw_encode(us & 0xFFFFFFFF, 0, 1500, int(s["delta_pwm"]),
                                         1500, 1500, 0, 0, 0, 0))
    if i % 5 == 0:
        put(g, codec.named_value_int_encode(ms, b"EXC_ID", int(s["excitation_id"])))
        put(g, codec.vfr_hud_encode(cfg.v0_m_s, cfg.v0_m_s, 0, 50, 100.0, 0.0))
    if i % 50 == 0:
        put(g, codec.heartbeat_encode(1, 0, 0, 0, 4, 3))


def write_synth_tlog(path: str, cfg: SynthConfig = SynthConfig()) -> SynthFlight:
    """Write the synthetic flight to ``path`` as a .tlog and return it."""
    flight = synth_flight(cfg)
    with TlogWriter(path) as log:
        for ground_s, frame in flight.frames:
            log.write_frame(frame, ground_s)
    return flight
