"""The second window of a sign pair continues the first (issue #14): with the phugoid option
the pooled match carries the first window's trim and end state (the phugoid the first half
excites) into the second, instead of assuming the second starts at rest."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from groundtune.commands.montecarlo import resolve_scenario
from groundtune.core.es_transient import chained_end_transients, end_transient
from groundtune.core.excitation import ExcitationSpec, generate
from groundtune.core.identify import identify
from groundtune.core.identify_fr import record_responses
from groundtune.core.loes_sim import simulate_loes
from groundtune.core.sign_pair import split_sign_pair
from groundtune.evaluation.sim_setup import sim_config, sim_gains
from groundtune.evaluation.targets import truth_at
from groundtune.evaluation.variants import Variant
from sitl_bridge.sim import Simulation, fly_maneuver
from tests.shortperiod_cases import TAU_TRUE_S, closed_loop_theta

THETA = closed_loop_theta(-0.05, 0.06)
BAND = (0.2, 2.0)


def _pair_record():  # type: ignore[no-untyped-def]
    spec = ExcitationSpec("multisine", math.radians(1.0), 10.0, *BAND, sign_pair_gap_s=3.0)
    return simulate_loes(THETA, TAU_TRUE_S, generate(spec, 0.001), dt_s=0.02, lead_s=1.5,
                         tail_s=1.5, gains=(-0.05, 0.06))


def _options(phugoid: bool):  # type: ignore[no-untyped-def]
    opts = resolve_scenario("paper_fr_pair").identify_options()
    return replace(opts, phugoid=phugoid)


def test_second_window_takes_the_first_windows_trim_and_end_state() -> None:
    rec = _pair_record()
    opts = _options(True)
    first, second = record_responses(split_sign_pair(rec, opts.sign_pair_s), opts)
    assert not first.continues and second.continues
    np.testing.assert_array_equal(second.trim_values, first.trim_values)
    assert second.stick_trim == first.stick_trim
    np.testing.assert_array_equal(second.start_values, first.end_values)
    chained = chained_end_transients(THETA, (first, second), True)
    np.testing.assert_array_equal(chained[0], end_transient(THETA, first, True))
    assert np.max(np.abs(chained[1] - end_transient(THETA, second, True))) > 0.0


def test_default_and_gapped_records_do_not_chain() -> None:
    rec = _pair_record()
    windows = split_sign_pair(rec, _options(False).sign_pair_s)
    assert not any(fr.continues for fr in record_responses(windows, _options(False)))
    n = windows[1].t_s.size
    later = replace(windows[1], t_s=windows[1].t_s + 0.5)  # starts after a gap: not chained
    assert not any(fr.continues for fr in record_responses((windows[0], later), _options(True)))
    assert n == windows[0].t_s.size


def test_phugoid_option_meets_the_truth_in_the_linear_range() -> None:
    """Noise-free SITL at 0.1 deg (the airframe linear), a sign pair at the paper's converged
    gains: with the phugoid continuation the pair is within 0.5 % of the truth on zeta and
    omega_n (the second window assumed at rest: zeta -1.1 %)."""
    sc = resolve_scenario("paper_fr_pair")
    gains = (-0.1254, 0.0600)
    k_alpha, k_q = sim_gains(sc.gain_names, gains)
    sim = Simulation(sim_config(sc, k_alpha=k_alpha, k_q=k_q, noise_scale=0.0), seed=1)
    spec = replace(sc.excitation_spec(), amplitude_rad=math.radians(0.1))
    rec = fly_maneuver(sim, spec, lead_s=sc.excitation["lead_s"], tail_s=sc.excitation["tail_s"])
    truth = np.asarray(truth_at(Variant(sc), gains, None)[0])
    values = identify(rec, _options(True)).metrics.values
    np.testing.assert_allclose(values, truth, rtol=0.005)
    assert values[0] == pytest.approx(truth[0], rel=0.005)
