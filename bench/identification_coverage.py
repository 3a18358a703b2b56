"""Monte Carlo coverage of the identifier's +-2 sigma bands against known truth.

A linear short-period LOES with known theta and delay (the paper's open-loop short period,
zeta = 0.80, omega_n = 7.3 rad/s, tau = 0.049 s) is simulated once, noise-free, with a multisine
stick (interpolated input on a fine step); each run adds seeded white sensor noise (the Ultra
Stick 120 levels of ``NoiseLevels``, scaled by ``--noise``) and identifies. Per parameter and per
configuration it reports

- ``bias/sd``: (mean estimate - truth) / Monte Carlo standard deviation,
- ``se/sd``: mean reported standard error / Monte Carlo standard deviation (1 is honest),
- ``cover``: fraction of runs whose +-2 se band contains the truth (0.954 is nominal; with
  300 runs the binomial 95 % band is about +-0.024).

Scenarios: open loop at a 2 deg stick (alpha rms ~1.1 deg), open loop at the paper's alpha
signal-to-noise ratio (alpha rms ~0.6 deg against sigma 0.15 deg), and a closed loop with the
delay held at its true value (the paper's procedure after maneuver 1). Configurations: the alpha
equation from a_z (default) or from the alpha derivative, with or without the errors-in-variables
correction, conventional, coloured-residual or sensor-noise covariance. Then the same against
the SITL (``sitl_bridge``, nonlinear Ultra Stick 120 with actuator and sensors; the truth is its
noise-free truth oracle for the same options), without and with light turbulence
(``--no-sitl`` skips it). Prints one JSON object, then a table.

Run: ``.venv/bin/python bench/identification_coverage.py`` (well under a minute on 2 cores).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.maneuver_stats import Estimates, estimate_each  # noqa: E402
from groundtune.core.excitation import ExcitationSpec, generate  # noqa: E402
from groundtune.core.identify import IdentifyOptions, identify  # noqa: E402
from groundtune.core.loes import THETA_NAMES  # noqa: E402
from groundtune.core.loes_sim import NoiseLevels, add_noise, simulate_loes  # noqa: E402
from groundtune.core.metrics import zeta_omega_n  # noqa: E402

FloatArray = NDArray[np.float64]

THETA_TRUE = np.array([-4.0, 0.98, -0.3, -23.03, -7.68, -60.0])
TAU_TRUE_S = 0.049
NAMES = (*THETA_NAMES, "tau_s", "zeta", "omega_n")


@dataclass(frozen=True)
class Config:
    label: str
    options: IdentifyOptions


@dataclass(frozen=True)
class Scenario:
    label: str
    amplitude_deg: float
    closed_loop: bool
    configs: tuple[Config, ...]


GAINS_CLOSED = (-0.05, 0.06)  # (k_alpha, k_q): elevator feedback of the closed-loop scenario

OPEN_CONFIGS = (
    Config("az, EIV-corrected, coloured (default)", IdentifyOptions()),
    Config("az, EIV-corrected, conventional", IdentifyOptions(coloured=False)),
    Config("az, EIV-corrected, sensor-noise covariance", IdentifyOptions(covariance="sensor")),
    Config("az, plain LS, conventional", IdentifyOptions(eiv_correction=False, coloured=False)),
    Config("az, default, grid 0.02 Hz (finer than 1/T)", IdentifyOptions(df_hz=0.02)),
    Config(
        "az, conventional, grid 0.02 Hz (finer than 1/T)",
        IdentifyOptions(df_hz=0.02, coloured=False),
    ),
    Config("alpha_dot, EIV-corrected, coloured", IdentifyOptions(alpha_equation="alpha_dot")),
    Config(
        "alpha_dot, plain LS, conventional",
        IdentifyOptions(alpha_equation="alpha_dot", eiv_correction=False, coloured=False),
    ),
)
CLOSED_CONFIGS = (
    Config("az, EIV-corrected, coloured (default), tau held", IdentifyOptions(tau_s=TAU_TRUE_S)),
    Config(
        "az, EIV-corrected, sensor-noise covariance, tau held",
        IdentifyOptions(tau_s=TAU_TRUE_S, covariance="sensor"),
    ),
    Config(
        "az, plain LS, conventional, tau held",
        IdentifyOptions(tau_s=TAU_TRUE_S, eiv_correction=False, coloured=False),
    ),
)


def scenarios(amplitude_deg: float) -> tuple[Scenario, ...]:
    """Open loop at the given stick amplitude and at the paper's alpha SNR; closed loop."""
    return (
        Scenario(f"open loop, stick {amplitude_deg} deg", amplitude_deg, False, OPEN_CONFIGS),
        Scenario("open loop, paper alpha SNR (stick 1.13 deg)", 1.13, False, OPEN_CONFIGS),
        Scenario(
            f"closed loop k={GAINS_CLOSED}, stick {amplitude_deg} deg",
            amplitude_deg,
            True,
            CLOSED_CONFIGS,
        ),
    )


