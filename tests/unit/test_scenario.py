"""The scenario loader: the shipped files, unknown keys, ranges, and a fuzz of the loader."""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from groundtune.core.strategies.configs import ModelBasedConfig, PaperConfig, StatisticalConfig
from groundtune.errors import ScenarioError
from groundtune.evaluation.sim_setup import sim_config
from groundtune.session.scenario import (
    SCENARIO_DIR,
    builtin_scenario,
    load_scenario,
    scenario_from_dict,
)

PAPER = tomllib.loads((SCENARIO_DIR / "paper_baseline.toml").read_text())


def _with(path: tuple[str, ...], value: Any) -> dict[str, Any]:
    raw = copy.deepcopy(PAPER)
    node = raw
    for key in path[:-1]:
        node = node.setdefault(key, {})
    node[path[-1]] = value
    return raw


def test_paper_baseline_is_the_papers_case() -> None:
    s = builtin_scenario("paper_baseline")
    assert s.flight["airspeed_m_s"] == pytest.approx(80 * 0.3048)
    assert s.flight["altitude_m"] == pytest.approx(1000 * 0.3048)
    assert s.gain_names == ("SAS_KALPHA", "SAS_KQ") and s.start_gains == (0.0, 0.0)
    t = s.tuner_config()
    assert t.targets == (0.7, 5.0) and t.thresholds == (0.02, 0.02)
    assert t.metric_names == ("zeta", "omega_n_rad_s") and t.strategy.perturbation_rel == 0.10  # type: ignore[attr-defined]
    assert t.feedback is not None and [f.state_index for f in t.feedback] == [0, 1]
    assert all(f.sign == -1.0 for f in t.feedback)
    plan = s.excitation_plan()
    assert plan.shape == "multisine" and 5 * plan.window_s == pytest.approx(65.0)
    assert plan.amplitude_rad == pytest.approx(math.radians(1.0))
    sim = sim_config(s)
    assert (sim.k_alpha, sim.k_q, sim.noise_scale) == (0.0, 0.0, 1.0)
    assert s.identify_options().band_hz == (0.2, 2.0)
    assert s.identify_options().method == "equation_error"  # Grauer's exact procedure
    assert s.strategy["name"] == "paper"
    assert s.session_config(keep=True).keep


def test_the_default_scenario_is_the_products_configuration_on_the_papers_case() -> None:
    """``groundtune tune`` without arguments: the paper's case (condition, gains, targets,
    maneuver) with the model-based strategy on the frequency-response identifier, each maneuver
    flown as a sign pair; Grauer's procedure stays one scenario away. ``identify``/``replay``
    default to the unpaired model-based scenario's settings (a file is not assumed paired)."""
    from groundtune.cli import build_parser
    from groundtune.session.scenario import DEFAULT_SCENARIO, TUNE_SCENARIO

    assert TUNE_SCENARIO == "paper_fr_pair" and DEFAULT_SCENARIO == "paper_model_based"
    args = build_parser().parse_args(["tune"])
    assert Path(args.scenario).name == f"{TUNE_SCENARIO}.toml"
    best, paper = builtin_scenario(TUNE_SCENARIO), builtin_scenario("paper_baseline")
    assert best.strategy["name"] == "model_based"
    assert best.identification["method"] == "frequency_response"
    assert best.flight == paper.flight and best.start_gains == paper.start_gains
    assert best.tuner_config().targets == paper.tuner_config().targets
    b, p = best.excitation_spec(), paper.excitation_spec()
    assert (b.shape, b.amplitude_rad, b.duration_s) == (p.shape, p.amplitude_rad, p.duration_s)
    assert b.sign_pair_gap_s > 0 and p.sign_pair_gap_s == 0
    assert builtin_scenario(DEFAULT_SCENARIO).excitation_spec().sign_pair_gap_s == 0


@pytest.mark.parametrize("name", ["paper_baseline", "nonzero_start", "turbulence",
                                  "turbulence_light", "target_06_6", "paper_model_based"])
def test_every_shipped_scenario_loads_and_builds_its_configs(name: str) -> None:
    s = builtin_scenario(name)
    assert s.name == name
    s.session_config(), sim_config(s), s.excitation_spec(), s.identify_options()


def test_the_variants_differ_where_they_should() -> None:
    nz, tb, t6 = (builtin_scenario(n) for n in ("nonzero_start", "turbulence", "target_06_6"))
    assert nz.start_gains == (-0.08, 0.02) and sim_config(nz).k_alpha == -0.08
    assert sim_config(tb).turbulence_w20_m_s > 0 and sim_config(tb).noise_scale > 1
    assert t6.tuner_config().targets == (0.6, 6.0)


