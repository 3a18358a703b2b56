"""Frequency responses measured on the noise-free nonlinear closed loop (any loop, any gains).

A periodic multisine (harmonics k/T of one period T across the band, extended by one harmonic
beyond each edge so that the band is covered, low peak factor; played several periods in a
row) drives the stick of a noise-free, turbulence-free, bias-free simulation with the given named
gains set. The first period(s) are discarded so that the transient is gone; the frequency
response at each excited harmonic is the ratio of the DFTs of output and input over the whole
number of periods kept (a least-squares linear trend removed from each signal first, so that a
slow drift does not leak into the band). Deterministic: the same arguments give the same numbers.

The loop is any simulation that offers the few methods of :class:`MeasurableLoop` (the
surrogate's :class:`sitl_bridge.sim.Simulation` does), with gains set by a ``gain_setter``
(default: :func:`set_named_gains`); any recorded signal can be the input or an output (e.g. the
pitch attitude θ of a pitch-attitude loop against its command), so other control loops can be
measured and matched the same way (:func:`match_measured` in :mod:`sitl_bridge.truth.oracle`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from groundtune.core.excitation import ExcitationSpec, generate
from groundtune.errors import ScenarioError
from sitl_bridge.config import SimConfig
from sitl_bridge.sim import Simulation

__all__ = ["MeasurableLoop", "MeasuredResponse", "PeriodicExcitation", "SIGNAL_FIELDS",
           "SAS_GAIN_NAMES", "measure_frequency_response", "set_named_gains", "quiet_config",
           "default_simulation"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

SIGNAL_FIELDS: dict[str, str] = {"eta": "eta_rad", "alpha": "alpha_rad", "q": "q_rad_s",
                                 "az": "az_g", "theta": "pitch_rad", "delta": "delta_rad"}
"""Short names of recorded signals (any other attribute name of a sample is accepted too)."""
SAS_GAIN_NAMES: tuple[str, ...] = ("SAS_KALPHA", "SAS_KQ")
_SETTLE_S = 0.5


class MeasurableLoop(Protocol):
    """What the measurement needs from a simulated closed loop."""

    def advance(self, dt_s: float) -> None:
        """Integrate ``dt_s`` of vehicle time."""
        ...

    def start_input(self, t_s: np.ndarray, u_rad: np.ndarray) -> None:
        """Play a uniformly sampled stick signal from now."""
        ...

    def start_recording(self) -> None:
        """Collect every sensor sample from now on."""
        ...

    def stop_recording(self) -> Sequence[Any]:
        """The samples (objects with ``t_s`` and the signal attributes)."""
        ...


@dataclass(frozen=True)
class PeriodicExcitation:
    """The periodic multisine: one period ``period_s`` [s] played ``periods`` times, the first
    ``discard`` dropped; ``amplitude_rad`` is the peak stick [rad].

    The defaults (20 s x 7, 3 dropped) leave a period-to-period spread of ~0.1 % at the paper's
    final gains (1 dropped of 4: 4 %, the phugoid and the autothrottle still settling).
    """

    amplitude_rad: float
    period_s: float = 20.0
    periods: int = 7
    discard: int = 3

    def __post_init__(self) -> None:
        if not (self.amplitude_rad > 0.0 and math.isfinite(self.amplitude_rad)):
            raise ScenarioError(f"amplitude_rad must be positive, got {self.amplitude_rad!r}")
        if not self.period_s > 0.0:
            raise ScenarioError(f"period_s must be positive, got {self.period_s!r}")
        if not 0 <= self.discard < self.periods:
            raise ScenarioError(f"need 0 <= discard < periods, got discard={self.discard!r}, "
                                f"periods={self.periods!r}")


@dataclass(frozen=True)
class MeasuredResponse:
    """Frequency responses of the nonlinear loop at the excited harmonics.

    Attributes
    ----------
    freqs_hz : (M,) excited harmonics [Hz].
    input : the input signal's name; outputs : the outputs' names.
    values : per output, (M,) complex response (output units per input unit).
    period_spread : per output, max over harmonics of |G_last − G_first| / |G| between the
        first and the last period kept (0 for a steady, periodic, noise-free response).
    gains : the named gains set; excitation : the periodic multisine.
    """

    freqs_hz: tuple[float, ...]
    input: str
    outputs: tuple[str, ...]
    values: tuple[tuple[complex, ...], ...]
    period_spread: tuple[float, ...]
    gains: tuple[tuple[str, float], ...]
    excitation: PeriodicExcitation

    def response(self, name: str) -> ComplexArray:
        """One output's response as an array."""
        if name not in self.outputs:
            raise KeyError(f"no response {name!r}; measured: {', '.join(self.outputs)}")
        return np.array(self.values[self.outputs.index(name)], dtype=np.complex128)


def quiet_config(config: SimConfig) -> SimConfig:
    """``config`` without sensor noise, biases or turbulence."""
    return replace(config, noise_scale=0.0, turbulence_w20_m_s=0.0, sensor_biases=())


def default_simulation(config: SimConfig) -> Simulation:
    """The surrogate's simulation (seed 0: nothing random is left in a quiet config)."""
    return Simulation(config, seed=0)


