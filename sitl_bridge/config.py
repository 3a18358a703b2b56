"""SimConfig: everything that sets up one SITL run (flight condition, rates, noise, FCS).

Pure data, no file I/O. All values SI and radians. The defaults are the Grauer paper's
reference case: Ultra Stick 120 at 80 ft/s (24.384 m/s), 1000 ft (304.8 m), SAS gains zero,
FCS and sensors at 50 Hz, RK4 at 400 Hz, the paper's sensor noise, no turbulence, and the two
outer loops that hold the test condition in a long flight (:mod:`sitl_bridge.fcs.outer`): an
autothrottle (always active) and a safety pilot (attitude/altitude hold through the stick,
between maneuvers only), both on.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from groundtune.errors import ScenarioError

__all__ = ["SimConfig", "SENSOR_CHANNELS", "DEFAULT_SENSOR_SIGMA", "equivalent_delay_s",
           "AUTOPILOTS"]

#: The autopilot personalities (:mod:`sitl_bridge.personalities`); "sas" is the paper's SAS.
AUTOPILOTS: tuple[str, ...] = ("sas", "arduplane", "px4")

_DEG = 0.017453292519943295
_G = 9.80665

SENSOR_CHANNELS: tuple[str, ...] = (
    "alpha_rad", "beta_rad", "p_rad_s", "q_rad_s", "r_rad_s", "ax_g", "ay_g", "az_g",
    "airspeed_m_s", "altitude_m", "roll_rad", "pitch_rad", "yaw_rad",
)

#: White-noise standard deviations at noise_scale = 1 (notes §4, "suggested"), per channel.
DEFAULT_SENSOR_SIGMA: dict[str, float] = {
    "alpha_rad": 0.15 * _DEG, "beta_rad": 0.15 * _DEG,
    "p_rad_s": 0.4 * _DEG, "q_rad_s": 0.4 * _DEG, "r_rad_s": 0.4 * _DEG,
    "ax_g": 0.02, "ay_g": 0.03, "az_g": 0.03,
    "airspeed_m_s": 0.2, "altitude_m": 1.0,
    "roll_rad": 0.2 * _DEG, "pitch_rad": 0.2 * _DEG, "yaw_rad": 0.2 * _DEG,
}

#: Stick-to-elevator equivalent delay the paper reports [s].
PAPER_EQUIVALENT_DELAY_S = 0.049


def equivalent_delay_s(actuator_tau_s: float, transport_delay_s: float,
                       fcs_rate_hz: float) -> float:
    """Low-frequency equivalent stick→elevator delay: τ_a + T_d + half an FCS sample [s]."""
    return actuator_tau_s + transport_delay_s + 0.5 / fcs_rate_hz


def _default_transport_delay() -> float:
    return PAPER_EQUIVALENT_DELAY_S - 0.020 - 0.5 / 50.0


@dataclass(frozen=True)
class SimConfig:
    """One SITL run's set-up.

    Attributes
    ----------
    airspeed_m_s, altitude_m : trim true airspeed [m/s] and altitude [m] (ISA).
    fcs_rate_hz : SAS sample rate [Hz]; the command is held between samples (ZOH).
    sensor_rate_hz : sensor sample rate [Hz].
    integration_rate_hz : RK4 rate [Hz] (≥ 200).
    noise_scale : multiplies every σ of :data:`DEFAULT_SENSOR_SIGMA` (0 = noise free).
    turbulence_w20_m_s : Dryden W20 wind speed [m/s]; 0 = no turbulence.
    k_alpha : SAS α gain [rad/rad]; k_q : SAS pitch-rate gain [rad/(rad/s)] = [s].
    actuator_tau_s : elevator first-order lag [s].
    transport_delay_s : elevator transport delay [s]; the default makes the equivalent delay
        τ_a + T_d + 1/(2 f_fcs) = 0.049 s at 50 Hz.
    elevator_limit_rad, elevator_rate_limit_rad_s : ±25°, 150°/s.
    sensor_biases : ((channel, bias), ...) added to the named channels (SI units).
    prop_advance_ratio : J at which the power-dependent tables are read (0.7 = power-off
        reference, the tables' zero increment).
    autothrottle : PI airspeed hold on the throttle (see :mod:`sitl_bridge.fcs.outer`); off:
        the throttle stays at trim.
    autothrottle_kp [throttle/(m/s)], autothrottle_ki [throttle/(m/s·s)] : its gains;
        throttle_lag_s : ESC/motor first-order lag [s]; autothrottle_energy_weight : weight of
        the altitude error, as (g/V) Δh, in its speed error (0 = pure airspeed hold, 1 = total
        energy). Pure airspeed hold makes the airplane sink during large maneuvers (their
        rectified pitching moment lowers the mean α; holding V then costs lift): 0.3 by default.
    safety_pilot : the between-maneuver attitude/altitude/speed hold through the stick; off:
        the stick is only the held value plus the excitation.
    safety_pilot_k_theta [rad stick/rad pitch], safety_pilot_k_h [rad pitch/m],
        safety_pilot_k_v [rad stick/(m/s)] : its gains; safety_pilot_lag_s : its stick lag [s];
        safety_pilot_release_s : how long after an excitation ends (or the manual stick last
        changed) it stays frozen [s] (≥ the recorded tail of a maneuver);
        safety_pilot_fade_s : while frozen its stick fades to zero with this time constant [s]
        (0 = hold the last value; a held correction stays in for 12 s and destabilizes the
        loop, measured).
    autopilot : the pitch loop and MAVLink dialect: "sas" (the paper's SAS, k_alpha/k_q),
        "arduplane" (ArduPlane-style FBWA/ACRO/MANUAL) or "px4" (PX4-style STABILIZED/MANUAL);
        see :mod:`sitl_bridge.personalities`.
    autopilot_mode : the starting flight mode ("" = the personality's default: FBWA, STABILIZED).
    autopilot_params : ((name, value), ...) replacing the personality's parameter defaults.
    stop_on_departure : stop with :class:`sitl_bridge.sim.VehicleDeparted` when the airframe
        leaves its flight envelope (air from behind, |α| > 90°; airspeed below 0.2 x trim;
        non-finite state); off: fly on with the tables read at their edge (only for tests that
        drive the airframe to extremes on purpose; a tumble then ends in overflow and NaN).
    """

    airspeed_m_s: float = 24.384
    altitude_m: float = 304.8
    fcs_rate_hz: float = 50.0
    sensor_rate_hz: float = 50.0
    integration_rate_hz: float = 400.0
    noise_scale: float = 1.0
    turbulence_w20_m_s: float = 0.0
    k_alpha: float = 0.0
    k_q: float = 0.0
    actuator_tau_s: float = 0.020
    transport_delay_s: float = field(default_factory=_default_transport_delay)
    elevator_limit_rad: float = 25.0 * _DEG
    elevator_rate_limit_rad_s: float = 150.0 * _DEG
    sensor_biases: tuple[tuple[str, float], ...] = ()
    prop_advance_ratio: float = 0.7
    autothrottle: bool = True
    autothrottle_kp: float = 0.05
    autothrottle_ki: float = 0.01
    throttle_lag_s: float = 0.15
    autothrottle_energy_weight: float = 0.3
    safety_pilot: bool = True
    safety_pilot_k_theta: float = 0.07
    safety_pilot_k_h: float = 0.004
    safety_pilot_lag_s: float = 0.3
    safety_pilot_release_s: float = 2.0
    safety_pilot_k_v: float = 0.01
    safety_pilot_fade_s: float = 1.0
    stop_on_departure: bool = True
    autopilot: str = "sas"
    autopilot_mode: str = ""
    autopilot_params: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        positive = ("airspeed_m_s", "fcs_rate_hz", "sensor_rate_hz", "integration_rate_hz",
                    "actuator_tau_s", "elevator_limit_rad", "elevator_rate_limit_rad_s")
        for name in positive:
            value = getattr(self, name)
            if not value > 0.0:
                raise ScenarioError(f"SimConfig.{name} must be positive, got {value!r}")
        if self.integration_rate_hz < 200.0:
            raise ScenarioError(
                "SimConfig.integration_rate_hz must be >= 200 Hz, "
                f"got {self.integration_rate_hz!r}")
        for name in ("noise_scale", "turbulence_w20_m_s", "transport_delay_s", "autothrottle_kp",
                     "autothrottle_ki", "throttle_lag_s", "safety_pilot_k_theta",
                     "safety_pilot_k_h", "safety_pilot_lag_s", "safety_pilot_release_s",
                     "autothrottle_energy_weight", "safety_pilot_k_v", "safety_pilot_fade_s"):
            if getattr(self, name) < 0.0:
                raise ScenarioError(f"SimConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if self.autopilot not in AUTOPILOTS:
            raise ScenarioError(f"SimConfig.autopilot {self.autopilot!r} unknown; valid: "
                                + ", ".join(AUTOPILOTS))
        if self.autopilot == "sas" and (self.autopilot_params or self.autopilot_mode):
            raise ScenarioError("SimConfig.autopilot_params/autopilot_mode need autopilot "
                                "'arduplane' or 'px4' (the SAS takes k_alpha, k_q)")
        for channel, _ in self.sensor_biases:
            if channel not in SENSOR_CHANNELS:
                raise ScenarioError(f"unknown sensor bias channel {channel!r}; valid: "
                                 + ", ".join(SENSOR_CHANNELS))

    @property
    def equivalent_delay_s(self) -> float:
        """τ_a + T_d + half an FCS sample [s] (≈ 0.049 s by default)."""
        return equivalent_delay_s(self.actuator_tau_s, self.transport_delay_s, self.fcs_rate_hz)