@pytest.mark.parametrize(
    ("path", "value", "fragment"),
    [
        (("strategy", "bogus"), 1, "unknown key 'bogus'"),
        (("bogus",), {}, "unknown key 'bogus' in top level"),
        (("gains", "SAS_KQ", "max_stp"), 0.1, "[gains.SAS_KQ]: unknown key 'max_stp'"),
        (("gains", "SAS_KQ", "max_step"), -1.0, "[gains.SAS_KQ] max_step = -1.0 out of range"),
        (("gains", "SAS_KQ", "start"), 0.5, "start = 0.5 outside [min, max]"),
        (("gains", "SAS_KQ", "feedback_state"), "r", "feedback_state = 'r'; valid: alpha, q"),
        (("metrics", "omega"), {"target": 5.0}, "unknown key 'omega' in [metrics]"),
        (("metrics", "zeta", "threshold"), 0.0, "[metrics.zeta] threshold = 0.0 out of range"),
        (("excitation", "source"), "radio", "source = 'radio'; valid: onboard, gcs, pilot"),
        (("excitation", "amplitude_deg"), "2", "amplitude_deg = '2': expected a number"),
        (("excitation", "f_min_hz"), 3.0, "f_min_hz = 3.0 must be < f_max_hz"),
        (("stop", "rule"), "never", "rule = 'never'; valid: threshold, statistical"),
        (("strategy", "max_maneuvers"), 0, "max_maneuvers = 0 out of range"),
        (("strategy", "hold_tau"), 1, "hold_tau = 1: expected true or false"),
        (("sitl", "noise_scale"), "x", "[sitl] noise_scale = 'x': expected a number"),
        (("identification", "band_hz"), [2.0, 0.1], "band_hz = [2.0, 0.1]"),
        (("identification", "metric_set"), "xyz", "metric_set = 'xyz'; valid"),
        (("seeds", "sim"), -3, "[seeds] sim = -3 out of range"),
        (("strategy", "name"), "newton", "name = 'newton'; valid: paper, statistical, model_based"),
        (("strategy", "band_sigma"), 0.0, "[strategy] band_sigma = 0.0 out of range"),
        (("strategy", "locality"), -1.0, "[strategy] locality = -1.0 out of range"),
    ],
)
def test_bad_values_name_the_key(path: tuple[str, ...], value: Any, fragment: str) -> None:
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(_with(path, value), source="x.toml")
    assert fragment in str(info.value) and "x.toml" in str(info.value)


@pytest.mark.parametrize(
    ("path", "value", "fragment"),
    [
        (("sitl", "fcs_rate"), 50.0, "unknown key 'fcs_rate' in [sitl]; valid keys: "),
        (("sitl", "noise_scale"), -1.0, "noise_scale must be >= 0"),
    ],
)
def test_sitl_keys_are_checked_where_the_simulator_runs(
        path: tuple[str, ...], value: Any, fragment: str) -> None:
    scenario = scenario_from_dict(_with(path, value), source="x.toml")  # the ground station's
    with pytest.raises(ScenarioError) as info:  # ... and the simulator's verdict
        sim_config(scenario)
    assert fragment in str(info.value) and "x.toml" in str(info.value)


def test_a_gain_the_sitl_does_not_have_is_an_error_not_zero() -> None:
    raw = _with(("gains", "SAS_KTHETA"), {"start": 0.1, "min": -1.0, "max": 1.0,
                                          "max_step": 0.1})
    scenario = scenario_from_dict(raw, source="x.toml")
    with pytest.raises(ScenarioError, match="'SAS_KTHETA' is not a SAS parameter of the SITL; "
                                            "valid: SAS_KALPHA, SAS_KQ"):
        sim_config(scenario)


def test_model_based_scenario_is_the_paper_case_with_the_joint_strategy() -> None:
    mb, paper = builtin_scenario("paper_model_based"), builtin_scenario("paper_baseline")
    cfg, ref = mb.tuner_config(), paper.tuner_config()
    assert isinstance(cfg.strategy, ModelBasedConfig) and type(ref.strategy) is PaperConfig
    assert cfg.strategy.name == "model_based" and ref.strategy.name == "paper"
    mbc = cfg.strategy
    assert mbc.metric_set == "zeta_wn" and mbc.band_sigma == 2.0
    assert (mbc.locality, mbc.probe_scale, mbc.scale_prior_dof) == (0.7, 0.5, 4.0)
    assert mb.identify_options().covariance == "sensor"
    assert paper.identify_options().covariance == "residual"
    same = ("gain_names", "targets", "thresholds", "lower", "upper", "max_step", "feedback")
    assert all(getattr(cfg, f) == getattr(ref, f) for f in same)
    assert mb.excitation_plan() == paper.excitation_plan()
    assert sim_config(mb) == sim_config(paper)


