"""The SITL endpoint's simulation: the real one unless the stand-in is asked for, and the
stand-in plays the same excitation shapes as the real one."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from groundtune.core.excitation import ExcitationSpec, generate, sample
from sitl_bridge.server._standin import StandinSim
from sitl_bridge.server.server import make_simulation


def test_an_unimportable_simulation_is_an_error_not_a_silent_stand_in(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "sitl_bridge.sim", None)  # as a missing extension would
    with pytest.raises(ImportError):
        make_simulation(seed=1)
    assert "stand-in" not in capsys.readouterr().err


def test_the_stand_in_is_used_on_request_and_says_so(capsys: pytest.CaptureFixture[str]) -> None:
    sim = make_simulation(seed=1, standin=True)
    assert isinstance(sim, StandinSim)
    assert "--standin" in capsys.readouterr().err
    assert type(make_simulation(seed=1)).__name__ == "Simulation"


@pytest.mark.parametrize("shape", ["multisine", "sweep", "3211", "doublet"])
def test_the_stand_in_plays_the_core_excitation(shape: str) -> None:
    spec = ExcitationSpec(shape, 0.03, 4.0, 0.2, 2.0)  # type: ignore[arg-type]
    sim = StandinSim(seed=3)
    sim.start_excitation(spec)
    dt = 1.0 / 50.0
    signal = generate(spec, dt)
    played = []
    for _ in range(int(round(4.0 / dt)) - 1):
        sim.advance(dt)
        played.append((sim.time_s, sim.sensors().eta_rad))
    t = np.array([p[0] for p in played])
    eta = np.array([p[1] for p in played])
    # eta at step k is the excitation at the step's start, (k - 1) dt after the start
    expected = np.asarray(sample(signal, t - dt))
    assert np.max(np.abs(expected)) > 0.5 * 0.03
    assert eta == pytest.approx(expected, abs=1e-12)
