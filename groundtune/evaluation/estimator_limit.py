"""The estimator limit: groundtune's identifier applied to a noise-free maneuver (a diagnostic).

This is **not** the truth. It is the noise-free, turbulence-free, bias-free limit of
:func:`groundtune.core.identify.identify` for one maneuver of the scenario (its excitation, lead
and tail, band and options) flown on the nonlinear SITL at the given gains: the value the
identifier converges to as noise vanishes. Compared with the truth (the estimator-free
equivalent-system match, :func:`sitl_bridge.truth.truth`) it measures the identifier's bias,
which moves with the maneuver (length, amplitude, shape, band) and with how the delay is
handled. Deterministic; cached (same arguments → the same object).

``python -m groundtune.evaluation.estimator_limit --gains KA KQ [--band F0 F1] [--tau S]``
prints it beside the truth.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass, replace
from functools import lru_cache

from groundtune.core.excitation import ExcitationSpec
from groundtune.core.identify import IdentifyOptions, identify
from groundtune.errors import GroundtuneError
from sitl_bridge.config import SimConfig
from sitl_bridge.sim import Simulation, fly_maneuver

__all__ = ["EstimatorLimit", "estimator_limit", "main"]


@dataclass(frozen=True)
class EstimatorLimit:
    """The identifier's noise-free limit at one set of SAS gains.

    Attributes
    ----------
    k_alpha, k_q : the gains [rad/rad], [s].
    metrics, metric_names : the identifier's metrics (NaN if it failed).
    theta, theta_names : its LOES parameters; tau_s : its delay [s] (held or estimated).
    poles : its closed-loop LOES poles [rad/s].
    error : the identifier's error message if it failed, else None.
    """

    k_alpha: float
    k_q: float
    metrics: tuple[float, ...]
    metric_names: tuple[str, ...]
    theta: tuple[float, ...]
    theta_names: tuple[str, ...]
    tau_s: float
    poles: tuple[complex, ...]
    error: str | None = None

    @property
    def zeta(self) -> float:
        """Damping ratio of the limit."""
        return self.metrics[0]

    @property
    def omega_n(self) -> float:
        """Natural frequency of the limit [rad/s]."""
        return self.metrics[1]


def estimator_limit(k_alpha: float, k_q: float, *, config: SimConfig | None = None,
                    excitation: ExcitationSpec | None = None,
                    options: IdentifyOptions | None = None, lead_s: float = 1.0,
                    tail_s: float = 1.0) -> EstimatorLimit:
    """The identifier's noise-free limit at gains ``(k_alpha, k_q)`` for one maneuver.

    ``config`` gives the flight condition and FCS (its gains, noise and turbulence are ignored);
    ``excitation``, ``lead_s``, ``tail_s`` and ``options`` should be the scenario's (defaults: a
    10-s, 1° multisine over 0.1–2 Hz and the identifier's default options).
    """
    cfg = SimConfig() if config is None else config
    exc = ExcitationSpec("multisine", math.radians(1.0), 10.0) if excitation is None else excitation
    opts = IdentifyOptions() if options is None else options
    clean = replace(cfg, noise_scale=0.0, turbulence_w20_m_s=0.0, sensor_biases=(),
                    k_alpha=float(k_alpha), k_q=float(k_q))
    return _cached(clean, exc, opts, float(lead_s), float(tail_s))


@lru_cache(maxsize=512)
def _cached(cfg: SimConfig, exc: ExcitationSpec, opts: IdentifyOptions, lead_s: float,
            tail_s: float) -> EstimatorLimit:
    record = fly_maneuver(Simulation(cfg, seed=0), exc, lead_s=lead_s, tail_s=tail_s)
    try:
        idn = identify(record, opts)
    except (GroundtuneError, ArithmeticError, ValueError) as err:
        return EstimatorLimit(cfg.k_alpha, cfg.k_q, (math.nan, math.nan),
                              ("zeta", "omega_n_rad_s"), (), (), math.nan, (),
                              f"{type(err).__name__}: {err}")
    return EstimatorLimit(cfg.k_alpha, cfg.k_q, tuple(float(v) for v in idn.metrics.values),
                          tuple(idn.metrics.names), tuple(float(v) for v in idn.loes.theta),
                          tuple(idn.loes.names), float(idn.delay.tau_s),
                          tuple(complex(p) for p in idn.loes.poles))


def main(argv: list[str] | None = None) -> int:
    """Print the estimator limit beside the truth (JSON)."""
    from sitl_bridge.truth import truth

    p = argparse.ArgumentParser(prog="python -m groundtune.evaluation.estimator_limit",
                                description=__doc__.splitlines()[0])
    p.add_argument("--gains", type=float, nargs=2, required=True, metavar=("KA", "KQ"))
    p.add_argument("--band", type=float, nargs=2, default=(0.2, 2.0), metavar=("F0", "F1"))
    p.add_argument("--amplitude-deg", type=float, default=1.0)
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument("--lead", type=float, default=1.5)
    p.add_argument("--tail", type=float, default=1.5)
    p.add_argument("--tau", type=float, default=None, help="hold the identifier's delay [s]")
    a = p.parse_args(argv)
    band = (a.band[0], a.band[1])
    exc = ExcitationSpec("multisine", math.radians(a.amplitude_deg), a.duration, *band)
    lim = estimator_limit(*a.gains, excitation=exc, options=IdentifyOptions(band_hz=band,
                                                                            tau_s=a.tau),
                          lead_s=a.lead, tail_s=a.tail)
    tru = truth(*a.gains, band_hz=band)
    print(json.dumps({"estimator_limit": {"zeta": lim.metrics[0], "omega_n_rad_s": lim.metrics[1],
                                          "tau_s": lim.tau_s, "error": lim.error},
                      "truth": {"zeta": tru.zeta, "omega_n_rad_s": tru.omega_n,
                                "tau_s": tru.tau_s, "cost": tru.cost,
                                "method": tru.match.method}}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
