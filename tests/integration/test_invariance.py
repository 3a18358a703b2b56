"""Fast subset of bench/invariance.py: one gain point (open loop), two maneuver variants."""

from __future__ import annotations

import math

import pytest

from bench.invariance import GAIN_POINTS, QUICK, measure, run, table


@pytest.fixture(scope="module")
def rows() -> list[dict[str, object]]:
    return [measure(GAIN_POINTS["open"], v, 0.0499) for v in QUICK]


def test_both_methods_report_beside_the_truth(rows: list[dict[str, object]]) -> None:
    for row in rows:
        for key in ("fr_zeta", "fr_omega_n", "ee_zeta", "ee_omega_n", "truth_zeta", "fr_cost"):
            assert math.isfinite(float(row[key])), (row["variant"], key)  # type: ignore[arg-type]
        assert 0.0 < float(row["fr_tau_s"]) < 0.3  # type: ignore[arg-type]


@pytest.mark.xfail(strict=True, reason="issue #14 target not met yet: noise-free zeta of the "
                   "frequency-response method is 1.3-2.1 % below the q/a_z truth at open loop "
                   "(bench/invariance.py)")
def test_noise_free_within_one_percent_of_the_truth(rows: list[dict[str, object]]) -> None:
    for row in rows:
        assert abs(float(row["fr_zeta_err_pct"])) < 1.0  # type: ignore[arg-type]
        assert abs(float(row["fr_omega_n_err_pct"])) < 1.0  # type: ignore[arg-type]


def test_table_prints_every_row() -> None:
    result = run(["open"], QUICK[:1], 0.0499)
    text = table(result)
    assert QUICK[0][0] in text and "truth (q/a_z match)" in text
