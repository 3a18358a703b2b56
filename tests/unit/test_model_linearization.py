"""Numerical linearization agrees with the nonlinear model; calibration and modes."""

from __future__ import annotations

import numpy as np
import pytest

from sitl_bridge.model.linearization import airframe_modes, linearize
from sitl_bridge.sim import default_plant, default_trim


@pytest.fixture(scope="module")
def model():  # type: ignore[no-untyped-def]
    return linearize(default_plant(), default_trim(24.384, 304.8))


def test_linearization_predicts_nonlinear_increments(model) -> None:  # type: ignore[no-untyped-def]
    plant, trim = default_plant(), default_trim(24.384, 304.8)
    f0 = np.array(plant.derivatives(trim.state, trim.inputs))
    rng = np.random.default_rng(3)
    # The tables are even and piecewise linear in beta (a kink at beta = 0), so symmetric and
    # antisymmetric perturbations are checked apart: each on the rows it drives linearly.
    lon_x = np.array([0.05, 0, 0.05, 0, 0.005, 0, 0, 0.002, 0, 1, 0, 1])
    lat_x = np.array([0, 0.05, 0, 0.005, 0, 0.005, 0.002, 0, 0.002, 0, 1, 0])
    rows = {"lon": [0, 2, 4, 7, 9, 11], "lat": [1, 3, 5, 6, 8]}
    for kind, sx, su in (("lon", lon_x, [0.002, 0, 0, 0.01]), ("lat", lat_x, [0, 0.002, 0.002, 0])):
        for _ in range(4):
            dx = rng.standard_normal(12) * sx
            du = rng.standard_normal(4) * np.array(su)
            actual = np.array(plant.derivatives(list(np.array(trim.state) + dx),
                                                list(np.array(trim.inputs) + du))) - f0
            predicted = model.a @ dx + model.b @ du
            r = rows[kind]
            err = np.abs(predicted[r] - actual[r])
            assert err.max() < 0.02 * np.abs(actual[r]).max(), (kind, predicted[r], actual[r])


def test_open_loop_short_period_calibration(model) -> None:  # type: ignore[no-untyped-def]
    sp = airframe_modes(model).short_period
    assert sp.zeta == pytest.approx(0.80, abs=0.01)
    assert sp.omega_n == pytest.approx(7.30, abs=0.05)


def test_other_modes_match_notes(model) -> None:  # type: ignore[no-untyped-def]
    m = airframe_modes(model)
    assert m.phugoid.omega_n == pytest.approx(0.345, rel=0.05)  # notes §5.2 after option A
    assert m.phugoid.zeta == pytest.approx(0.17, abs=0.02)
    assert m.dutch_roll.omega_n == pytest.approx(4.09, rel=0.05)  # notes §5.3
    assert m.dutch_roll.zeta == pytest.approx(0.285, abs=0.03)
    assert m.roll.time_constant_s == pytest.approx(0.107, rel=0.1)
    assert m.spiral.time_constant_s > 0.0  # stable


def test_longitudinal_lateral_decoupled(model) -> None:  # type: ignore[no-untyped-def]
    names = model.state_names
    lon = [names.index(s) for s in ("u", "w", "q", "theta")]
    lat = [names.index(s) for s in ("v", "p", "r", "phi")]
    assert np.abs(model.a[np.ix_(lon, lat)]).max() < 1e-6
    assert np.abs(model.a[np.ix_(lat, lon)]).max() < 1e-6
