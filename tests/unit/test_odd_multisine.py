"""The odd multisine (``ExcitationSpec.harmonics = "odd"``, issue 14): only the odd harmonics
of 1/T, and the property it is for: in periodic steady state the even-order (quadratic)
response of a system falls on the unexcited even lines, so the frequency response at the
excited odd lines is that of the linear part, while with every harmonic excited it is not.

A core and benchmark option only (bench/invariance.py, bench/invariance_noise.py
``--harmonics odd``), not a scenario key: on the SITL it did not remove the single-record
bias. Flown as one burst from trim the record is no period in steady state; with the periodic
pre-roll (``--preroll``) the amplitude-dependent part goes, but the odd lines alone (0.3, 0.5,
..., 1.9 Hz for T = 10 s) are too sparse for the LOES match's quadrature: noise-free, zeta
-2.7 % at the paper gains already at 0.1 deg, where the all-harmonic period reads +0.7 %.)"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundtune.core.excitation import ExcitationSpec, generate, multisine_frequencies
from groundtune.errors import ScenarioError

BAND = (0.2, 2.0)


def _spec(harmonics: str, duration_s: float = 10.0) -> ExcitationSpec:
    return ExcitationSpec("multisine", math.radians(1.0), duration_s, *BAND,
                          harmonics=harmonics)  # type: ignore[arg-type]


@pytest.mark.parametrize("duration_s", [8.0, 10.0, 12.0])
def test_odd_spec_has_only_the_odd_harmonics(duration_s: float) -> None:
    every = multisine_frequencies(_spec("all", duration_s)) * duration_s
    odd = multisine_frequencies(_spec("odd", duration_s)) * duration_s
    np.testing.assert_allclose(odd, np.round(odd), atol=1e-9)
    assert np.all(np.round(odd) % 2 == 1)
    np.testing.assert_allclose(odd, [k for k in every if round(k) % 2 == 1])
    assert odd.size < every.size


def test_odd_waveform_is_half_period_antisymmetric_with_power_on_odd_lines_only() -> None:
    """One period of the generated odd multisine: u(t + T/2) = -u(t), and its DFT puts no
    power on an even harmonic (the all-harmonic one does)."""
    dt = 0.01
    for harmonics, odd_only in (("odd", True), ("all", False)):
        u = generate(_spec(harmonics), dt).u_rad[:-1]  # one period, u[-1] = u[0]
        spectrum = np.abs(np.fft.rfft(u)) ** 2
        even = spectrum[2:41:2].sum() / spectrum[1:41].sum()
        if odd_only:
            half = u.size // 2
            np.testing.assert_allclose(u[half:], -u[:half], atol=1e-4 * np.max(np.abs(u)))
            assert even < 1e-8, even
        else:
            assert even > 0.3, even


def test_no_odd_harmonic_in_the_band_is_refused() -> None:
    assert multisine_frequencies(ExcitationSpec("multisine", 0.01, 10.0, 0.35, 0.45)).size == 1
    with pytest.raises(ScenarioError, match="no odd harmonic"):
        multisine_frequencies(ExcitationSpec("multisine", 0.01, 10.0, 0.35, 0.45,
                                             harmonics="odd"))


def test_bad_harmonics_value_is_refused_by_the_spec() -> None:
    with pytest.raises(ScenarioError, match="harmonics"):
        ExcitationSpec("multisine", 0.01, 10.0, harmonics="even")  # type: ignore[arg-type]


def _steady_state_fr(u: np.ndarray, dt: float, lines_k: np.ndarray, pole: float,
                     c2: float) -> np.ndarray:
    """One period in steady state of y = x + c2 x^2, x = 1/(1 + s/pole) u (a periodic signal
    filtered in the frequency domain); the FR Y/U at the harmonics ``lines_k``."""
    n = u.size
    f = np.fft.rfftfreq(n, dt)
    x = np.fft.irfft(np.fft.rfft(u) / (1.0 + 2j * np.pi * f / pole), n)
    y = x + c2 * x * x
    return np.asarray(np.fft.rfft(y)[lines_k] / np.fft.rfft(u)[lines_k])


@settings(max_examples=25, deadline=None)
@given(pole=st.floats(2.0, 20.0), c2=st.floats(0.5, 3.0),
       duration_s=st.sampled_from([8.0, 10.0, 12.0]), sign=st.sampled_from([1.0, -1.0]))
def test_quadratic_system_fr_at_odd_lines_is_the_linear_part_only_with_odd(
        pole: float, c2: float, duration_s: float, sign: float) -> None:
    """Steady state: with the odd multisine the FR at its lines is the linear part's to
    machine precision; with every harmonic excited the quadratic term moves it."""
    dt = 0.02
    linear_err = {}
    for harmonics in ("odd", "all"):
        spec = _spec(harmonics, duration_s)
        u = sign * generate(spec, dt).u_rad[:-1] / math.radians(1.0)  # peak 1, one period
        k = np.round(multisine_frequencies(spec) * duration_s).astype(int)
        g = _steady_state_fr(u, dt, k, pole, c2)
        g_linear = 1.0 / (1.0 + 2j * np.pi * (k / duration_s) / pole)
        linear_err[harmonics] = float(np.max(np.abs(g / g_linear - 1.0)))
    # not 1e-15: generate() sets u[0] = 0 at its approximate zero crossing, a small even-line
    # leak (measured up to 1.1e-7 here); with every harmonic 0.8 at pole 2 rad/s, c2 1
    assert linear_err["odd"] < 1e-5, linear_err
    assert linear_err["all"] > 1e-3, linear_err