def closed_loop_theta(k_alpha: float, k_q: float) -> FloatArray:
    """theta of delta = eta - k_alpha alpha - k_q q around THETA_TRUE (A - B k, B kept)."""
    th = THETA_TRUE.copy()
    th[[0, 1]] -= th[2] * np.array([k_alpha, k_q])
    th[[3, 4]] -= th[5] * np.array([k_alpha, k_q])
    return th


def _one_run(record: Any, options: IdentifyOptions) -> tuple[FloatArray, FloatArray]:
    result = identify(record, options)
    est = np.concatenate([result.loes.theta, [result.delay.tau_s], result.metrics.values])
    se = np.concatenate(
        [
            np.sqrt(np.diag(result.loes.cov)),
            [result.delay.se_s],
            np.sqrt(np.diag(result.metrics.cov)),
        ]
    )
    return est, se


def _summary(est: FloatArray, se: FloatArray, truth: FloatArray) -> dict[str, dict[str, float]]:
    sd = est.std(axis=0, ddof=1)
    inside = np.abs(est - truth) <= 2.0 * se
    out: dict[str, dict[str, float]] = {}
    for i, name in enumerate(NAMES):
        if sd[i] < 1e-12 * max(abs(truth[i]), 1.0):  # held (not estimated): nothing to cover
            continue
        out[name] = {
            "truth": float(truth[i]),
            "mean": float(est[:, i].mean()),
            "bias_over_sd": float((est[:, i].mean() - truth[i]) / sd[i]),
            "rel_bias": float((est[:, i].mean() - truth[i]) / abs(truth[i])),
            "se_over_sd": float(se[:, i].mean() / sd[i]),
            "coverage_2se": float(inside[:, i].mean()),
        }
    return out


def _block(estimates: Estimates, truth: FloatArray) -> dict[str, Any]:
    """One configuration's failures and per-parameter summary."""
    return {"failures": estimates.failed,
            "parameters": _summary(estimates.values, estimates.sigmas, truth)}


def _noise(noise_scale: float) -> NoiseLevels:
    base = NoiseLevels()
    return replace(
        base,
        alpha_rad=base.alpha_rad * noise_scale,
        q_rad_s=base.q_rad_s * noise_scale,
        az_g=base.az_g * noise_scale,
        delta_rad=base.delta_rad * noise_scale,
    )


def run_scenario(
    scenario: Scenario, runs: int, seed: int, noise: NoiseLevels, duration_s: float
) -> dict[str, Any]:
    """All configurations of one scenario on the same noise draws."""
    spec = ExcitationSpec(
        "multisine", float(np.deg2rad(scenario.amplitude_deg)), duration_s, 0.1, 2.0
    )
    gains = GAINS_CLOSED if scenario.closed_loop else (0.0, 0.0)
    theta = closed_loop_theta(*gains) if scenario.closed_loop else THETA_TRUE
    clean = simulate_loes(theta, TAU_TRUE_S, generate(spec, 0.001), dt_s=0.02, gains=gains)
    truth = np.concatenate([theta, [TAU_TRUE_S], zeta_omega_n(theta)])
    configs: dict[str, Any] = {}
    for config in scenario.configs:
        rng = np.random.default_rng(seed)
        noisy = (add_noise(clean, noise, rng) for _ in range(runs))
        one_run = partial(_one_run, options=config.options)
        configs[config.label] = _block(estimate_each(noisy, one_run), truth)
    return {
        "alpha_rms_deg": float(np.rad2deg(np.std(clean.alpha_rad))),
        "gains": list(gains),
        "configs": configs,
    }


