"""The evaluation harness agrees with itself: a variant reaches the session and the truth alike,
target gains are the variant's, and gain names come from the scenario (real oracle, no mocks)."""

from __future__ import annotations

import pytest

from groundtune.errors import ScenarioError
from groundtune.evaluation.sim_setup import named_gains, sim_gains
from groundtune.evaluation.targets import target_gains, truth_at
from groundtune.evaluation.variants import Variant, variant
from groundtune.session.scenario import builtin_scenario

GAINS = (-0.157, 0.068)


@pytest.fixture(scope="module")
def scenario():  # type: ignore[no-untyped-def]
    return builtin_scenario("paper_baseline")


def test_a_driver_level_identify_override_reaches_the_truth(scenario) -> None:  # type: ignore[no-untyped-def]
    """The truth is estimator-free (issue 14): of the identification settings it takes only the
    band, so a band override reaches it and an estimator-only override (the α equation) does
    not move it; the session's identifier sees both."""
    base, dot = Variant(scenario), variant(scenario, "identify.alpha_equation=alpha_dot")
    assert dot.identify_options(None).alpha_equation == "alpha_dot"
    assert dot.identify_options(0.05).tau_s == 0.05  # the held delay still passes through
    narrow = Variant(scenario, "band", {"band_hz": (0.3, 1.5)})
    assert narrow.identify_options(None).band_hz == (0.3, 1.5)
    m_base, m_dot = truth_at(base, GAINS, None)[0], truth_at(dot, GAINS, None)[0]
    m_narrow = truth_at(narrow, GAINS, None)[0]
    assert m_dot == m_base  # an estimator setting is not the airplane's
    assert abs(m_narrow[0] / m_base[0] - 1.0) > 1e-3  # the band is the truth's own setting


def test_an_identification_key_override_is_written_into_the_scenario(scenario) -> None:  # type: ignore[no-untyped-def]
    v = variant(scenario, "identify.df_hz=0.05")
    assert v.scenario.identification["df_hz"] == 0.05 and v.identify_overrides == {}
    assert v.identify_options(None).df_hz == 0.05  # the session's identifier sees it ...
    # ... and the estimator-free truth does not depend on the identifier's grid
    assert truth_at(v, GAINS, None)[0] == truth_at(Variant(scenario), GAINS, None)[0]


def test_the_target_cache_key_includes_strategy_stop_and_overrides(scenario) -> None:  # type: ignore[no-untyped-def]
    specs = ("paper", "strategy.hold_tau=false", "statistical",
             "identify.alpha_equation=alpha_dot")
    keys = {variant(scenario, s).key for s in specs}
    assert len(keys) == 4


@pytest.mark.slow
def test_target_gains_are_the_variants(scenario) -> None:  # type: ignore[no-untyped-def]
    """Target gains are computed per variant; the estimator-free truth gives the same target
    gains whether or not the strategy holds the delay (an estimator setting), and each meets
    the targets on the truth."""
    held, free = Variant(scenario), variant(scenario, "strategy.hold_tau=false")
    k_held, k_free = target_gains(held), target_gains(free)
    assert k_held and k_free and k_held == pytest.approx(k_free, rel=1e-6)
    for setup, k in ((held, k_held), (free, k_free)):
        from groundtune.evaluation.targets import truth_hold

        metrics = truth_at(setup, k, truth_hold(setup))[0]
        assert metrics == pytest.approx((0.7, 5.0), rel=0.002)


def test_gain_names_are_mapped_by_name_never_silently_zero() -> None:
    assert sim_gains(("SAS_KQ", "SAS_KALPHA"), (0.07, -0.1)) == (-0.1, 0.07)
    assert named_gains(("SAS_KQ", "SAS_KALPHA"), -0.1, 0.07) == (0.07, -0.1)
    assert sim_gains(("SAS_KQ",), (0.07,), {"k_alpha": -0.2}) == (-0.2, 0.07)
    with pytest.raises(ScenarioError, match="'SAS_KTHETA' is not a SAS parameter of the SITL"):
        sim_gains(("SAS_KALPHA", "SAS_KTHETA"), (0.0, 0.1))