def test_missing_required_keys_and_files(tmp_path: Path) -> None:
    raw = copy.deepcopy(PAPER)
    del raw["gains"]["SAS_KQ"]["max_step"]
    with pytest.raises(ScenarioError, match=r"\[gains.SAS_KQ\] max_step: required key missing"):
        scenario_from_dict(raw)
    with pytest.raises(ScenarioError, match="cannot read scenario"):
        load_scenario(tmp_path / "nope.toml")
    (tmp_path / "bad.toml").write_text("[scenario\nname=")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(tmp_path / "bad.toml")
    with pytest.raises(ScenarioError, match="valid: .*paper_baseline"):
        builtin_scenario("nope")


def test_start_omitted_means_the_vehicles_gains() -> None:
    raw = copy.deepcopy(PAPER)
    del raw["gains"]["SAS_KQ"]["start"]
    s = scenario_from_dict(raw)
    assert s.start_gains is None and s.session_config().start_gains is None


_leaf = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                  st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
                  st.lists(st.floats(-10, 10), max_size=3))


def _paths() -> list[tuple[str, ...]]:
    out: list[tuple[str, ...]] = []
    for sec, table in PAPER.items():
        for key, val in table.items():
            if isinstance(val, dict):
                out += [(sec, key, k) for k in val]
            else:
                out.append((sec, key))
    return out


@given(path=st.sampled_from(_paths()), value=_leaf,
       extra=st.one_of(st.none(), st.text(min_size=1, max_size=6)))
def test_fuzz_the_loader_only_ever_raises_scenario_error(
        path: tuple[str, ...], value: Any, extra: str | None) -> None:
    raw = _with(path, value)
    if extra is not None:
        raw = _with(path[:-1] + (extra,), value)
    try:
        s = scenario_from_dict(raw)
    except ScenarioError:
        return
    s.session_config()  # whatever loads also builds
    try:
        sim_config(s)
    except ScenarioError as err:  # [sitl] keys are the simulator's, checked where it runs
        assert "[sitl]" in str(err) or "[gains]" in str(err)
    s.excitation_spec()
    s.identify_options()


def test_strategy_options_reach_the_tuner() -> None:
    s = scenario_from_dict(_with(("strategy", "sensitivity_update"), "broyden"))
    assert s.tuner_config().strategy == PaperConfig(floor_sigma=2.0, sensitivity_update="broyden")
    stat = scenario_from_dict(_with(("stop", "rule"), "statistical")).tuner_config().strategy
    assert type(stat) is StatisticalConfig and stat.band_sigma == 2.0
    t = builtin_scenario("paper_baseline").tuner_config()
    assert t.perturbation_max == (0.05, 0.01) and t.perturbation_floor == (0.01, 0.002)
    with pytest.raises(ScenarioError, match=r"perturbation_max = 0.0 out of range \(0"):
        scenario_from_dict(_with(("gains", "SAS_KQ", "perturbation_max"), 0.0))


def test_shipped_scenarios_resolve_by_name_from_any_folder(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    # from a wheel the README's `--scenario scenarios/X.toml` has no such file in the user's
    # folder: the shipped copy is found instead; a real file of that name still wins
    from groundtune.session.scenario import resolve_scenario_path

    monkeypatch.chdir(tmp_path)
    for spelling in ("scenarios/paper_model_based.toml", "paper_model_based.toml",
                     "paper_model_based"):
        assert resolve_scenario_path(spelling) == SCENARIO_DIR / "paper_model_based.toml"
    assert load_scenario("scenarios/paper_model_based.toml").strategy["name"] == "model_based"
    (tmp_path / "scenarios").mkdir()
    own = tmp_path / "scenarios" / "paper_model_based.toml"
    own.write_text((SCENARIO_DIR / "paper_baseline.toml").read_text())
    assert resolve_scenario_path("scenarios/paper_model_based.toml") == Path(
        "scenarios/paper_model_based.toml")
    with pytest.raises(ScenarioError, match="does not exist.*paper_baseline"):
        resolve_scenario_path("elsewhere/paper_baseline.toml")