def run(
    runs: int, seed: int, noise_scale: float, duration_s: float, amplitude_deg: float = 2.0
) -> dict[str, Any]:
    """Run the Monte Carlo for every scenario and configuration."""
    noise = _noise(noise_scale)
    return {
        "runs": runs,
        "seed": seed,
        "noise_scale": noise_scale,
        "duration_s": duration_s,
        "excitation": "multisine 0.1-2 Hz, 1 s lead and tail, dt 0.02 s",
        "noise_sigma": {k: float(v) for k, v in vars(noise).items()},
        "scenarios": {
            sc.label: run_scenario(sc, runs, seed, noise, duration_s)
            for sc in scenarios(amplitude_deg)
        },
    }


SITL_CONFIGS = (
    Config("SITL, default options", IdentifyOptions()),
    Config("SITL, sensor-noise covariance", IdentifyOptions(covariance="sensor")),
)


def run_sitl(runs: int, seed: int, turbulence_w20_m_s: float) -> dict[str, Any]:
    """Noisy SITL maneuvers (open loop, 1 deg multisine) against the SITL's truth oracle."""
    from sitl_bridge.config import SimConfig
    from sitl_bridge.sim import Simulation, fly_maneuver
    from sitl_bridge.truth import truth

    spec = ExcitationSpec("multisine", float(np.deg2rad(1.0)), 10.0, 0.1, 2.0)
    cfg = SimConfig(turbulence_w20_m_s=turbulence_w20_m_s)
    records = [fly_maneuver(Simulation(cfg, seed=seed + i), spec) for i in range(runs)]
    configs: dict[str, Any] = {}
    for config in SITL_CONFIGS:
        oracle = truth(0.0, 0.0, config=cfg, excitation=spec, options=config.options)
        true = np.concatenate([oracle.theta, [oracle.tau_s], oracle.metrics])
        one_run = partial(_one_run, options=config.options)
        configs[config.label] = _block(estimate_each(records, one_run), true)
    return {
        "alpha_rms_deg": float(np.rad2deg(np.std(records[0].alpha_rad))),
        "gains": [0.0, 0.0],
        "turbulence_w20_m_s": turbulence_w20_m_s,
        "configs": configs,
    }


def _table(report: dict[str, Any]) -> str:
    lines = [
        f"{report['runs']} runs per configuration, seed {report['seed']}, noise "
        f"x{report['noise_scale']}, excitation {report['duration_s']} s",
    ]
    for sc_label, sc in report["scenarios"].items():
        lines.append(f"\n=== {sc_label}: alpha rms {sc['alpha_rms_deg']:.2f} deg ===")
        for label, block in sc["configs"].items():
            lines.append(f"\n{label} (failures: {block['failures']})")
            lines.append(
                f"{'param':>10} {'truth':>10} {'rel bias':>9} {'bias/sd':>8} "
                f"{'se/sd':>6} {'cover':>6}"
            )
            for name, row in block["parameters"].items():
                lines.append(
                    f"{name:>10} {row['truth']:>10.4g} {row['rel_bias']:>9.4f} "
                    f"{row['bias_over_sd']:>8.2f} {row['se_over_sd']:>6.2f} "
                    f"{row['coverage_2se']:>6.3f}"
                )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=300)
    parser.add_argument("--seed", type=int, default=12345)
    parser.add_argument("--noise", type=float, default=1.0, help="scale of the sensor noise")
    parser.add_argument("--duration", type=float, default=10.0, help="excitation length [s]")
    parser.add_argument("--amplitude", type=float, default=2.0, help="stick peak [deg]")
    parser.add_argument("--no-sitl", action="store_true", help="skip the SITL scenarios")
    args = parser.parse_args(argv)
    report = run(args.runs, args.seed, args.noise, args.duration, args.amplitude)
    if not args.no_sitl:
        for w20 in (0.0, 2.0):
            label = f"SITL open loop vs truth oracle, turbulence W20 = {w20} m/s"
            report["scenarios"][label] = run_sitl(args.runs, args.seed, w20)
    print(json.dumps(report))
    print(_table(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
