"""The link budget follows the identification's channels: q and a_z alone need no vane stream.

The frequency-response method without an ``alpha`` channel never reads alpha, so the plan turns
AOA_SSA off (a smaller budget) and a window whose telemetry has no alpha at all still gives a
record, identified exactly as with the vane.
"""

from __future__ import annotations

import numpy as np
import pytest

from groundtune.core.maneuvers import Window
from groundtune.errors import DataError
from groundtune.link._mav import new_codec
from groundtune.link.link_budget import minimum_budget_bps, plan_link, unused_signals
from groundtune.link.profiles import load_profile
from groundtune.link.telemetry import Telemetry, extract_window
from groundtune.session.link_health import minimum_for, scenario_unused_signals
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from groundtune.testing.synth import SynthConfig, synth_flight

SITL = load_profile("sitl")
FR_PAIR = load_scenario(SCENARIO_DIR / "paper_fr_pair.toml")
EE = load_scenario(SCENARIO_DIR / "paper_baseline.toml")
NO_ALPHA = load_scenario(SCENARIO_DIR / "paper_no_alpha.toml")  # unpaired windows, q and a_z


def test_unused_signals_by_method_and_channels() -> None:
    assert unused_signals("frequency_response", ("q", "az")) == ("alpha_rad",)
    assert unused_signals("frequency_response", ("q", "az", "alpha")) == ()
    assert unused_signals("equation_error", ("q", "az")) == ()
    assert scenario_unused_signals(FR_PAIR) == ("alpha_rad",)
    assert scenario_unused_signals(EE) == ()


def test_q_az_plan_has_no_aoa_stream_and_a_smaller_budget() -> None:
    band = FR_PAIR.identify_options().band_hz
    full = plan_link(SITL, band, 40_000)
    lean = plan_link(SITL, band, 40_000, unused=("alpha_rad",))
    assert full.rates_hz()["AOA_SSA"] > 0.0
    assert lean.rates_hz()["AOA_SSA"] == 0.0  # turned off, not merely left out
    assert lean.bytes_per_s < full.bytes_per_s
    assert minimum_budget_bps(lean) < minimum_budget_bps(full)
    lean_min = minimum_for(SITL, FR_PAIR, speedup=1.0, signed=False)
    ee_min = minimum_for(SITL, EE, speedup=1.0, signed=False)
    assert lean_min is not None and ee_min is not None and lean_min < ee_min


def _telemetry_without(message: str, cfg: SynthConfig) -> Telemetry:
    codec = new_codec()
    tel = Telemetry(SITL)
    for _, frame in synth_flight(cfg).frames:
        for msg in codec.parse_buffer(frame) or []:
            if msg.get_type() != message:
                tel.feed(msg)
    return tel


def test_a_window_without_any_alpha_gives_the_record_read_with_the_vane() -> None:
    cfg = SynthConfig(noise=1.0, seed=4)
    win = Window(*cfg.maneuvers[0])
    opts = NO_ALPHA.identify_options()
    unused = scenario_unused_signals(NO_ALPHA)
    with_vane = extract_window(_telemetry_without("NONE", cfg), win, band_hz=opts.band_hz)
    no_vane = _telemetry_without("AOA_SSA", cfg)
    assert len(no_vane.series("alpha_rad")) == 0
    with pytest.raises(DataError):  # the record needs alpha unless the identification says not
        res = extract_window(no_vane, win, band_hz=opts.band_hz)
        if res.record is None:
            raise DataError("; ".join(res.reasons))
    res = extract_window(no_vane, win, band_hz=opts.band_hz, unused=unused)
    assert res.record is not None and with_vane.record is not None, res.reasons
    assert np.all(res.record.alpha_rad == 0.0)
    for name in ("t_s", "q_rad_s", "az_g", "eta_rad", "delta_rad"):  # what the method reads
        assert np.array_equal(getattr(res.record, name), getattr(with_vane.record, name)), name
    # and the method ignores alpha: tests/unit/test_identification_method.py (garbage alpha)
