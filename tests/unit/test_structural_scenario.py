"""The structural mode's scenario keys (``[strategy] structural_width``,
``structural_min_support``): off by default, on in the quick start."""

from __future__ import annotations

import pytest

from groundtune.core.strategies.configs import ModelBasedConfig
from groundtune.errors import ScenarioError
from groundtune.session.scenario import builtin_scenario, scenario_from_dict


def test_the_quick_start_flies_the_structural_mode() -> None:
    cfg = builtin_scenario("paper_fr_pair").tuner_config().strategy
    assert isinstance(cfg, ModelBasedConfig)
    assert cfg.structural_width == pytest.approx(0.15) and cfg.placement_delay == "all"
    assert cfg.structural_prediction == "measured"


def test_the_mode_is_off_unless_a_scenario_sets_it() -> None:
    cfg = builtin_scenario("paper_model_based").tuner_config().strategy
    assert isinstance(cfg, ModelBasedConfig) and cfg.structural_width == 0.0
    assert ModelBasedConfig().structural_width == 0.0


@pytest.mark.parametrize(("key", "value"), [("structural_width", -0.1),
                                            ("structural_min_support", 0.5)])
def test_out_of_range_values_are_refused(key: str, value: float) -> None:
    raw = {k: dict(v) for k, v in builtin_scenario("paper_fr_pair").raw.items()}
    raw["strategy"][key] = value
    with pytest.raises(ScenarioError, match=key):
        scenario_from_dict(raw).tuner_config()
