"""The link-budget planner: sizes from pymavlink, needed signals kept, budget never exceeded."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundtune.core.record import SIGNAL_FIELDS
from groundtune.errors import LinkBudgetError
from groundtune.link.link_budget import (
    band_rate_hz,
    format_plan,
    message_bytes,
    minimum_budget_bps,
    plan_link,
)
from groundtune.link.profiles import available_profiles, load_profile

SITL = load_profile("sitl")


def test_message_bytes_mavlink2_header_payload_crc_and_signature():
    assert message_bytes("ATTITUDE") == 10 + 28 + 2
    assert message_bytes("HEARTBEAT", signed=True) == 10 + 9 + 2 + 13


def test_band_rate_serves_oversampling_and_gap_limit():
    assert band_rate_hz(2.0) == 10.0  # 5 x 2 Hz; gap 0.1 s <= 0.4 / 2 Hz
    assert band_rate_hz(2.0, max_gap_periods=0.05) == 50.0  # gap 0.025 s: 40 Hz, up the ladder
    assert band_rate_hz(3.0) == 20.0  # 15 Hz rounded up the ladder


def test_sitl_plan_turns_unused_off_and_fits_a_57600_radio():
    plan = plan_link(SITL, (0.1, 2.0), 40_000)
    rates = plan.rates_hz()
    assert rates["HIGHRES_IMU"] == 0.0
    assert rates["ATTITUDE"] == 10.0 and rates["VFR_HUD"] == 2.0
    assert plan.bytes_per_s <= 5000 * 0.9
    assert "of the budget" in format_plan(plan) and "ATTITUDE" in format_plan(plan)


def test_refusal_names_the_budget_that_would_carry_it():
    plan = plan_link(SITL, (0.1, 2.0), 40_000)
    need = minimum_budget_bps(plan)
    with pytest.raises(LinkBudgetError, match=f"--link-budget {need} would"):
        plan_link(SITL, (0.1, 2.0), need - 1)
    assert plan_link(SITL, (0.1, 2.0), need).bytes_per_s <= need / 8 * 0.9 + 1e-9


def test_speedup_multiplies_the_wall_bandwidth():
    one = plan_link(SITL, (0.1, 2.0), 1_000_000)
    fast = plan_link(SITL, (0.1, 2.0), 1_000_000, speedup=20.0)
    assert fast.bytes_per_s == pytest.approx(20 * one.bytes_per_s)


LIVE = [p for p in available_profiles()  # MAVLink profiles (not the flight-log ones)
        if load_profile(p).streams_hz and set(SIGNAL_FIELDS) <= set(load_profile(p).sources)]


@settings(max_examples=60, deadline=None)
@given(profile=st.sampled_from(LIVE),
       f_max=st.floats(0.2, 8.0), budget=st.floats(1_000, 500_000),
       signed=st.booleans(), speedup=st.sampled_from([1.0, 2.0, 20.0]))
def test_plan_within_budget_keeps_every_signal_or_refuses(profile, f_max, budget, signed,
                                                         speedup):
    prof = load_profile(profile)
    try:
        plan = plan_link(prof, (0.1, f_max), budget, signed=signed, speedup=speedup)
    except LinkBudgetError as err:
        assert "would" in str(err)
        return
    assert plan.bytes_per_s <= plan.budget_bytes_s * (1 - plan.reserve) + 1e-9
    carried = {sig for s in plan.streams for sig in s.signals}
    assert set(SIGNAL_FIELDS) <= carried
    rates = {s.message: s.rate_hz for s in plan.streams}
    for name in SIGNAL_FIELDS:
        r = rates[prof.sources[name].message]
        assert r >= 5 * f_max - 1e-9 and 1 / r <= 0.4 / f_max + 1e-9
    assert not set(plan.off) & set(rates)


def test_profile_default_budget_key_is_read_and_checked():
    import tomllib
    from importlib import resources

    from groundtune.errors import ScenarioError
    from groundtune.link.signal_map import profile_from_dict

    data = tomllib.loads((resources.files("groundtune") / "profiles" / "sitl.toml").read_text())
    assert profile_from_dict(data).link_budget_bps is None
    assert profile_from_dict({**data, "link_budget_bps": 40000}).link_budget_bps == 40000.0
    with pytest.raises(ScenarioError, match="link_budget_bps"):
        profile_from_dict({**data, "link_budget_bps": -5})
