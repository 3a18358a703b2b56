"""``groundtune identify FILE``: the shipped example reproduces its truth; bad files exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from groundtune.cli import main
from groundtune.core.identify import identify
from groundtune.session.csvio import read_record

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "shortperiod_example.csv"
TRUTH = ROOT / "examples" / "shortperiod_example.truth.json"


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_json_output_is_the_identification_of_the_file(
    capsys: pytest.CaptureFixture[str],
) -> None:
    status, out, _ = _run(capsys, "identify", "--json", str(EXAMPLE))
    assert status == 0
    got = json.loads(out)
    from groundtune.session.scenario import DEFAULT_SCENARIO, builtin_scenario

    # the CLI's settings without a scenario or journal: the default scenario's (printed)
    assert got["settings"]["source"] == f"default scenario {DEFAULT_SCENARIO}"
    ident = identify(read_record(EXAMPLE), builtin_scenario(DEFAULT_SCENARIO).identify_options())
    assert got["theta_names"] == list(ident.loes.names)
    assert got["theta"] == pytest.approx(list(ident.loes.theta), rel=1e-12)
    assert got["theta_se"] == pytest.approx(list(np.sqrt(np.diag(ident.loes.cov))), rel=1e-12)
    assert (got["tau_s"], got["tau_se_s"]) == pytest.approx(
        (ident.delay.tau_s, ident.delay.se_s), rel=1e-12)
    assert got["gamma"] == pytest.approx(list(ident.metrics.values), rel=1e-12)
    assert len(got["cov_theta"]) == 6 and len(got["R"]) == 2 and len(got["poles"]) == 2


def test_the_examples_truth_is_covered_over_unselected_noise_seeds() -> None:
    """The example's maneuver (scripts/make_example.py) with seeds 1..200, none selected: each
    of theta, tau, gamma has its +-2 sigma band around the truth in the binomial 99.9 % band of
    the nominal 95.4 % (n = 200: >= 0.905), no mean error beyond 0.3 sigma (4 standard errors of
    the mean z) and a z spread within 25 % of 1 (honest standard errors)."""
    from groundtune.core.excitation import ExcitationSpec, generate
    from groundtune.core.loes_sim import NoiseLevels, add_noise, simulate_loes
    from groundtune.core.metrics import zeta_omega_n

    truth = json.loads(TRUTH.read_text())
    theta, tau = np.array(truth["theta"]), float(truth["tau_s"])
    spec = ExcitationSpec(**truth["excitation"])
    clean = simulate_loes(theta, tau, generate(spec, 0.001), dt_s=truth["dt_s"],
                          v0_m_s=truth["v0_m_s"])
    true = np.concatenate([theta, [tau], zeta_omega_n(theta)])
    z = []
    for seed in range(1, 201):
        r = identify(add_noise(clean, NoiseLevels(), np.random.default_rng(seed)))
        est = np.concatenate([r.loes.theta, [r.delay.tau_s], r.metrics.values])
        se = np.sqrt(np.concatenate([np.diag(r.loes.cov), [r.delay.se_s ** 2],
                                     np.diag(r.metrics.cov)]))
        z.append((est - true) / se)
    zz = np.array(z)
    cover = np.mean(np.abs(zz) <= 2.0, axis=0)
    assert np.all(cover >= 0.905), cover
    assert np.all(np.abs(zz.mean(axis=0)) <= 0.3), zz.mean(axis=0)
    assert np.all((zz.std(axis=0) >= 0.75) & (zz.std(axis=0) <= 1.25)), zz.std(axis=0)


def test_held_delay_option_is_used(capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = _run(capsys, "identify", "--json", "--method", "equation_error",
                          "--tau", "0.03", str(EXAMPLE))
    got = json.loads(out)
    assert status == 0 and got["tau_s"] == 0.03 and got["tau_estimated"] is False
    text = got["settings"]["text"]
    assert "delay held at 0.03 s" in text and "overrides" in text, text


def test_settings_come_from_the_default_scenario_and_are_printed(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Without --scenario or a journal: the default scenario's method, band and covariance
    (issue 14: identify once defaulted to 0.1-2 Hz, coloured on, where the scenarios say
    0.2-2 Hz, coloured off)."""
    from groundtune.session.scenario import DEFAULT_SCENARIO, builtin_scenario

    expected = builtin_scenario(DEFAULT_SCENARIO).identify_options()
    status, out, _ = _run(capsys, "identify", "--json", str(EXAMPLE))
    got = json.loads(out)
    err = got["settings"]["text"]
    assert status == 0
    assert got["options"]["band_hz"] == list(expected.band_hz)
    assert got["options"]["method"] == expected.method
    assert got["options"]["coloured"] == expected.coloured
    assert got["settings"]["source"] == f"default scenario {DEFAULT_SCENARIO}"
    band = f"band {expected.band_hz[0]:g}-{expected.band_hz[1]:g} Hz"
    assert f"method {expected.method}" in err and band in err, err


