"""The simulator's view of a scenario, for the in-process evaluation.

:func:`sim_config` is the scenario's SITL set-up (``sitl_bridge.config.SimConfig``), checked by
sitl_bridge (:func:`sitl_bridge.scenario_sim.sim_config_from_tables`: unknown ``[sitl]`` keys
and gains the SITL does not have are errors); :func:`sim_gains` maps the scenario's named gains
to the simulator's SAS gains, by name, so that no gain name is written out here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from groundtune.session.scenario import Scenario
from sitl_bridge.config import SimConfig
from sitl_bridge.scenario_sim import GAIN_FIELDS, gain_fields, sim_config_from_tables

__all__ = ["sim_config", "sim_gains", "named_gains"]


def sim_config(scenario: Scenario, **overrides: Any) -> SimConfig:
    """The SITL set-up of ``scenario`` (flight condition, ``[sitl]``, start gains), then
    ``overrides`` (SimConfig fields).

    Raises
    ------
    ScenarioError
        For an unknown ``[sitl]`` key, an invalid value or a gain the SITL does not have.
    """
    starts = {g.name: g.start for g in scenario.gains}
    return sim_config_from_tables(scenario.flight, scenario.sitl, starts, scenario.source,
                                  **overrides)


def sim_gains(names: Sequence[str], values: Sequence[float],
              base: Mapping[str, float] | None = None) -> tuple[float, float]:
    """(k_alpha, k_q) for the simulator: ``base`` (SimConfig gain fields, default 0) with the
    named gains applied.

    Raises
    ------
    ScenarioError
        For a name that is not one of the SITL's SAS parameters.
    """
    fields = {"k_alpha": 0.0, "k_q": 0.0, **(base or {})}
    fields.update(gain_fields(dict(zip(names, (float(v) for v in values), strict=True))))
    return fields["k_alpha"], fields["k_q"]


def named_gains(names: Sequence[str], k_alpha: float, k_q: float) -> tuple[float, ...]:
    """The simulator's SAS gains as the scenario's named gains, in ``names`` order.

    Raises
    ------
    ScenarioError
        For a name that is not one of the SITL's SAS parameters.
    """
    gain_fields(dict.fromkeys(names, 0.0))  # the names are checked there
    fields = {"k_alpha": k_alpha, "k_q": k_q}
    return tuple(float(fields[GAIN_FIELDS[n]]) for n in names)
