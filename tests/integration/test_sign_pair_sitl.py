"""A sign-paired maneuver flown on the nonlinear SITL (noise free) and identified by
``identify`` from the scenario's options: within 1 % of the estimator-free truth at the paper
gains, where one record of the same 1° multisine is several percent off (issue 14)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from groundtune.core.excitation import ExcitationSpec
from groundtune.core.identify import identify
from groundtune.evaluation.sim_setup import sim_config
from groundtune.session.scenario import load_scenario
from sitl_bridge.sim import Simulation, fly_maneuver
from sitl_bridge.truth import truth

pytestmark = pytest.mark.integration

PAPER_GAINS = (-0.1564, 0.068)  # the paper scenario's final gains
SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "paper_fr_pair.toml"


def test_paired_sitl_record_identified_within_1_percent_of_the_truth() -> None:
    sc = load_scenario(SCENARIO)
    cfg = replace(sim_config(sc), noise_scale=0.0, k_alpha=PAPER_GAINS[0], k_q=PAPER_GAINS[1])
    spec = sc.excitation_spec()
    e = sc.excitation
    rec = fly_maneuver(Simulation(cfg, seed=0), spec, lead_s=e["lead_s"], tail_s=e["tail_s"])
    assert rec.duration_s == pytest.approx(e["lead_s"] + spec.played_s + e["tail_s"], abs=0.05)
    opts = sc.identify_options()
    ref = truth(*PAPER_GAINS, config=sim_config(sc), excitation=spec, options=opts)
    target = np.array([ref.zeta, ref.omega_n])
    paired = np.asarray(identify(rec, opts).metrics.values) / target - 1.0
    assert np.max(np.abs(paired)) < 0.01, paired
    single_spec = ExcitationSpec(spec.shape, spec.amplitude_rad, spec.duration_s, spec.f_min_hz,
                                 spec.f_max_hz)
    one = fly_maneuver(Simulation(cfg, seed=0), single_spec, lead_s=e["lead_s"],
                       tail_s=e["tail_s"])
    single = np.asarray(identify(one, replace(opts, sign_pair_s=None)).metrics.values) / target
    assert np.max(np.abs(single - 1.0)) > 0.02, single  # the bias the pair removes
    assert math.isfinite(float(paired[0]))