def test_scenario_option_selects_its_settings(capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = _run(capsys, "identify", "--json", "--scenario", "paper_baseline",
                          str(EXAMPLE))
    got = json.loads(out)
    err = got["settings"]["text"]
    assert status == 0 and got["method"] == "equation_error"
    assert got["options"]["band_hz"] == [0.2, 2.0] and got["options"]["coloured"] is False
    assert "scenario paper_baseline" in err and "method equation_error" in err, err


def test_the_journal_beside_the_file_supplies_the_settings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A record beside a session journal is identified with the journal's scenario."""
    from groundtune.session.journal import JournalWriter, journal_header
    from groundtune.session.scenario import builtin_scenario

    scenario = builtin_scenario("paper_baseline")
    with JournalWriter(tmp_path / "journal.jsonl", journal_header(scenario)):
        pass
    csv = tmp_path / EXAMPLE.name
    csv.write_text(EXAMPLE.read_text())
    status, out, _ = _run(capsys, "identify", "--json", str(csv))
    err = json.loads(out)["settings"]["text"]
    assert status == 0 and json.loads(out)["method"] == "equation_error"
    assert "journal" in err and "paper_baseline" in err, err


def test_text_output_names_the_estimates(capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = _run(capsys, "identify", "--band", "0.2", "2.0", str(EXAMPLE))
    assert status == 0
    assert out.startswith("identification: method ") and "band 0.2-2 Hz" in out.splitlines()[0]
    assert "tau =" in out and "M_alpha" in out and "zeta" in out and "poles" in out


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / f"bad{len(list(tmp_path.iterdir()))}.csv"
    path.write_text(text)
    return path


def _example_lines() -> list[str]:
    return EXAMPLE.read_text().splitlines()


def _bad_files(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    lines = _example_lines()
    header_at = next(i for i, ln in enumerate(lines) if ln.startswith("t,"))
    rows = lines[header_at + 1 :]
    no_q = [",".join(c for j, c in enumerate(ln.split(",")) if j != 2) for ln in lines[header_at:]]
    swapped = rows.copy()
    swapped[10], swapped[11] = swapped[11], swapped[10]
    nan_row = rows.copy()
    cells = nan_row[5].split(",")
    cells[1] = "nan"
    nan_row[5] = ",".join(cells)
    head = lines[: header_at + 1]
    return {
        "missing column": (_write(tmp_path, "\n".join(lines[:header_at] + no_q)), "missing"),
        "non-monotonic": (_write(tmp_path, "\n".join(head + swapped)), "increasing"),
        "nan": (_write(tmp_path, "\n".join(head + nan_row)), "NaN"),
        "too short": (_write(tmp_path, "\n".join(head + rows[:150])), "frequencies"),
        "not a number": (_write(tmp_path, "\n".join(head + ["x" + rows[0]])), "not a number"),
        "no airspeed": (_write(tmp_path, "\n".join(lines[header_at:])), "airspeed"),
    }


@pytest.mark.parametrize(
    "case", ["missing column", "non-monotonic", "nan", "too short", "not a number", "no airspeed"]
)
def test_bad_file_gives_one_error_line_and_status_2(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, fragment = _bad_files(tmp_path)[case]
    status, out, err = _run(capsys, "identify", str(path))
    assert status == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1 and fragment in err, err


def test_missing_file_is_an_error_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, _, err = _run(capsys, "identify", str(tmp_path / "nope.csv"))
    assert status == 2 and "cannot read" in err


def test_v0_option_overrides_the_file(tmp_path: Path) -> None:
    assert read_record(EXAMPLE).v0_m_s == pytest.approx(24.384)
    assert read_record(EXAMPLE, 30.0).v0_m_s == 30.0


def test_text_output_labels_every_band_as_two_sigma(capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = _run(capsys, "identify", str(EXAMPLE))
    got = json.loads(_run(capsys, "identify", "--json", str(EXAMPLE))[1])
    assert status == 0 and "+-" not in out
    lines = out.splitlines()
    assert lines[0].startswith("identification: method ")  # the settings used, then the report
    assert lines[2].startswith("tau = ") and "(2σ, estimated)" in lines[2]
    zeta = next(ln for ln in lines if ln.strip().startswith("zeta ="))
    # the printed band is 2σ: twice the JSON's standard error
    assert zeta.endswith("(2σ)") and f"± {2 * got['gamma_se'][0]:.4f}" in zeta


def _example_with(tmp_path: Path, column: str, scale: float) -> Path:
    lines = EXAMPLE.read_text().splitlines()
    body = [i for i, ln in enumerate(lines) if ln and not ln.startswith("#")]
    header = lines[body[0]].split(",")
    col = header.index(column)
    for i in body[1:]:
        cells = lines[i].split(",")
        cells[col] = repr(float(cells[col]) * scale)
        lines[i] = ",".join(cells)
    path = tmp_path / f"{column}_scaled.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize(("column", "scale", "likely"), [
    ("alpha", 180.0 / np.pi, "degrees"), ("q", 180.0 / np.pi, "deg/s"), ("az", 9.80665, "m/s^2"),
])
def test_a_column_in_the_wrong_unit_is_one_error_naming_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], column: str, scale: float,
        likely: str) -> None:
    path = _example_with(tmp_path, column, scale)
    status, out, err = _run(capsys, "identify", str(path))
    assert status == 2 and out == ""
    assert f"column {column} reaches" in err and likely in err and path.name in err, err
    assert len(err.strip().splitlines()) == 1


def test_a_header_only_file_names_the_file(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "header_only.csv"
    path.write_text("# v0_m_s = 24.384\nt,alpha,q,az,eta,delta\n")
    status, _, err = _run(capsys, "identify", str(path))
    assert status == 2 and "header_only.csv" in err and "at least 8 samples" in err, err
