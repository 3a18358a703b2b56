"""Signal catalogue: the named signals the identifier uses, their SI units and meaning.

Which MAVLink message and field carries each signal on a given vehicle, and how it becomes SI
(scale and offset, PWM calibration), is link knowledge: :mod:`groundtune.link.signal_map`.
A :class:`SignalSeries` is one signal's samples on the vehicle's clock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["SignalInfo", "SIGNALS", "SignalSeries"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SignalInfo:
    """One named signal: SI unit and meaning."""

    name: str
    unit: str
    description: str


SIGNALS: dict[str, SignalInfo] = {
    s.name: s
    for s in (
        SignalInfo("alpha_rad", "rad", "angle of attack"),
        SignalInfo("q_rad_s", "rad/s", "body pitch rate"),
        SignalInfo("az_g", "g", "body-z specific force, down positive (about -1 g level)"),
        SignalInfo("eta_rad", "rad", "pilot stick as the elevator command it asks for (+ = push)"),
        SignalInfo("delta_rad", "rad", "elevator deflection, trailing edge down positive"),
        SignalInfo("airspeed_m_s", "m/s", "true (or indicated) airspeed"),
        SignalInfo("excitation_id", "-", "onboard excitation number while it plays, 0 idle"),
        # real autopilots (groundtune.session.autopilot_link)
        SignalInfo("theta_rad", "rad", "pitch attitude"),
        SignalInfo("roll_rad", "rad", "roll attitude"),
        SignalInfo("altitude_m", "m", "altitude"),
        SignalInfo("throttle_frac", "-", "throttle, 0-1"),
        SignalInfo("pitch_stick_us", "us", "pitch RC channel pulse as the autopilot reads it"),
        SignalInfo("pitch_stick_x", "-", "MANUAL_CONTROL.x as the autopilot reports it "
                   "(-1000..1000, + = nose down)"),
    )
}


@dataclass(frozen=True)
class SignalSeries:
    """Samples of one signal: ``t_s`` vehicle time [s] (increasing), ``values`` in SI."""

    t_s: FloatArray
    values: FloatArray

    def __len__(self) -> int:
        return int(self.t_s.size)

    def between(self, t0_s: float, t1_s: float) -> SignalSeries:
        keep = (self.t_s >= t0_s) & (self.t_s <= t1_s)
        return SignalSeries(self.t_s[keep], self.values[keep])
