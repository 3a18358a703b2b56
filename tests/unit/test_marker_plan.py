"""``replay`` without a journal: a window found by the excitation marker is cut as the maneuver
flew it (groundtune.commands._marker_plan), counted from the marker window's own lead."""

from __future__ import annotations

import dataclasses

import pytest

from groundtune.commands._marker_plan import (
    MARKER_LEAD_S,
    MARKER_TAIL_S,
    marker_window_options,
)
from groundtune.core.identify import IdentifyOptions
from groundtune.core.maneuvers import Window
from groundtune.protocol import session as ses

PAIR = ses.ExcitationPlan("multisine", 0.0175, 10.0, 0.2, 2.0, 1.5, 1.5, 3.0, 2)
PRE = dataclasses.replace(PAIR, preroll_s=1.5)


def _window(run_s: float) -> Window:
    """A marker window whose marker ran ``run_s`` (as find_windows pads it)."""
    return Window(100.0, 100.0 + MARKER_LEAD_S + run_s + MARKER_TAIL_S, "excitation", "EXC 1")


@pytest.mark.parametrize("jitter", [-0.1, 0.0, 0.1])
def test_a_single_pre_rolled_run_is_cut_at_its_period_from_the_marker_lead(jitter: float) -> None:
    opts = marker_window_options(IdentifyOptions(), PRE, _window(11.5 + jitter))
    assert opts.sign_pair_s is None
    assert opts.period_s == (MARKER_LEAD_S + 1.5, 10.0)  # not the scenario's lead, 1.5 s
    assert opts.excited_hz == PRE.for_maneuver(0).period_lines_hz


def test_a_pair_run_is_cut_into_its_halves_from_the_marker_lead() -> None:
    opts = marker_window_options(IdentifyOptions(), PRE, _window(23.0))
    assert opts.sign_pair_s == (MARKER_LEAD_S, 10.0, 3.0) and opts.period_s is None


def test_a_single_run_without_a_pre_roll_is_one_record() -> None:
    opts = marker_window_options(IdentifyOptions(), PAIR, _window(10.0))
    assert opts.sign_pair_s is None and opts.period_s is None and opts.excited_hz is None


def test_a_scenario_without_pairs_or_pre_roll_keeps_the_options() -> None:
    plain = dataclasses.replace(PAIR, sign_pair_gap_s=0.0, sign_pair_from=1)
    given = IdentifyOptions(band_hz=(0.3, 1.8), tau_s=0.04)
    assert marker_window_options(given, plain, _window(10.0)) == given
