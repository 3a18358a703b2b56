"""Stability augmentation: δ_c = δ_trim + η − k_α (α − α_trim) − k_q q.

Gains in radian units: ``k_alpha`` [rad/rad], ``k_q`` [rad/(rad/s)] = [s]. Deflections positive
trailing edge down; η is the stick as the elevator command it asks for. Evaluated at the FCS
rate; the command is held between samples.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SasGains", "sas_command"]


@dataclass(frozen=True)
class SasGains:
    """SAS feedback gains: ``k_alpha`` [rad/rad] and ``k_q`` [s]."""

    k_alpha: float = 0.0
    k_q: float = 0.0


def sas_command(eta_rad: float, alpha_rad: float, q_rad_s: float, gains: SasGains,
                alpha_trim_rad: float, delta_trim_rad: float) -> float:
    """Elevator command [rad] from the stick [rad] and the measured α [rad] and q [rad/s]."""
    return (delta_trim_rad + eta_rad - gains.k_alpha * (alpha_rad - alpha_trim_rad)
            - gains.k_q * q_rad_s)