def set_named_gains(sim: Any, gains: Mapping[str, float]) -> None:
    """Set named vehicle parameters on ``sim``.

    ``SAS_KALPHA`` and ``SAS_KQ`` go to ``sim.set_gains`` (unnamed ones keep their value); any
    other name needs ``sim.set_parameter(name, value)`` (loops that offer it).
    """
    sas = {k: float(v) for k, v in gains.items() if k in SAS_GAIN_NAMES}
    other = {k: float(v) for k, v in gains.items() if k not in SAS_GAIN_NAMES}
    if sas:
        ka, kq = sim.gains
        sim.set_gains(sas.get("SAS_KALPHA", ka), sas.get("SAS_KQ", kq))
    if not other:
        return
    setter: Callable[[str, float], None] | None = getattr(sim, "set_parameter", None)
    if setter is None:
        raise ScenarioError(f"the simulation has no parameter(s) {sorted(other)}; valid: "
                            f"{', '.join(SAS_GAIN_NAMES)} (or a loop with set_parameter)")
    for name, value in other.items():
        setter(name, value)


def _harmonics(band_hz: tuple[float, float], period_s: float) -> tuple[float, float]:
    k_lo = max(1, math.floor(band_hz[0] * period_s + 1e-9))
    k_hi = math.ceil(band_hz[1] * period_s - 1e-9)
    return k_lo / period_s, k_hi / period_s


def periodic_input(exc: PeriodicExcitation, band_hz: tuple[float, float], dt_s: float
                   ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(t [s], u [rad], excited harmonics [Hz]) of ``exc.periods`` periods on the step ``dt_s``."""
    f_lo, f_hi = _harmonics(band_hz, exc.period_s)
    one = generate(ExcitationSpec("multisine", exc.amplitude_rad, exc.period_s, f_lo, f_hi), dt_s)
    period = np.asarray(one.u_rad[:-1], dtype=np.float64)
    u = np.concatenate([np.tile(period, exc.periods), [0.0]])
    t = np.arange(u.size, dtype=np.float64) * (exc.period_s / period.size)
    return t, u, np.asarray(one.freqs_hz, dtype=np.float64)


def _signal(samples: Sequence[Any], name: str) -> FloatArray:
    field = SIGNAL_FIELDS.get(name, name)
    try:
        return np.array([getattr(s, field) for s in samples], dtype=np.float64)
    except AttributeError as err:
        raise ScenarioError(f"the recorded samples have no signal {name!r}; valid: "
                            + ", ".join(SIGNAL_FIELDS)) from err


def _dft(x: FloatArray, t: FloatArray, freqs_hz: FloatArray) -> ComplexArray:
    basis = np.column_stack([np.ones_like(t), t - t.mean()])
    x = x - basis @ np.linalg.lstsq(basis, x, rcond=None)[0]
    return np.asarray(np.exp(-2j * np.pi * np.outer(freqs_hz, t)) @ x, dtype=np.complex128)


def measure_frequency_response(config: SimConfig, gains: Mapping[str, float],
                               band_hz: tuple[float, float], excitation: PeriodicExcitation, *,
                               outputs: Sequence[str] = ("q", "az"), input_signal: str = "eta",
                               simulation: Callable[[SimConfig], MeasurableLoop] | None = None,
                               gain_setter: Callable[[Any, Mapping[str, float]], None]
                               | None = None) -> MeasuredResponse:
    """Measure output/input frequency responses of the noise-free nonlinear loop.

    Parameters
    ----------
    config : flight condition and FCS (made quiet: no noise, biases or turbulence).
    gains : named vehicle parameters set before the excitation (e.g. ``{"SAS_KALPHA": -0.16,
        "SAS_KQ": 0.068}``).
    band_hz : the band [Hz]; harmonics one beyond each edge are excited as well.
    excitation : amplitude, period and number of periods.
    outputs, input_signal : signal names (:data:`SIGNAL_FIELDS` or sample attributes).
    simulation : builds the loop from the quiet config (default :func:`default_simulation`).
    gain_setter : sets the gains on it (default :func:`set_named_gains`).
    """
    cfg = quiet_config(config)
    sim = (simulation or default_simulation)(cfg)
    (gain_setter or set_named_gains)(sim, gains)
    dt_s = 1.0 / cfg.integration_rate_hz
    t_in, u_in, freqs = periodic_input(excitation, band_hz, dt_s)
    sim.advance(_SETTLE_S)
    sim.start_recording()
    sim.start_input(t_in, u_in)
    t0 = _SETTLE_S
    sim.advance(float(t_in[-1]))
    samples = list(sim.stop_recording())
    t = np.array([s.t_s for s in samples], dtype=np.float64) - t0
    per = excitation.period_s
    keep = (t >= excitation.discard * per - 1e-9) & (t < excitation.periods * per - 1e-9)
    kept = [s for s, k in zip(samples, keep, strict=True) if k]
    tk = t[keep]
    u = _dft(_signal(kept, input_signal), tk, freqs)
    values, spreads = [], []
    first = tk < (excitation.discard + 1) * per - 1e-9
    last = tk >= (excitation.periods - 1) * per - 1e-9
    for name in outputs:
        y = _signal(kept, name)
        g = _dft(y, tk, freqs) / u
        values.append(tuple(complex(v) for v in g))
        g1 = _dft(y[first], tk[first], freqs) / _dft(_signal(kept, input_signal)[first],
                                                     tk[first], freqs)
        g2 = _dft(y[last], tk[last], freqs) / _dft(_signal(kept, input_signal)[last],
                                                   tk[last], freqs)
        spreads.append(float(np.max(np.abs(g2 - g1) / np.abs(g))))
    return MeasuredResponse(tuple(float(f) for f in freqs), input_signal, tuple(outputs),
                            tuple(values), tuple(spreads),
                            tuple((k, float(v)) for k, v in sorted(gains.items())), excitation)
