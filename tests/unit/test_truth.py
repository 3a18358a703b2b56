"""The truth: the estimator-free equivalent-system match, linearized and nonlinear."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from groundtune.errors import ScenarioError
from sitl_bridge.config import SimConfig
from sitl_bridge.sim import Simulation
from sitl_bridge.truth import (
    PeriodicExcitation,
    SecondOrderCommand,
    ShortPeriodLoes,
    closed_loop_response,
    linear_truth,
    log_grid,
    match_frequency_response,
    match_measured,
    measure_frequency_response,
    nonlinear_truth,
    truth,
)
from sitl_bridge.truth.equivalent_system import PHASE_WEIGHT, mismatch_residuals
from sitl_bridge.truth.measured import set_named_gains

ROOT = Path(__file__).resolve().parents[2]
PAPER_FINAL = (-0.1564, 0.068)
BAND = (0.2, 2.0)
# a known short-period LOES: theta = [L_a, L_q, L_eta, M_a, M_q, M_eta], tau
KNOWN = np.array([-5.3, 0.97, -0.21, -38.0, -4.1, -72.0, 0.043])
GENERIC_START = (-6.0, 1.0, -2.0, -20.0, -5.0, -90.0, 0.05)


@pytest.mark.parametrize("responses", [("q", "az"), ("alpha", "q"), ("alpha", "q", "az")])
def test_match_recovers_a_known_loes_exactly_from_its_own_response(
        responses: tuple[str, ...]) -> None:
    model = ShortPeriodLoes(24.384)
    omega = log_grid(BAND)
    g = model.responses(KNOWN, (1j * omega).astype(np.complex128))
    m = match_frequency_response(omega, {r: g[r] for r in responses}, model, [GENERIC_START])
    assert m.cost < 1e-12
    np.testing.assert_allclose(m.parameters, KNOWN, rtol=1e-6)
    a = np.array([[KNOWN[0], KNOWN[1]], [KNOWN[3], KNOWN[4]]])
    wn = math.sqrt(np.linalg.det(a))
    assert m.omega_n == pytest.approx(wn, rel=1e-9)
    assert m.zeta == pytest.approx(-np.trace(a) / (2 * wn), rel=1e-9)
    assert m.responses == responses and len(m.omega_rad_s) == 40


def test_a_z_response_is_the_kinematics_of_alpha_and_q() -> None:
    v0 = 24.384
    s = (1j * log_grid(BAND)).astype(np.complex128)
    g = ShortPeriodLoes(v0).responses(KNOWN, s)
    # alpha_dot - q = (g/V0) a_z [g]: at trim (no alpha_dot) a pitch rate makes a_z negative
    np.testing.assert_allclose(g["az"] * 9.80665 / v0, s * g["alpha"] - g["q"], rtol=1e-12)


def test_cost_is_the_milstd_weighting_per_point() -> None:
    omega = log_grid(BAND, 10)
    model = np.exp(1j * omega * 0.1).astype(np.complex128)
    measured = model * 10 ** (1.0 / 20.0) * np.exp(1j * math.radians(5.0))
    r = mismatch_residuals(measured, model)
    assert float(np.sum(r**2) / omega.size) == pytest.approx(1.0 + PHASE_WEIGHT * 25.0, rel=1e-9)


def test_a_second_order_command_model_is_recovered_too() -> None:
    model = SecondOrderCommand("theta")
    known = np.array([0.95, 0.62, 3.4, 0.08])
    omega = log_grid((0.1, 3.0))
    g = model.responses(known, (1j * omega).astype(np.complex128))
    m = match_frequency_response(omega, g, model, [(1.0, 0.7, 3.0, 0.05)])
    assert m.cost < 1e-12 and m.zeta == pytest.approx(0.62) and m.omega_n == pytest.approx(3.4)


def test_bad_match_inputs_name_the_problem() -> None:
    omega = log_grid(BAND)
    model = ShortPeriodLoes(24.0)
    with pytest.raises(ScenarioError, match="no response 'theta'"):
        match_frequency_response(omega, {"theta": np.ones(40, complex)}, model, [GENERIC_START])
    with pytest.raises(ScenarioError, match="needs 7 values"):
        match_frequency_response(omega, {"q": np.ones(40, complex)}, model, [(1.0, 2.0)])
    with pytest.raises(ScenarioError, match="band"):
        log_grid((2.0, 0.2))


def test_open_loop_and_gains_move_the_truth() -> None:
    base = truth(0.0, 0.0, band_hz=BAND)
    final = truth(*PAPER_FINAL, band_hz=BAND)
    assert base.open_loop.short_period.omega_n == pytest.approx(7.30, abs=0.05)
    # the q/a_z equivalent system of the open loop (actuator, delay, hold) near the airframe's
    assert base.zeta == pytest.approx(0.80, abs=0.03) and base.omega_n == pytest.approx(7.3, 0.2)
    assert base.tau_s == pytest.approx(0.049, abs=0.005)
    assert final.omega_n < base.omega_n - 2.0 and final.zeta < base.zeta - 0.1
    assert base.cost < 0.1 and final.cost < 0.5  # 2nd order + delay fits the loop well
    assert final.match.responses == ("q", "az") and final.match.method == "linearized loop"


def test_truth_is_cached_and_independent_of_noise_settings_and_estimator_options() -> None:
    a = truth(*PAPER_FINAL, band_hz=BAND)
    noisy = SimConfig(noise_scale=3.0, turbulence_w20_m_s=5.0, k_alpha=1.0,
                      sensor_biases=(("alpha_rad", 0.02),))
    b = truth(*PAPER_FINAL, config=noisy, band_hz=BAND)
    assert b is a  # cached, and the same key
    assert truth(*PAPER_FINAL, band_hz=BAND) is a
    assert linear_truth(SimConfig(), BAND, k_alpha=PAPER_FINAL[0], k_q=PAPER_FINAL[1]) is a.match

    class Options:  # what the harness passes: only band_hz is read, a held delay is not
        band_hz = BAND
        tau_s = 0.0615

    c = truth(*PAPER_FINAL, options=Options(), lead_s=0.5, tail_s=2.0)
    assert c.metrics == a.metrics
    assert truth(*PAPER_FINAL, band_hz=(0.1, 2.0)).metrics != a.metrics  # the band matters


def test_linear_response_matches_the_simulated_loop_at_one_frequency() -> None:
    cfg = SimConfig(noise_scale=0.0, k_alpha=PAPER_FINAL[0], k_q=PAPER_FINAL[1])
    f, amp = 1.0, math.radians(0.05)
    sim = Simulation(cfg)
    tt = np.linspace(0.0, 12.0, 4801)
    sim.start_input(tt, amp * np.sin(2 * math.pi * f * tt))
    sim.advance(8.0)
    sim.start_recording()
    sim.advance(4.0)
    s = sim.stop_recording()[:-1]
    t = np.array([x.t_s for x in s])
    basis = np.column_stack([np.sin(2 * math.pi * f * t), np.cos(2 * math.pi * f * t),
                             np.ones_like(t), t])
    lin = closed_loop_response(cfg, np.array([2 * math.pi * f]), ("q", "az"))
    for name, field in (("q", "q_rad_s"), ("az", "az_g")):
        y = np.array([getattr(x, field) for x in s])
        a, b = np.linalg.lstsq(basis, y, rcond=None)[0][:2]
        measured = complex(a, b) / amp  # y = Im[G e^{jwt}] = |G| sin(wt + phase)
        assert abs(measured) == pytest.approx(abs(lin[name][0]), rel=0.03)
        assert np.angle(measured * 1j) == pytest.approx(np.angle(lin[name][0] * 1j), abs=0.05)


FAST = PeriodicExcitation(math.radians(0.5), period_s=20.0, periods=4, discard=2)


def test_nonlinear_loop_confirms_the_linear_truth_at_the_paper_final_gains() -> None:
    lin = linear_truth(SimConfig(), BAND, k_alpha=PAPER_FINAL[0], k_q=PAPER_FINAL[1])
    nl = nonlinear_truth(SimConfig(), {"SAS_KALPHA": PAPER_FINAL[0], "SAS_KQ": PAPER_FINAL[1]},
                         BAND, amplitude_rad=math.radians(0.5), excitation=FAST)
    assert nl.match.zeta == pytest.approx(lin.zeta, rel=0.01)
    assert nl.match.omega_n == pytest.approx(lin.omega_n, rel=0.01)
    assert nl.match.tau_s == pytest.approx(lin.tau_s, abs=0.003)
    assert nl.match.cost < 2.0 * lin.cost + 0.1
    assert max(nl.measured.period_spread) < 0.02  # the transient is gone
    again = nonlinear_truth(SimConfig(), {"SAS_KQ": PAPER_FINAL[1], "SAS_KALPHA": PAPER_FINAL[0]},
                            BAND, amplitude_rad=math.radians(0.5), excitation=FAST)
    assert again is nl  # cached, whatever the order of the named gains


class _RecordingLoop:
    """A surrogate loop that also has a named parameter of its own (as other loops will)."""

    def __init__(self, cfg: SimConfig) -> None:
        self.sim = Simulation(cfg)
        self.params: dict[str, float] = {}
        self.gains = self.sim.gains

    def set_gains(self, ka: float, kq: float) -> None:
        self.sim.set_gains(ka, kq)

    def set_parameter(self, name: str, value: float) -> None:
        self.params[name] = value

    def __getattr__(self, name: str) -> Any:
        return getattr(self.sim, name)


def test_any_named_gains_and_any_recorded_response_can_be_measured_and_matched() -> None:
    loops: list[_RecordingLoop] = []

    def make(cfg: SimConfig) -> _RecordingLoop:
        loops.append(_RecordingLoop(cfg))
        return loops[-1]

    gains: Mapping[str, float] = {"SAS_KQ": 0.05, "PTCH_RATE_P": 0.3}
    meas = measure_frequency_response(SimConfig(), gains, BAND,
                                      PeriodicExcitation(math.radians(0.5)),  # 7 x 20 s
                                      outputs=("theta", "q", "delta"), simulation=make)
    assert loops[0].params == {"PTCH_RATE_P": 0.3} and loops[0].sim.gains == (0.0, 0.05)
    theta, q = meas.response("theta"), meas.response("q")
    w = 2 * np.pi * np.array(meas.freqs_hz)
    ratio = q / (1j * w * theta)  # q = theta_dot in level flight
    assert np.median(np.abs(ratio - 1.0)) < 0.02 and np.max(np.abs(ratio - 1.0)) < 0.08
    m = match_measured(meas, BAND, SecondOrderCommand("delta"), [(1.0, 0.7, 20.0, 0.02)],
                       responses=("delta",))
    assert m.cost >= 0.0 and m.responses == ("delta",)
    with pytest.raises(ScenarioError, match="unknown parameter"):
        set_named_gains(Simulation(SimConfig()), {"PTCH_RATE_P": 0.3})
    with pytest.raises(ScenarioError, match="no signal 'nope'"):
        measure_frequency_response(SimConfig(), {}, BAND, FAST, outputs=("nope",))


def _cli(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, Any]:
    from sitl_bridge.cli import main

    assert main(["truth", *args, "--json"]) == 0
    out: dict[str, Any] = json.loads(capsys.readouterr().out)
    return out


def test_cli_prints_the_truth_with_cost_method_band_and_delay(
        capsys: pytest.CaptureFixture[str]) -> None:
    rep = _cli(capsys, "--gains", str(PAPER_FINAL[0]), str(PAPER_FINAL[1]))
    tr = truth(*PAPER_FINAL, band_hz=BAND)
    assert rep["truth"]["zeta"] == tr.zeta and rep["truth"]["omega_n_rad_s"] == tr.omega_n
    assert rep["truth"]["cost"] == tr.cost and rep["truth"]["tau_s"] == tr.tau_s
    assert rep["truth"]["method"] == "linearized loop" and rep["band_hz"] == list(BAND)
    assert rep["delay"].startswith("free") and rep["truth"]["grid_points"] == 40
    assert "estimator_limit" in rep and "confirmation" not in rep


def test_cli_reads_band_and_gains_from_a_scenario(capsys: pytest.CaptureFixture[str],
                                                  tmp_path: Path) -> None:
    text = (ROOT / "scenarios" / "paper_baseline.toml").read_text()
    path = tmp_path / "band.toml"
    path.write_text(text.replace("band_hz = [0.2, 2.0]", "band_hz = [0.3, 1.8]"))
    rep = _cli(capsys, "--scenario", str(path), "--gains", "-0.1", "0.05")
    assert rep["band_hz"] == [0.3, 1.8] and rep["truth"]["band_hz"] == [0.3, 1.8]
    assert rep["truth"]["zeta"] == truth(-0.1, 0.05, band_hz=(0.3, 1.8)).zeta
    rep = _cli(capsys, "--scenario", str(path), "--band", "0.2", "2.0")
    assert rep["band_hz"] == [0.2, 2.0] and rep["gains"] == {"SAS_KALPHA": 0.0, "SAS_KQ": 0.0}


def test_cli_confirms_on_the_nonlinear_loop_in_plain_text(capsys: pytest.CaptureFixture[str]
                                                           ) -> None:
    from sitl_bridge.cli import main

    assert main(["truth", "--gains", "0", "0", "--method", "both", "--amplitude-deg", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "linearized loop" in out and "noise-free nonlinear loop" in out
    assert "free (matched)" in out and "[0.2, 2.0]" in out
    rep = _cli(capsys, "--gains", "0", "0", "--method", "both", "--amplitude-deg", "0.5")
    d = rep["relative_difference"]
    assert abs(d["zeta"]) < 0.01 and abs(d["omega_n_rad_s"]) < 0.01
    assert rep["confirmation"]["amplitude_deg"] == 0.5


def test_cli_refuses_other_loops_gains_on_the_linear_loop(capsys: pytest.CaptureFixture[str]
                                                          ) -> None:
    from sitl_bridge.cli import main

    with pytest.raises(SystemExit, match="PTCH_RATE_P"):
        main(["truth", "--gain", "PTCH_RATE_P=0.2"])
    with pytest.raises(SystemExit, match="NAME=VALUE"):
        main(["truth", "--gain", "SAS_KQ", "--method", "nonlinear"])


def test_scenario_settings_reject_unknown_sitl_keys(tmp_path: Path) -> None:
    from sitl_bridge.truth.scenario_settings import truth_settings

    text = (ROOT / "scenarios" / "target_06_6.toml").read_text()
    st = truth_settings(ROOT / "scenarios" / "target_06_6.toml")
    assert st.band_hz == (0.2, 2.0) and dict(st.targets) == {"zeta": 0.6, "omega_n_rad_s": 6.0}
    assert st.amplitude_rad == pytest.approx(math.radians(1.0))
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("[sitl]", "[sitl]\nfcs_rate = 50.0", 1))
    with pytest.raises(ScenarioError, match="unknown \\[sitl\\] key.*fcs_rate"):
        truth_settings(bad)
