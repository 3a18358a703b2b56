"""Fast subset of bench/invariance.py: one gain point (the paper scenario's final gains), three
maneuver variants: the 10-s multisine at 0.1° (linear range), at the scenario's 1° and at 0.5°,
each on one record and on the sign-alternated pair (pooled); in the linear range the maneuvers
whose transient and grid the identifier got wrong (a linear sweep: the phugoid's transient
beyond the record, -2.7 %; lead/tail 0.5 s: the 11-s record's sparse harmonics at the band's
low edge, +1.2 %); and the 2° row, where the identifier's and the truth's mismatch costs must
both flag the nonlinear airframe."""

from __future__ import annotations

import math

import pytest

from bench.invariance import GAIN_POINTS, QUICK, TRANSIENT_AWARE, VARIANTS, measure, run, table


@pytest.fixture(scope="module")
def rows() -> list[dict[str, object]]:
    return [measure(GAIN_POINTS["paper"], v, 0.0499) for v in QUICK]


def test_both_methods_report_beside_the_truth(rows: list[dict[str, object]]) -> None:
    for row in rows:
        for key in ("fr_zeta", "fr_omega_n", "ee_zeta", "ee_omega_n", "truth_zeta", "fr_cost"):
            assert math.isfinite(float(row[key])), (row["variant"], key)  # type: ignore[arg-type]
        assert 0.0 < float(row["fr_tau_s"]) < 0.3  # type: ignore[arg-type]


def _within_one_percent(row: dict[str, object], key: str = "fr") -> bool:
    return (abs(float(row[f"{key}_zeta_err_pct"])) < 1.0  # type: ignore[arg-type]
            and abs(float(row[f"{key}_omega_n_err_pct"])) < 1.0)  # type: ignore[arg-type]


def test_linear_range_within_one_percent_of_the_truth(rows: list[dict[str, object]]) -> None:
    """0.1° multisine: noise-free zeta and omega_n within 1 % of the q/a_z truth."""
    assert _within_one_percent(rows[0]), rows[0]


@pytest.mark.xfail(strict=True, reason="issue #14: on one record the SITL airframe's even-order "
                   "(quadratic) response at 1° moves the frequency-response zeta 7 % below the "
                   "linear truth at these gains (+8 % with the stick sign flipped); the "
                   "sign-alternated pair below removes it")
def test_scenario_amplitude_single_record_within_one_percent(
        rows: list[dict[str, object]]) -> None:
    assert _within_one_percent(rows[1]), rows[1]


@pytest.mark.parametrize("index", [1, 2], ids=["1deg", "0.5deg"])
def test_sign_alternated_pair_within_one_percent_of_the_truth(
        rows: list[dict[str, object]], index: int) -> None:
    """1° and 0.5° multisine flown +u and -u, pooled: zeta, omega_n within 1 % of the truth."""
    assert _within_one_percent(rows[index], "pair"), rows[index]


def test_single_record_error_flips_with_the_stick_sign() -> None:
    """The 1° single-record bias is even-order: the -u record errs the other way."""
    from dataclasses import replace

    from bench.invariance import BAND, fly
    from groundtune.core.excitation import ExcitationSpec
    from groundtune.core.identify import IdentifyOptions, identify
    from sitl_bridge.config import SimConfig
    from sitl_bridge.truth import truth

    gains = GAIN_POINTS["paper"]
    cfg = replace(SimConfig(), noise_scale=0.0, k_alpha=gains[0], k_q=gains[1])
    spec = ExcitationSpec("multisine", math.radians(1.0), 10.0, *BAND)
    ref = truth(gains[0], gains[1], band_hz=BAND)
    errors = [float(identify(fly(cfg, spec, 1.5, sign), IdentifyOptions(
        band_hz=BAND, method="frequency_response")).metrics.values[0]) / ref.zeta - 1.0
        for sign in (1.0, -1.0)]
    assert errors[0] < -0.02 and errors[1] > 0.02, errors


def test_mismatch_cost_flags_the_nonlinear_maneuver(rows: list[dict[str, object]]) -> None:
    assert float(rows[1]["fr_cost"]) > 3.0 * float(rows[0]["fr_cost"])  # type: ignore[arg-type]


def test_table_prints_every_row() -> None:
    result = run(["open"], QUICK[:1], 0.0499, confirm=False)
    text = table(result)
    assert QUICK[0][0] in text and "truth (q/a_z match)" in text


def test_pair_in_one_maneuver_within_one_percent_of_the_truth() -> None:
    """+u, 3 s, -u flown as one maneuver, cut into two windows and pooled (paper gains, 1°)."""
    from bench.invariance import one_maneuver_pair

    row = one_maneuver_pair(GAIN_POINTS["paper"])
    assert _within_one_percent(row, "pair"), row


@pytest.mark.parametrize("variant", [v for v in VARIANTS if v[0] in (
    "0.1°: sweep 10 s", "0.1°: lead/tail 0.5", "0.1°: multisine 12 s")], ids=lambda v: v[0])
def test_linear_range_maneuvers_within_one_percent(
        variant: tuple[str, str, float, float, float]) -> None:
    """The airframe is linear at 0.1°: whatever the maneuver, the pair within 1 % with the
    spline quadrature and the phugoid's end transient (the single record carries the trim's
    drift, which the pair cancels)."""
    row = measure(GAIN_POINTS["paper"], variant, 0.0499, TRANSIENT_AWARE)
    assert _within_one_percent(row, "pair"), row


def test_two_degrees_is_flagged_by_the_identifier_and_the_truth() -> None:
    """At 2° (paper gains) the pair's mismatch cost and the truth's match of the nonlinear loop
    both exceed the session's warning limit; at 1° neither does."""
    from dataclasses import replace

    from bench.invariance import BAND
    from groundtune.core.excitation import ExcitationSpec
    from groundtune.core.mismatch import MISMATCH_WARN_COST
    from sitl_bridge.truth import truth

    gains = GAIN_POINTS["paper"]
    at_2 = next(v for v in VARIANTS if v[0].startswith("amplitude 2°"))
    row = measure(gains, at_2, 0.0499)
    assert float(row["pair_cost"]) > MISMATCH_WARN_COST, row  # type: ignore[arg-type]
    spec = ExcitationSpec("multisine", math.radians(1.0), 10.0, *BAND)
    costs = [truth(*gains, band_hz=BAND, confirm=True, excitation=replace(
        spec, amplitude_rad=math.radians(a))).confirmation.cost  # type: ignore[union-attr]
        for a in (1.0, 2.0)]
    assert costs[0] < MISMATCH_WARN_COST < costs[1], costs
