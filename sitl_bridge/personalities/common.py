"""What every autopilot personality shares: the description record, the surrogate's linkage
and stick scale, equivalent airspeed, and the base of the in-simulation pitch autopilots.

The surrogate's stick η [rad, positive push] is an elevator-command angle whose full
deflection is :data:`STICK_FULL_RAD` (25°, the ``range_deg`` of the ground station's profiles);
a personality reads it as its own normalised stick. The surrogate's elevator linkage is
physical: 1500 µs is zero deflection and a servo offset of ``LINKAGE_US`` gives the full
25° throw (trailing edge up above 1500), whatever the autopilot's SERVO/PWM calibration says.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from groundtune.errors import ScenarioError
from sitl_bridge.model.atmosphere import isa_density
from sitl_bridge.params import ParamSpec

__all__ = ["Personality", "PitchAutopilot", "STICK_FULL_RAD", "LINKAGE_NEUTRAL_US",
           "equivalent_airspeed", "delta_of_pwm", "pwm_of_delta"]

STICK_FULL_RAD = math.radians(25.0)
LINKAGE_NEUTRAL_US = 1500.0
_RHO0 = 1.225


@dataclass(frozen=True)
class Personality:
    """One autopilot dialect of the surrogate.

    Attributes
    ----------
    name : the scenario's name for it ("sas", "arduplane", "px4").
    table : its parameter table (name, type, default, min, max, unit, description).
    policy : the :class:`sitl_bridge.params.ParamServer` protocol policy.
    modes : every custom mode it reports, by name (HEARTBEAT custom_mode numbering).
    flown_modes : the modes the surrogate actually flies (others are refused).
    default_mode : the mode at start.
    """

    name: str
    table: tuple[ParamSpec, ...]
    policy: str
    modes: Mapping[str, int]
    flown_modes: tuple[str, ...]
    default_mode: str

    def defaults(self) -> dict[str, float]:
        """Every parameter's default."""
        return {s.name: s.default for s in self.table}


def equivalent_airspeed(tas_m_s: float, altitude_m: float) -> tuple[float, float]:
    """(EAS [m/s], EAS2TAS) of a true airspeed at an ISA altitude."""
    ratio = math.sqrt(_RHO0 / isa_density(altitude_m))
    return tas_m_s / ratio, ratio


def delta_of_pwm(pwm_us: float, linkage_us: float) -> float:
    """Elevator deflection [rad] of a servo pulse through the surrogate's linkage."""
    return -(pwm_us - LINKAGE_NEUTRAL_US) / linkage_us * STICK_FULL_RAD


def pwm_of_delta(delta_rad: float, linkage_us: float) -> float:
    """Servo pulse [µs] that gives the deflection ``delta_rad`` (inverse of delta_of_pwm)."""
    return LINKAGE_NEUTRAL_US - delta_rad / STICK_FULL_RAD * linkage_us


class PitchAutopilot:
    """Base of the in-simulation pitch autopilots: parameter values, mode, arming.

    Subclasses implement :meth:`command` (one FCS update → elevator command [rad]),
    :meth:`elevator_pwm` and :meth:`linear_model`.

    Parameters
    ----------
    personality : the dialect (its table gives the parameter names and defaults).
    delta_trim_rad : the trim elevator the simulation starts at (the loop's memory is set to
        hold it, as after a while of trimmed flight).
    dt_s : the FCS period [s].
    values : parameter values replacing the defaults.
    mode : the starting mode (None: the personality's default).
    """

    def __init__(self, personality: Personality, delta_trim_rad: float, dt_s: float,
                 values: Mapping[str, float] | None = None, mode: str | None = None) -> None:
        self.personality = personality
        self.values = personality.defaults()
        self.dt_s = dt_s
        self.delta_trim_rad = delta_trim_rad
        self.armed = True
        self.mode = personality.default_mode
        self.last_elevator = 0.0
        self.pitch_command_rad = math.nan
        if values:
            self.set_params(values)
        if mode:
            self.set_mode(mode)
        self._retrim()

    @property
    def name(self) -> str:
        """The personality's name."""
        return self.personality.name

    @property
    def mode_number(self) -> int:
        """HEARTBEAT custom_mode of the current mode."""
        return int(self.personality.modes[self.mode])

    def set_params(self, values: Mapping[str, float]) -> None:
        """Set parameter values (names of this personality's table; unknown names refused)."""
        unknown = [n for n in values if n not in self.values]
        if unknown:
            raise ScenarioError(f"{self.name}: unknown parameter(s) {', '.join(unknown)}; "
                                f"valid: {', '.join(self.values)}")
        for name, value in values.items():
            if not math.isfinite(float(value)):
                raise ScenarioError(f"{self.name}: {name} = {value!r} is not finite")
            self.values[name] = float(value)
        self._on_params()

    def set_mode(self, name: str) -> None:
        """Fly ``name`` from the next update (only :attr:`Personality.flown_modes`)."""
        if name not in self.personality.flown_modes:
            raise ScenarioError(f"{self.name}: mode {name!r} not flown by the surrogate; "
                                f"valid: {', '.join(self.personality.flown_modes)}")
        self.mode = name

    def _on_params(self) -> None:
        """Hook: parameter values changed."""

    def _retrim(self) -> None:
        """Hook: set the loop memory so that the output holds the trim elevator."""

    def command(self, sample: Any, eta_rad: float) -> float:
        """One FCS update from a sensor sample and the stick [rad]; the elevator command [rad]."""
        raise NotImplementedError

    def elevator_pwm(self) -> int:
        """The elevator servo pulse [µs] of the last output (what SERVO_OUTPUT_RAW reports)."""
        raise NotImplementedError

    def linear_model(self, airspeed_m_s: float, altitude_m: float) -> Any:
        """The loop's discrete linear model (sitl_bridge.fcs.controller_lti)."""
        raise NotImplementedError
