"""bench/firmware_truth.py, the black-box truth of a running autopilot (always runs, no firmware).

- The response at the harmonics and its match recover a known second-order system with delay
  from a periodic input (exact steady-state output): the measurement and fit are right.
- Over MAVLink against the surrogate's ArduPlane- and PX4-style personalities served on
  loopback (the very code path real firmware goes through: gains written, mode set, periodic
  stick from the ground station, reported attitude and stick), the truth agrees with the same
  loop measured in process (the definition the surrogate's sessions are judged by), and the
  vehicle's gains and mode are restored afterwards.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bench.firmware_truth import (
    measure_over_link,
    measure_surrogate,
    periodic_signal,
    response_at_harmonics,
)
from groundtune.core.attitude_es import second_order_response
from groundtune.core.excitation import ExcitationSpec, generate
from groundtune.evaluation.attitude_truth import match_second_order
from groundtune.evaluation.sim_setup import sim_config
from groundtune.session.builtin_sitl import free_udp_port
from groundtune.session.scenario import SCENARIO_DIR, load_scenario
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation


def test_periodic_signal_repeats_one_period() -> None:
    one = generate(ExcitationSpec("multisine", 0.1, 10.0, 0.2, 2.0), 0.02)
    sig = periodic_signal(one, 3)
    n = one.t_s.size - 1
    assert sig.t_s.size == 3 * n + 1 and sig.t_s[-1] == pytest.approx(30.0)
    np.testing.assert_array_equal(sig.u_rad[:n], sig.u_rad[2 * n:3 * n])
    assert sig.u_rad[-1] == 0.0
    with pytest.raises(ValueError, match="periods"):
        periodic_signal(one, 0)


def test_known_second_order_recovered_from_a_periodic_record() -> None:
    zeta, wn, tau, k = 0.62, 7.4, 0.048, 0.9
    period, periods, dt = 20.0, 3, 0.02
    freq = np.arange(4, 61) / period  # 0.2-3 Hz harmonics
    rng = np.random.default_rng(5)
    phase = rng.uniform(0, 2 * math.pi, freq.size)
    t = np.arange(int(round(periods * period / dt))) * dt
    g = second_order_response(2j * np.pi * freq, zeta, wn, tau, k)
    u = np.cos(2 * np.pi * np.outer(t, freq) + phase) @ np.full(freq.size, 0.01)
    y = np.cos(2 * np.pi * np.outer(t, freq) + phase + np.angle(g)) @ (0.01 * np.abs(g))
    h, spread = response_at_harmonics(t, u, y, freq, period, periods)
    np.testing.assert_allclose(h, g, rtol=2e-3)
    assert spread < 1e-6  # exact steady state: every period the same
    m = match_second_order(freq, h)
    assert m.zeta == pytest.approx(zeta, rel=2e-3)
    assert m.omega_n_rad_s == pytest.approx(wn, rel=2e-3)
    assert m.tau_s == pytest.approx(tau, abs=1e-3)


CASES = {"arduplane_pitch": {"PTCH_RATE_P": 0.13, "PTCH2SRV_TCONST": 0.43},
         "px4_pitch": {"FW_PR_P": 0.137, "FW_P_TC": 0.531}}


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CASES))
def test_truth_over_mavlink_matches_the_loop_in_process(name: str) -> None:
    sc = load_scenario(SCENARIO_DIR / f"{name}.toml")
    gains = CASES[name]
    inproc = measure_surrogate(sc, gains, periods=3)
    port = free_udp_port()
    cfg = sim_config(sc, noise_scale=0.0, turbulence_w20_m_s=0.0)
    # the stick is paced on vehicle time from the ground station: on a loaded machine, a SITL
    # that runs free gets it late (measured: zeta -1.9 %, period spread up to 2.3); it waits
    # for the read reports (0.1 s ahead at most), as `serve --wait-for-reader` does
    server = SitlServer(ServerConfig(udp_target=("127.0.0.1", port), speedup=4.0, seed=0,
                                     reader_lead_s=0.1),
                        sim=make_simulation(cfg, seed=0))
    server.start()
    try:
        mode_before = server.sim.autopilot.mode
        start = {g: server.params.get(g) for g in gains}
        link = measure_over_link(f"udpin:127.0.0.1:{port}", sc, gains, periods=3, discard=1,
                                 timeout_s=400.0, say=lambda _s: None, report_reads=True)
        assert server.sim.autopilot.mode == mode_before  # restored
        assert {g: server.params.get(g) for g in gains} == pytest.approx(start)
    finally:
        server.stop()
        server.close()
    print(f"{name}: in process zeta {inproc.zeta:.4f} omega_n {inproc.omega_n_rad_s:.4f}; "
          f"over MAVLink zeta {link.zeta:.4f} omega_n {link.omega_n_rad_s:.4f}, period spread "
          f"{link.period_spread:.3f}")
    assert link.harmonics == inproc.harmonics
    assert link.zeta == pytest.approx(inproc.zeta, rel=0.015)
    assert link.omega_n_rad_s == pytest.approx(inproc.omega_n_rad_s, rel=0.015)
    # the largest change between the first and last period over 57 harmonics: at ~3 Hz, where
    # |theta/theta_cmd| is small, the stick's integer steps and 20-ms frames show (~5 % on a
    # quiet machine; 0.10-0.14 measured in loaded clean-clone suite runs, PX4 and ArduPlane,
    # with zeta and omega_n still within 1.5 %); what it guards against is a stick that lost
    # its pacing (a free-running SITL on a loaded machine: up to 2.3)
    assert link.period_spread < 0.2


def test_cli_prints_json_then_a_table(capsys: pytest.CaptureFixture[str]) -> None:
    from bench.firmware_truth import main

    assert main(["--scenario", str(SCENARIO_DIR / "px4_pitch.toml"), "--surrogate",
                 "--gain", "FW_PR_P=0.137", "--gain", "FW_P_TC=0.531", "--periods", "2"]) == 0
    text = capsys.readouterr().out
    out = json.loads(text[:text.index("\nmetric")])
    assert out["gains"] == {"FW_PR_P": 0.137, "FW_P_TC": 0.531}
    assert out["period_spread"] is None  # not measured in process
    assert out["relative_error"]["zeta"] == pytest.approx(out["zeta"] / 0.70 - 1.0)
    with pytest.raises(SystemExit):
        main(["--scenario", str(SCENARIO_DIR / "px4_pitch.toml"), "--surrogate",
              "--gain", "FW_PR_P"])
