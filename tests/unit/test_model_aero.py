"""Aerodynamic tables: the fine grids reproduce the source tables; mirroring; stall."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sitl_bridge.aero_data import load_tables
from sitl_bridge.model.aerodynamics import AeroCalibration, AeroModel

DEG = math.pi / 180.0
NO_CAL = AeroCalibration(0.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def tables() -> dict[str, np.ndarray]:
    return load_tables()


@pytest.fixture(scope="module")
def raw(tables: dict[str, np.ndarray]) -> AeroModel:
    return AeroModel(tables, NO_CAL, 0.7)


def test_native_alpha_is_table_alpha_minus_two(tables: dict[str, np.ndarray]) -> None:
    assert tables["C6_bas__alpha"][:3].tolist() == [-5.0, 0.0, 5.0]
    assert np.allclose(tables["C6_bas__alpha"], tables["dC3_p__alpha"])


def test_notes_values_at_native_alpha(raw: AeroModel) -> None:
    # notes §2.2, beta = 0: CL 0.1064 / 0.4930, CD 0.0370, Cm -0.0322 at alpha 0 / 5 deg
    cd, _, cl, _, cm, _ = raw.coefficients(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert (cd, cl, cm) == pytest.approx((0.0370, 0.1064, -0.0322), abs=6e-5)
    cl5 = raw.coefficients(5 * DEG, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[2]
    assert cl5 == pytest.approx(0.4930, abs=6e-5)


@given(st.floats(-5.0, 40.0), st.floats(-30.0, 30.0))
def test_fine_grid_equals_bilinear_source(alpha_deg: float, beta_deg: float) -> None:
    t = load_tables()
    model = AeroModel(t, NO_CAL, 0.7)
    got = model.coefficients(alpha_deg * DEG, beta_deg * DEG, 0, 0, 0, 0, 0, 0)
    a, b = t["C6_bas__alpha"], t["C6_bas__beta"]
    data = t["C6_bas__data"]
    ia = min(int(np.searchsorted(a, alpha_deg, side="right")) - 1, a.size - 2)
    ib = min(int(np.searchsorted(b, beta_deg, side="right")) - 1, b.size - 2)
    ta = (alpha_deg - a[ia]) / (a[ia + 1] - a[ia])
    tb = (beta_deg - b[ib]) / (b[ib + 1] - b[ib])
    want = ((1 - ta) * (1 - tb) * data[ia, ib] + (1 - ta) * tb * data[ia, ib + 1]
            + ta * (1 - tb) * data[ia + 1, ib] + ta * tb * data[ia + 1, ib + 1])
    assert np.allclose(got, want, atol=1e-9)


def test_elevator_increment_matches_source(raw: AeroModel, tables: dict[str, np.ndarray]) -> None:
    base = raw.coefficients(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    up = raw.coefficients(0.0, 0.0, 0.0, 0.0, 0.0, -10 * DEG, 0.0, 0.0)
    d = tables["dC3_ele__data"][1, 0, 2]  # native alpha 0, de -10, J 0.7: [CD, CL, Cm]
    assert (up[0] - base[0], up[2] - base[2], up[4] - base[4]) == pytest.approx(tuple(d),
                                                                               abs=1e-9)
    assert up[4] > base[4]  # TE up -> nose up (Cm_de < 0)


@given(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0), st.floats(0.1, 20.0))
def test_controls_and_rates_are_mirrored(alpha_deg: float, beta_deg: float, d_deg: float) -> None:
    m = AeroModel(load_tables(), NO_CAL, 0.7)
    a, b, d = alpha_deg * DEG, beta_deg * DEG, d_deg * DEG
    ref = m.coefficients(a, b, 0, 0, 0, 0, 0, 0)
    ref_m = m.coefficients(a, -b, 0, 0, 0, 0, 0, 0)
    pos = m.coefficients(a, b, 0, 0, 0, 0, d, d)
    neg = m.coefficients(a, -b, 0, 0, 0, 0, -d, -d)
    for k in (1, 3, 5):  # lateral increments are odd in (beta, deflection)
        assert pos[k] - ref[k] == pytest.approx(-(neg[k] - ref_m[k]), abs=1e-12)
    rate = d_deg / 200.0
    rp = m.coefficients(a, 0, rate, 0, rate, 0, 0, 0)
    rn = m.coefficients(a, 0, -rate, 0, -rate, 0, 0, 0)
    base = m.coefficients(a, 0, 0, 0, 0, 0, 0, 0)
    for k in (1, 3, 5):
        assert rp[k] - base[k] == pytest.approx(-(rn[k] - base[k]), abs=1e-12)


def test_roll_damping_sign_and_size(raw: AeroModel) -> None:
    # notes §2.3: Clp = -0.392 at alpha 2.33 deg from the first nonzero p-hat breakpoint
    c = raw.coefficients(2.33 * DEG, 0, 0.021, 0, 0, 0, 0, 0)[3]
    assert c / 0.021 == pytest.approx(-0.39, abs=0.02)


def test_stall_at_table_alpha(raw: AeroModel, tables: dict[str, np.ndarray]) -> None:
    alphas = np.linspace(-5.0, 40.0, 1801)
    cl = [raw.coefficients(a * DEG, 0, 0, 0, 0, 0, 0, 0)[2] for a in alphas]
    source = tables["C6_bas__data"][:, 6, 2]
    i_src = int(np.argmax(np.diff(source) < 0))  # first breakpoint after which CL drops
    i_model = int(np.argmax(np.diff(cl) < 0))
    assert alphas[i_model] == pytest.approx(tables["C6_bas__alpha"][i_src], abs=0.03)
    assert cl[i_model] == pytest.approx(source[i_src], abs=1e-9)
    assert tables["C6_bas__alpha"][i_src] == pytest.approx(12.5)  # notes: CLmax 1.007 at 12.5
    cm = [raw.coefficients(a * DEG, 0, 0, 0, 0, 0, 0, 0)[4] for a in (12.5, 13.5)]
    assert cm[1] - cm[0] < -0.08  # the nose-down pitch break


def test_calibration_terms() -> None:
    cal = AeroCalibration(0.25, 0.04, -4.83)
    m0 = AeroModel(load_tables(), NO_CAL, 0.7)
    m1 = AeroModel(load_tables(), cal, 0.7)
    a = 0.1
    args = (a, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0)
    d = m1.coefficients(*args)[4] - m0.coefficients(*args)[4]
    assert d == pytest.approx(0.25 * (a - 0.04) - 4.83 * 0.01, abs=1e-12)


@pytest.mark.parametrize("alpha, beta", [(math.nan, 0.0), (0.05, math.nan), (math.inf, 0.0)])
def test_non_finite_air_data_is_a_clear_error(alpha: float, beta: float) -> None:
    # was: int(nan) deep in the α index ("cannot convert float NaN to integer")
    with pytest.raises(ValueError, match="finite alpha and beta"):
        AeroModel(load_tables()).coefficients(alpha, beta, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_alpha_beyond_tables_reads_the_edge() -> None:
    model = AeroModel(load_tables())
    edge = model.coefficients(math.radians(40.0), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    far = model.coefficients(math.radians(80.0), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    # CL and CD equal at the clamp (Cm differs only by the linear calibration term in α)
    assert far[0] == pytest.approx(edge[0]) and far[2] == pytest.approx(edge[2])
    assert all(math.isfinite(c) for c in far)


def test_pitch_stiffness_continues_below_the_tables() -> None:
    # the source tables start at α = -5°; held constant below, only the calibration's
    # destabilizing ΔCmα (+0.25/rad) remained and every gust past -5° tumbled the airframe
    model = AeroModel(load_tables())

    def c(alpha_deg: float) -> tuple[float, ...]:
        return model.coefficients(alpha_deg * DEG, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    slope_in = (c(0.0)[4] - c(-5.0)[4]) / (5.0 * DEG)  # first table cell, calibrated
    assert slope_in < 0.0
    for lo, hi in ((-10.0, -5.0), (-15.0, -10.0)):
        assert (c(hi)[4] - c(lo)[4]) / (5.0 * DEG) == pytest.approx(slope_in, rel=1e-6)
        assert c(hi)[2] > c(lo)[2] + 0.2  # the lift curve goes on too
    assert c(-40.0) == pytest.approx(c(-15.0))  # beyond the extension: the edge, calibration too
