"""Simulation: the airframe, SAS, actuator, sensors, turbulence and scripted pilot in vehicle time.

Time advances in integer ticks of three clocks: the integration grid (RK4, default 400 Hz), the
FCS (default 50 Hz) and the sensors (default 50 Hz). RK4 steps are split at every event (FCS
sample, sensor sample, delayed command reaching the actuator), so the actuator, integrated with
the airframe, sees its exact piecewise-constant input and the airframe a continuous deflection.
All randomness comes from ``numpy.random.SeedSequence(seed)``: one child stream for sensor noise,
one for turbulence; each excitation (:meth:`Simulation.start_excitation`) restarts both streams
from ``SeedSequence([seed, n])`` (n = 1, 2, ... the excitation's number), so a maneuver's noise
from its start on is the same whatever the timing of the commands that led to it (in process or
over MAVLink). Two outer loops hold the test condition over a long flight
(:mod:`sitl_bridge.fcs.outer`, both on by default, run at the FCS rate from the latest sensor
sample): an autothrottle (PI airspeed hold with an energy term, always active) and a safety pilot
(slow attitude/altitude/speed hold that adds to the stick between maneuvers; while an excitation
plays and for ``safety_pilot_release_s`` after it, its stick stops following the sensors and fades
to zero). The model holds only inside its flight envelope: when the air-relative state leaves it
(see :class:`VehicleDeparted`) :meth:`Simulation.advance` stops with that error instead of
integrating a tumbling airframe on clamped tables into overflow. With numba installed the
default airframe runs on a compiled path (:mod:`sitl_bridge.model._jit`, same equations and
step boundaries); otherwise pure Python.

The envelope and its error are :mod:`sitl_bridge.envelope`, the parts a Simulation is built from
(the cached default airframe and trim, outer loops, turbulence) :mod:`sitl_bridge.sim_build`;
their public names are importable from here too.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from sitl_bridge.config import DEFAULT_SENSOR_SIGMA, SimConfig
from sitl_bridge.envelope import (
    ALPHA_ENVELOPE_RAD,
    MIN_AIRSPEED_FRACTION,
    VehicleDeparted,
    departure_reason,
)
from sitl_bridge.fcs.actuator import ActuatorSpec, TransportDelay, actuator_rate
from sitl_bridge.fcs.pilot import ScriptedPilot
from sitl_bridge.fcs.sas import SasGains, sas_command
from sitl_bridge.fcs.sensors import SensorModel, SensorSample
from sitl_bridge.model._jit import FastPlant, make_fast_plant
from sitl_bridge.model.integration import rk4_step
from sitl_bridge.model.plant import NO_GUST, Plant, TrimResult
from sitl_bridge.personalities import PitchAutopilot, make_autopilot
from sitl_bridge.sim_build import default_plant, default_trim, make_outer_loops, make_turbulence

if TYPE_CHECKING:
    from groundtune.core.excitation import ExcitationSpec
    from groundtune.core.record import ShortPeriodRecord

__all__ = ["Simulation", "SensorSample", "VehicleDeparted", "fly_maneuver", "default_plant",
           "default_trim", "ALPHA_ENVELOPE_RAD", "MIN_AIRSPEED_FRACTION", "departure_reason"]

_TOL_S = 1e-9


class Simulation:
    """The SITL vehicle, trimmed straight and level at start.

    Parameters
    ----------
    config : the run's set-up.
    seed : seeds every noise source (sensor noise and turbulence).
    plant : another airframe implementing :class:`sitl_bridge.model.plant.Plant`
        (default: the calibrated Ultra Stick 120).
    fast : use the compiled path (None: whenever numba is available for this plant).
    autopilot_params : parameter values of the selected autopilot personality
        (``config.autopilot``), over ``config.autopilot_params``; for "sas" the names are
        SAS_KALPHA and SAS_KQ.
    """

    def __init__(self, config: SimConfig | None = None, *, seed: int = 0,
                 plant: Plant | None = None, fast: bool | None = None,
                 autopilot_params: Mapping[str, float] | None = None) -> None:
        config = SimConfig() if config is None else config
        self.config = config
        self.seed = seed
        if plant is None:
            self.plant: Plant = default_plant(config.prop_advance_ratio)
            self._trim = default_trim(config.airspeed_m_s, config.altitude_m,
                                      config.prop_advance_ratio)
        else:
            self.plant = plant
            self._trim = plant.trim(config.airspeed_m_s, config.altitude_m)
        sens_ss, turb_ss = np.random.SeedSequence(seed).spawn(2)
        sigma = {k: v * config.noise_scale for k, v in DEFAULT_SENSOR_SIGMA.items()}
        self._sensor_model = SensorModel(sigma, dict(config.sensor_biases),
                                         np.random.default_rng(sens_ss))
        self._turbulence = make_turbulence(config, self.plant, np.random.default_rng(turb_ss))
        self._excitations = 0
        self._gust = NO_GUST
        self._act = ActuatorSpec(config.actuator_tau_s, config.transport_delay_s,
                                 config.elevator_limit_rad, config.elevator_rate_limit_rad_s)
        self._x = [*self._trim.state, self._trim.delta_trim_rad]
        self._u_fixed = (self._trim.inputs[1], self._trim.inputs[2], self._trim.inputs[3])
        self._fast: FastPlant | None = (make_fast_plant(self.plant, self._act)
                                        if fast is None or fast else None)
        if fast and self._fast is None:
            raise ValueError("fast=True needs numba and the default UltraStick120 plant")
        self._u3 = np.array(self._u_fixed, dtype=np.float64)
        self._delay = TransportDelay(config.transport_delay_s, self._trim.delta_trim_rad)
        self._cmd = self._trim.delta_trim_rad
        self._gains = SasGains(config.k_alpha, config.k_q)
        self.autopilot: PitchAutopilot | None = None
        """The personality's pitch loop (None: the paper's SAS, flown by the simulation)."""
        if config.autopilot != "sas":
            self.autopilot = make_autopilot(config.autopilot, self._trim.delta_trim_rad,
                                            1.0 / config.fcs_rate_hz,
                                            dict(config.autopilot_params),
                                            config.autopilot_mode or None)
        if autopilot_params:
            self.set_autopilot_params(autopilot_params)
        self.pilot = ScriptedPilot()
        self._autothrottle, self._hold = make_outer_loops(config, self._trim)
        self._t = 0.0
        self._n_grid = self._n_fcs = self._n_sens = 0
        self._recording: list[SensorSample] | None = None
        self._departed: VehicleDeparted | None = None
        self._sample = self._measure(0.0)
        self._process_events(0.0)

    # ------------------------------------------------------------------ public API
    @property
    def time_s(self) -> float:
        """Vehicle time since boot [s]."""
        return self._t

    @property
    def trim(self) -> TrimResult:
        """The trim the simulation started from."""
        return self._trim

    @property
    def gains(self) -> tuple[float, float]:
        """Current SAS gains (k_alpha [rad/rad], k_q [s])."""
        return self._gains.k_alpha, self._gains.k_q

    def set_gains(self, k_alpha: float, k_q: float) -> None:
        """Set the SAS gains; used from the next FCS sample on."""
        if not (math.isfinite(k_alpha) and math.isfinite(k_q)):
            raise ValueError(f"SAS gains must be finite, got k_alpha={k_alpha!r}, k_q={k_q!r}")
        self._gains = SasGains(float(k_alpha), float(k_q))

    def set_autopilot_params(self, values: Mapping[str, float]) -> None:
        """Set parameters of the selected personality by name (from the next FCS update).

        Raises
        ------
        ScenarioError
            For a name the personality does not have (the message lists the valid ones).
        """
        if self.autopilot is not None:
            self.autopilot.set_params(values)
            return
        from groundtune.errors import ScenarioError

        unknown = set(values) - {"SAS_KALPHA", "SAS_KQ"}
        if unknown:
            raise ScenarioError(f"sas: unknown parameter(s) {', '.join(sorted(unknown))}; "
                                "valid: SAS_KALPHA, SAS_KQ")
        k_alpha, k_q = self.gains
        self.set_gains(values.get("SAS_KALPHA", k_alpha), values.get("SAS_KQ", k_q))

    def set_parameter(self, name: str, value: float) -> None:
        """Set one parameter of the selected personality (the truth's named-gain hook)."""
        self.set_autopilot_params({name: value})

    @property
    def autopilot_values(self) -> dict[str, float]:
        """Current parameter values of the selected personality (SAS: its two gains)."""
        if self.autopilot is not None:
            return dict(self.autopilot.values)
        return {"SAS_KALPHA": self._gains.k_alpha, "SAS_KQ": self._gains.k_q}

    def set_pilot_stick(self, eta_rad: float) -> None:
        """Hold the stick at ``eta_rad`` (as elevator command, positive = push).

        A change of the held value freezes the safety pilot for ``safety_pilot_release_s``
        (someone else is flying); the same value again does not.
        """
        if float(eta_rad) != self.pilot.held_rad and self._hold is not None:
            self._hold.freeze_until(self._t + self.config.safety_pilot_release_s)
        self.pilot.held_rad = float(eta_rad)

    def start_excitation(self, spec: ExcitationSpec) -> None:
        """Let the scripted pilot play ``spec`` (added to the held stick) from now."""
        from groundtune.core.excitation import generate

        signal = generate(spec, 1.0 / self.config.integration_rate_hz)
        self._excitations += 1
        self._reseed(self._excitations)
        self.start_input(np.asarray(signal.t_s), np.asarray(signal.u_rad))

    def _reseed(self, n: int) -> None:
        sens_ss, turb_ss = np.random.SeedSequence([self.seed, n]).spawn(2)
        self._sensor_model.reseed(np.random.default_rng(sens_ss))
        if self._turbulence is not None:
            self._turbulence.reseed(np.random.default_rng(turb_ss))

    def start_input(self, t_s: np.ndarray, u_rad: np.ndarray) -> None:
        """Play an arbitrary uniformly sampled stick signal ``u_rad(t_s)`` from now.

        The safety pilot stops following the sensors from now until ``safety_pilot_release_s``
        after the end (its stick fades to zero meanwhile).
        """
        self.pilot.start(self._t, t_s.tolist(), u_rad.tolist())
        if self._hold is not None:
            span = float(t_s[-1] - t_s[0])
            self._hold.freeze_until(self._t + span + self.config.safety_pilot_release_s)

    @property
    def excitation_active(self) -> bool:
        """True while the scripted pilot is playing an excitation."""
        return self.pilot.active(self._t)

    @property
    def throttle(self) -> float:
        """Throttle applied now [0–1] (the trim value without the autothrottle)."""
        return self._u_fixed[2]

    @property
    def safety_pilot_stick_rad(self) -> float:
        """The safety pilot's current contribution to the stick [rad] (0 when it is off)."""
        return 0.0 if self._hold is None else self._hold.stick_rad

    @property
    def safety_pilot_frozen(self) -> bool:
        """True while the safety pilot holds its stick (a maneuver, its tail, manual input)."""
        return self._hold is not None and self._hold.frozen(self._t)

    def stick(self, t_s: float | None = None) -> float:
        """Total stick [rad]: held + excitation + safety pilot (what the sensors record as η)."""
        t = self._t if t_s is None else t_s
        return self.pilot.stick(t) + self.safety_pilot_stick_rad

    def sensors(self) -> SensorSample:
        """The latest (noisy) sensor sample."""
        return self._sample

    @property
    def state(self) -> tuple[float, ...]:
        """True plant state followed by the elevator deflection [rad]."""
        return tuple(self._x)

    def start_recording(self) -> None:
        """Collect every sensor sample from now on (the latest one included)."""
        self._recording = [self._sample]

    def stop_recording(self) -> list[SensorSample]:
        """Stop collecting and return the samples collected."""
        out, self._recording = self._recording or [], None
        return out

    def advance(self, dt_s: float) -> None:
        """Integrate ``dt_s`` [s] of vehicle time, running FCS and sensors at their rates.

        Raises
        ------
        VehicleDeparted
            When the airframe leaves the flight envelope (checked after every integration
            step, before any sensor sample of the departed state); again on every later call.
            Not with ``config.stop_on_departure`` off (tests that fly through the envelope).
        """
        if not dt_s >= 0.0:
            raise ValueError(f"advance needs dt_s >= 0, got {dt_s!r}")
        if self._departed is not None:
            raise self._departed
        t_end = self._t + dt_s
        cfg = self.config
        fast = self._fast
        gusty = self._turbulence is not None
        while self._t < t_end - _TOL_S:
            t_event = min(self._n_fcs / cfg.fcs_rate_hz, self._n_sens / cfg.sensor_rate_hz,
                          self._delay.next_change_s, t_end)
            if gusty:  # the gust changes at every grid tick
                t_event = min(t_event, (self._n_grid + 1) / cfg.integration_rate_hz)
            n_grid = self._n_grid
            if fast is not None:  # compiled: through the grid ticks up to the next event
                xa = np.array(self._x, dtype=np.float64)
                _, self._n_grid = fast.integrate(
                    xa, self._t, t_event, self._n_grid, cfg.integration_rate_hz, self._cmd,
                    self._u3, np.asarray(self._gust, dtype=np.float64), _TOL_S)
                self._x = xa.tolist()
                self._t = t_event
            else:
                t_next = min((self._n_grid + 1) / cfg.integration_rate_hz, t_event)
                self._x = self._rk4(self._x, t_next - self._t)
                self._t = t_next
                if (self._n_grid + 1) / cfg.integration_rate_hz <= t_next + _TOL_S:
                    self._n_grid += 1
            if cfg.stop_on_departure:
                self._check_envelope()
            if gusty and self._n_grid != n_grid:
                assert self._turbulence is not None
                self._gust = self._turbulence.step()
            self._process_events(self._t)

    @property
    def departed(self) -> VehicleDeparted | None:
        """The departure that stopped the simulation, or None while it flies."""
        return self._departed

    # ------------------------------------------------------------------ internals
    def _check_envelope(self) -> None:
        reason = departure_reason(self._x, self._gust, self._trim.airspeed_m_s)
        if reason is not None:
            if self.autopilot is not None:
                reason += f" [{self.autopilot.name} {self.autopilot.mode}]"
            self._departed = VehicleDeparted(self._t, tuple(self._x), self.gains, reason)
            raise self._departed

    def _outer_tick(self, t: float) -> None:
        """Autothrottle and safety pilot from the latest sensor sample (one sample old)."""
        s = self._sample
        if self._autothrottle is not None:
            thr = self._autothrottle.update(s.airspeed_m_s, s.altitude_m)
            self._u_fixed = (self._u_fixed[0], self._u_fixed[1], thr)
            self._u3[2] = thr
        if self._hold is not None:
            self._hold.update(t, s.pitch_rad, s.altitude_m, s.airspeed_m_s)

    def _rk4(self, x: list[float], h: float) -> list[float]:
        return rk4_step(self._deriv, self._t, x, h)

    def _deriv(self, t: float, x: Sequence[float]) -> list[float]:
        """Airframe + actuator derivative (the delayed command is constant within a step)."""
        da, dr, thr = self._u_fixed
        d = self.plant.derivatives(x, (x[12], da, dr, thr), self._gust)
        d.append(actuator_rate(x[12], self._cmd, self._act))
        return d

    def _measure(self, t: float) -> SensorSample:
        u = (self._x[12], *self._u_fixed)
        y = self.plant.outputs(self._x, u, self._gust)
        return self._sensor_model.measure(t, y, self.stick(t), self._x[12], u[3])

    def _process_events(self, t: float) -> None:
        cfg = self.config
        self._cmd = self._delay.update(t)
        fcs_due = self._n_fcs / cfg.fcs_rate_hz <= t + _TOL_S
        if fcs_due:
            self._outer_tick(t)
        if self._n_sens / cfg.sensor_rate_hz <= t + _TOL_S:
            self._sample = self._measure(t) if t > 0.0 else self._sample
            self._n_sens += 1
            if self._recording is not None and t > 0.0:
                self._recording.append(self._sample)
        if fcs_due:
            self._fcs_tick(t)
            self._n_fcs += 1
            self._cmd = self._delay.update(t)

    def _fcs_tick(self, t: float) -> None:
        s = self._sample if abs(self._sample.t_s - t) <= _TOL_S else self._measure(t)
        if self.autopilot is not None:
            self._delay.push(t, self.autopilot.command(s, self.stick(t)))
            return
        cmd = sas_command(self.stick(t), s.alpha_rad, s.q_rad_s, self._gains,
                          self._trim.alpha_rad, self._trim.delta_trim_rad)
        self._delay.push(t, cmd)


def fly_maneuver(sim: Simulation, spec: ExcitationSpec, *, lead_s: float = 1.0,
                 tail_s: float = 1.0) -> ShortPeriodRecord:
    """Fly one excitation in-process and return the (noisy) sensor record.

    The record spans ``lead_s`` before the excitation, its duration (both halves and the gap of a
    sign pair: ``spec.played_s``) and ``tail_s`` after, on the sensor grid; signals are absolute
    (α, δ include trim, a_z ≈ −1 g).
    """
    from groundtune.core.record import ShortPeriodRecord

    sim.start_recording()
    sim.advance(lead_s)
    sim.start_excitation(spec)
    sim.advance(spec.played_s + tail_s)
    samples = sim.stop_recording()
    return ShortPeriodRecord(
        t_s=np.array([s.t_s for s in samples]),
        alpha_rad=np.array([s.alpha_rad for s in samples]),
        q_rad_s=np.array([s.q_rad_s for s in samples]),
        az_g=np.array([s.az_g for s in samples]),
        eta_rad=np.array([s.eta_rad for s in samples]),
        delta_rad=np.array([s.delta_rad for s in samples]),
        v0_m_s=sim.trim.airspeed_m_s,
    )
