"""Fast subset of bench/invariance.py: one gain point (the paper scenario's final gains), two
maneuver variants: the 10-s multisine at 0.1° (linear range) and at the scenario's 1°."""

from __future__ import annotations

import math

import pytest

from bench.invariance import GAIN_POINTS, QUICK, measure, run, table


@pytest.fixture(scope="module")
def rows() -> list[dict[str, object]]:
    return [measure(GAIN_POINTS["paper"], v, 0.0499) for v in QUICK]


def test_both_methods_report_beside_the_truth(rows: list[dict[str, object]]) -> None:
    for row in rows:
        for key in ("fr_zeta", "fr_omega_n", "ee_zeta", "ee_omega_n", "truth_zeta", "fr_cost"):
            assert math.isfinite(float(row[key])), (row["variant"], key)  # type: ignore[arg-type]
        assert 0.0 < float(row["fr_tau_s"]) < 0.3  # type: ignore[arg-type]


def _within_one_percent(row: dict[str, object]) -> bool:
    return (abs(float(row["fr_zeta_err_pct"])) < 1.0  # type: ignore[arg-type]
            and abs(float(row["fr_omega_n_err_pct"])) < 1.0)  # type: ignore[arg-type]


def test_linear_range_within_one_percent_of_the_truth(rows: list[dict[str, object]]) -> None:
    """0.1° multisine: noise-free zeta and omega_n within 1 % of the q/a_z truth."""
    assert _within_one_percent(rows[0]), rows[0]


@pytest.mark.xfail(strict=True, reason="issue #14 target not met at 1°: on one 13-s record "
                   "the SITL loop's amplitude-dependent (nonlinear) response moves the "
                   "frequency-response zeta 7 % below the linear truth at these gains, mismatch "
                   "cost 1.1 against 0.2 at 0.1° (the truth's own 10-s periodic 1° confirmation "
                   "is 2.4 % low; bench/invariance.py)")
def test_scenario_amplitude_within_one_percent_of_the_truth(
        rows: list[dict[str, object]]) -> None:
    assert _within_one_percent(rows[1]), rows[1]


def test_mismatch_cost_flags_the_nonlinear_maneuver(rows: list[dict[str, object]]) -> None:
    assert float(rows[1]["fr_cost"]) > 3.0 * float(rows[0]["fr_cost"])  # type: ignore[arg-type]


def test_table_prints_every_row() -> None:
    result = run(["open"], QUICK[:1], 0.0499, confirm=False)
    text = table(result)
    assert QUICK[0][0] in text and "truth (q/a_z match)" in text
