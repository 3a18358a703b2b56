"""The turbulence scenarios are the quick start's configuration (scenarios/paper_fr_pair.toml)
with turbulence, twice the sensor noise, the operator's budget and margins stated and the
covariance that counts the gusts; nothing else differs (issue 15: measure the product's best
configuration in the gusts)."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import pytest

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
ALLOWED = {("scenario", "name"), ("scenario", "description"), ("sitl", "noise_scale"),
           ("sitl", "turbulence_w20_m_s"), ("strategy", "max_maneuvers"),
           ("identification", "covariance"),
           ("safety", "min_gain_margin_db"), ("safety", "min_phase_margin_deg"),
           # maneuver 1 unpaired (sign_pair_from = 2) is measured in calm air only: in the gusts
           # every maneuver stays paired until it is measured there
           ("excitation", "sign_pair_from"),
           # and so is its pre-roll (a maneuver-1 record of the calm-air quick start)
           ("excitation", "preroll_s"), ("excitation", "preroll_lead_s"),
           # (settle_s: 6 s as the quick start since the joint fit's pooled weights; with the own
           # weights 6 s had measured worse in the gusts, docs/turbulence.md)
           # the joint fit for residual-based covariances (groundtune.core.joint_weights): the
           # own weights are biased when the covariances follow the errors, as in the gusts
           ("strategy", "joint_weights"), ("strategy", "joint_scale"),
           # and a wider stop band (2.5 sigma; 2 gave 10 % false convergence, seeds 1-20)
           ("strategy", "band_sigma"),
           # issue 14's structural mode (and its delayed first placement) is measured in calm
           # air only; the turbulence scenarios keep the joint design until it is measured there
           ("strategy", "placement_delay"), ("strategy", "structural_width"),
           ("strategy", "structural_min_support"), ("strategy", "structural_prediction")}


def _flat(d: dict[str, Any], prefix: tuple[str, ...] = ()) -> dict[tuple[str, ...], Any]:
    out: dict[tuple[str, ...], Any] = {}
    for k, v in d.items():
        out |= _flat(v, prefix + (k,)) if isinstance(v, dict) else {prefix + (k,): v}
    return out


@pytest.mark.parametrize(("name", "w20"), [("turbulence", 3.0), ("turbulence_light", 7.7)])
def test_turbulence_scenario_is_the_quick_start_in_gusts(name: str, w20: float) -> None:
    base = _flat(tomllib.loads((SCENARIOS / "paper_fr_pair.toml").read_text()))
    got = _flat(tomllib.loads((SCENARIOS / f"{name}.toml").read_text()))
    differ = {k for k in base.keys() | got.keys() if base.get(k) != got.get(k)}
    assert differ <= ALLOWED, sorted(differ - ALLOWED)
    assert got[("sitl", "turbulence_w20_m_s")] == w20 and got[("sitl", "noise_scale")] == 2.0
    assert got[("strategy", "name")] == "model_based"
    assert got[("identification", "method")] == "frequency_response"
    assert got[("excitation", "sign_pair_gap_s")] > 0.0
    assert got[("identification", "covariance")] == "residual_local"  # gusts are not sensor noise
    # the joint fit for covariances that follow the errors (groundtune.core.joint_weights)
    assert got[("strategy", "joint_weights")] == "pooled"
    assert got[("strategy", "joint_scale")] == "metrics"
