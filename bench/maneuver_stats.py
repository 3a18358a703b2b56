"""What the per-maneuver identifier benchmarks share (``bench/zeta_bias.py``,
``bench/fr_noise.py``, ``bench/information_bound_scatter.py``,
``bench/identification_coverage.py``): identify many maneuvers and keep the estimates with their
reported sigmas, failures counted (:func:`estimate_each`; zeta, omega_n: :func:`identify_each`),
summarise them per metric against the truth (:func:`per_metric`, :func:`coverage`), vary a
scenario (:func:`scenario_with`) and rule the printed table (:func:`ruled_table`,
:func:`bias_cell`).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from groundtune.core.identify import Identification
from groundtune.errors import GroundtuneError
from groundtune.session.scenario import Scenario, scenario_from_dict

__all__ = ["METRIC_NAMES", "Estimates", "estimate_each", "identify_each", "per_metric",
           "coverage", "scenario_with", "bias_cell", "ruled_table"]

METRIC_NAMES = ("zeta", "omega_n_rad_s")
Item = TypeVar("Item")


@dataclass(frozen=True)
class Estimates:
    """The estimates of the maneuvers identified.

    Attributes
    ----------
    values : (n, P) the estimate of each maneuver identified.
    sigmas : (n, P) their reported one-sigma.
    failed : maneuvers whose identification raised a GroundtuneError (not in values).
    """

    values: np.ndarray
    sigmas: np.ndarray
    failed: int


def estimate_each(items: Iterable[Item],
                  estimate_one: Callable[[Item], tuple[np.ndarray, np.ndarray]]) -> Estimates:
    """``(value, sigma) = estimate_one(item)`` of every item, in order; a GroundtuneError it
    raises counts as failed.

    Whatever producing an item raises (e.g. a flight, when ``items`` is a generator of
    records) is not caught: only ``estimate_one`` runs inside the ``try``.
    """
    values, sigmas, failed = [], [], 0
    for item in items:
        try:
            value, sigma = estimate_one(item)
        except GroundtuneError:
            failed += 1
            continue
        values.append(value)
        sigmas.append(sigma)
    return Estimates(np.asarray(values), np.asarray(sigmas), failed)


def identify_each(items: Iterable[Item],
                  identify_one: Callable[[Item], Identification]) -> Estimates:
    """:func:`estimate_each` of the metrics (zeta, omega_n) of ``identify_one(item)``."""

    def metrics(item: Item) -> tuple[np.ndarray, np.ndarray]:
        idn = identify_one(item)
        return idn.metrics.values, np.sqrt(np.diag(idn.metrics.cov))

    return estimate_each(items, metrics)


def per_metric(x: Iterable[Any], names: Sequence[str] = METRIC_NAMES) -> dict[str, float]:
    """``{name: float(value)}`` over the metrics, in order."""
    return dict(zip(names, (float(a) for a in x), strict=True))


def coverage(values: np.ndarray, sigmas: np.ndarray, center: np.ndarray) -> np.ndarray:
    """Per metric, the share of the maneuvers whose +-2 sigma band covers ``center``."""
    return np.asarray(np.mean(np.abs(values - center) <= 2.0 * sigmas, axis=0))


def scenario_with(base: Scenario, section: str, values: Mapping[str, Any],
                  label: str) -> Scenario:
    """``base`` with ``values`` set in its TOML ``[section]``; its source says ``label``."""
    raw = copy.deepcopy(dict(base.raw))
    raw.setdefault(section, {}).update(values)
    return scenario_from_dict(raw, source=f"{base.source} {label}")


def bias_cell(bias: float, se: float) -> str:
    """A relative bias and its standard error in percent: ``+0.32±0.37``."""
    return f"{100 * bias:>+6.2f}±{100 * se:<5.2f}"


def ruled_table(head: str, rows: Iterable[str], note: str) -> str:
    """The header, a rule as long as it, the rows and a closing note, one per line."""
    return "\n".join([head, "-" * len(head), *rows, note])
