"""Excitation signals: peak factor, harmonics, zero ends, amplitudes, sampling, validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundtune.core.excitation import (
    SHAPE_CODES,
    ExcitationSpec,
    generate,
    relative_peak_factor,
    sample,
)
from groundtune.errors import ScenarioError

MULTISINE_CASES = [
    (10.0, 0.1, 2.0),
    (20.0, 0.1, 2.0),
    (10.0, 0.5, 1.5),
    (12.0, 0.3, 2.0),
    (10.0, 1.0, 2.0),
]


def test_shape_codes_are_the_contract() -> None:
    assert SHAPE_CODES == {"multisine": 0, "sweep": 1, "3211": 2, "doublet": 3}


@pytest.mark.parametrize(("duration", "f_min", "f_max"), MULTISINE_CASES)
def test_multisine_has_low_peak_factor_and_zero_ends(
    duration: float, f_min: float, f_max: float
) -> None:
    sig = generate(ExcitationSpec("multisine", 0.04, duration, f_min, f_max), 0.01)
    assert sig.freqs_hz.size >= 10
    assert relative_peak_factor(sig.u_rad[:-1]) <= 1.15
    assert sig.u_rad[0] == 0.0 and sig.u_rad[-1] == 0.0
    # the waveform itself crosses zero at both ends (no jump): extrapolate the neighbours
    u = sig.u_rad
    largest_step = np.max(np.abs(np.diff(u[1:-1])))
    assert abs(2.0 * u[1] - u[2]) < 0.2 * largest_step
    assert abs(2.0 * u[-2] - u[-3]) < 0.2 * largest_step
    assert np.max(np.abs(sig.u_rad)) == pytest.approx(0.04)


def test_multisine_power_is_flat_on_harmonics_of_the_duration() -> None:
    duration, dt = 10.0, 0.01
    sig = generate(ExcitationSpec("multisine", 0.05, duration, 0.1, 2.0), dt)
    spectrum = np.abs(np.fft.rfft(sig.u_rad[:-1]))  # exactly one period
    bins = np.fft.rfftfreq(sig.u_rad.size - 1, dt)
    on = np.isin(np.round(bins * duration), np.round(sig.freqs_hz * duration))
    np.testing.assert_allclose(sig.freqs_hz * duration, np.arange(1, 21))
    assert np.ptp(spectrum[on]) < 1e-6 * spectrum[on].max()
    assert spectrum[~on].max() < 1e-6 * spectrum[on].max()


@pytest.mark.parametrize("shape", ["sweep", "3211", "doublet"])
def test_other_shapes_start_and_end_at_zero_with_the_peak_amplitude(shape: str) -> None:
    sig = generate(ExcitationSpec(shape, 0.03, 8.0, 0.2, 2.0), 0.02)  # type: ignore[arg-type]
    assert sig.u_rad[0] == 0.0 and sig.u_rad[-1] == 0.0
    assert np.max(np.abs(sig.u_rad)) == pytest.approx(0.03)
    assert sig.t_s[-1] == pytest.approx(8.0)


def test_3211_pulse_widths_alternate_in_ratio_3_2_1_1() -> None:
    sig = generate(ExcitationSpec("3211", 1.0, 10.0, 0.1, 2.0), 0.001)
    signs = np.sign(sig.u_rad)
    change = np.nonzero(np.diff(signs))[0]
    runs = np.diff(change)[:4] * 0.001
    np.testing.assert_allclose(runs / runs[-1], [3.0, 2.0, 1.0, 1.0], rtol=0.01)
    assert [signs[i + 1] for i in change[:4]] == [1.0, -1.0, 1.0, -1.0]


def test_sample_interpolates_and_is_zero_outside() -> None:
    sig = generate(ExcitationSpec("doublet", 0.02, 4.0), 0.01)
    mid = 0.5 * (sig.t_s[10] + sig.t_s[11])
    assert sample(sig, mid) == pytest.approx(0.5 * (sig.u_rad[10] + sig.u_rad[11]))
    assert isinstance(sample(sig, 0.3), float)
    np.testing.assert_array_equal(sample(sig, np.array([-1.0, 100.0])), [0.0, 0.0])


def test_generation_is_deterministic() -> None:
    spec = ExcitationSpec("multisine", 0.05, 10.0, 0.1, 2.0)
    np.testing.assert_array_equal(generate(spec, 0.02).u_rad, generate(spec, 0.02).u_rad)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"shape": "square"}, "shape"),
        ({"amplitude_rad": 0.0}, "amplitude"),
        ({"duration_s": -1.0}, "duration"),
        ({"f_min_hz": 2.0, "f_max_hz": 1.0}, "band"),
    ],
)
def test_invalid_specs_are_refused(kwargs: dict[str, object], match: str) -> None:
    base: dict[str, object] = {"shape": "multisine", "amplitude_rad": 0.05, "duration_s": 10.0}
    with pytest.raises(ScenarioError, match=match):
        ExcitationSpec(**{**base, **kwargs})  # type: ignore[arg-type]


def test_band_without_harmonics_is_refused() -> None:
    with pytest.raises(ScenarioError, match="harmonic"):
        generate(ExcitationSpec("multisine", 0.05, 2.0, 0.1, 0.4), 0.01)


@given(
    shape=st.sampled_from(["sweep", "3211", "doublet"]),
    duration=st.floats(2.0, 30.0),
    amplitude=st.floats(0.001, 0.5),
)
@settings(max_examples=25)
def test_any_step_or_sweep_spec_gives_a_bounded_signal(
    shape: str, duration: float, amplitude: float
) -> None:
    sig = generate(ExcitationSpec(shape, amplitude, duration, 0.1, 2.0), 0.02)  # type: ignore[arg-type]
    assert np.max(np.abs(sig.u_rad)) == pytest.approx(amplitude)
    assert sig.u_rad[0] == 0.0 and sig.u_rad[-1] == 0.0
