"""``groundtune report`` on the shipped example session: the figures and the page.

Known truth is the journal itself, read here as plain JSON (not through the report code): the
maneuvers whose estimates were accepted, their roles, the identified A matrices and the final
gains of the stop decision.
"""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from groundtune.cli import main
from groundtune.session.journal import read_journal
from groundtune.viz.report import FIGURE_FILES
from groundtune.viz.report_data import report_data
from groundtune.viz.splane import ROLE_COLORS

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "paper_session"
JOURNAL = EXAMPLE / "journal.jsonl"


def _raw_lines() -> list[dict[str, Any]]:
    return [json.loads(line) for line in JOURNAL.read_text(encoding="utf-8").splitlines()]


def _nd(value: Any) -> np.ndarray:
    return np.array(value["__nd__"], dtype=float)


def _truth() -> dict[str, Any]:
    """Accepted maneuvers (0-based index -> role, A) and final gains, from the raw JSON."""
    roles: dict[int, str] = {}
    accepted: dict[int, np.ndarray] = {}
    final = None
    for r in _raw_lines()[1:]:
        if r["kind"] != "event":
            continue
        kinds = [c["__type__"] for c in r["commands"]]
        for c in r["commands"]:
            d = c.get("decision", {})
            if d.get("__type__") == "ManeuverPlan":
                roles[d["index"]] = d["role"]
            elif d.get("__type__") == "Stop":
                final = d["gains"]
        ev = r["event"]
        if ev["__type__"] == "EstimateReady" and "Rejected" not in kinds:
            accepted[ev["maneuver"]] = _nd(ev["observation"]["model"]["a_matrix"])
    return {"roles": roles, "accepted": accepted, "final_gains": final}


def _pixels(path: Path) -> np.ndarray:
    from matplotlib.image import imread

    img = imread(path)
    return np.round(255 * img[..., :3]).astype(np.int64)


def _colors(px: np.ndarray) -> set[tuple[int, int, int]]:
    packed = np.unique((px[..., 0] << 16) | (px[..., 1] << 8) | px[..., 2])
    return {(int(c >> 16), int(c >> 8) & 255, int(c) & 255) for c in packed}


@pytest.fixture(scope="module")
def full_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report")
    assert main(["report", str(JOURNAL), "--out", str(out)]) == 0
    return out


def test_example_is_shipped_with_its_tlog() -> None:
    assert JOURNAL.is_file()
    assert (EXAMPLE / "flight.tlog").stat().st_size < 2_200_000


def test_report_data_matches_the_journal() -> None:
    truth = _truth()
    data = report_data(read_journal(JOURNAL), str(JOURNAL))
    assert [p.number for p in data.maneuvers] == [i + 1 for i in sorted(truth["accepted"])]
    assert {truth["roles"][p.number - 1] for p in data.maneuvers} == set(ROLE_COLORS)
    for p in data.maneuvers:
        assert p.role == truth["roles"][p.number - 1]
        want = np.sort_complex(np.linalg.eigvals(truth["accepted"][p.number - 1]))
        np.testing.assert_allclose(np.sort_complex(p.poles), want, rtol=1e-12)
    assert data.final_gains == pytest.approx(truth["final_gains"], rel=1e-12)
    assert any(not w.accepted for w in data.windows)  # the refused first try of maneuver 5


@pytest.mark.slow
def test_every_figure_is_written_and_not_blank(full_report: Path) -> None:
    for key, name in FIGURE_FILES.items():
        path = full_report / name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", key
        px = _pixels(path)
        height, width = px.shape[:2]
        assert width >= 600 and height >= 400, (key, width, height)
        non_white = np.any(px < 240, axis=-1).mean()
        assert non_white > 0.02, (key, non_white)
        assert len(_colors(px)) > 50, key


@pytest.mark.slow
def test_splane_shows_every_role_colour(full_report: Path) -> None:
    colors = _colors(_pixels(full_report / FIGURE_FILES["fig5"]))
    for role, rgb in ROLE_COLORS.items():
        assert tuple(rgb) in colors, role


@pytest.mark.slow
def test_html_embeds_and_links_every_figure_and_the_final_gains(full_report: Path) -> None:
    page = (full_report / "report.html").read_text(encoding="utf-8")
    for name in FIGURE_FILES.values():
        assert f"href='{name}'" in page
        match = re.search(rf"alt='{re.escape(name)}' src='data:image/png;base64,([^']+)'", page)
        assert match is not None, name
        assert base64.b64decode(match.group(1)) == (full_report / name).read_bytes()
    for gain in _truth()["final_gains"]:
        assert f"{gain:+.4f}" in page


@pytest.mark.slow
def test_without_a_tlog_fig4_is_skipped_with_a_note(tmp_path: Path) -> None:
    lines = JOURNAL.read_text(encoding="utf-8").splitlines(keepends=True)
    partial = tmp_path / "journal.jsonl"  # cut after maneuver 3's estimate: unfinished session
    cut = next(i for i, r in enumerate(_raw_lines())
               if r["kind"] == "event" and r["event"]["__type__"] == "EstimateReady"
               and r["event"]["maneuver"] == 2)
    partial.write_text("".join(lines[: cut + 1]), encoding="utf-8")
    out = tmp_path / "out"
    assert main(["report", str(partial), "--out", str(out)]) == 0
    assert not (out / FIGURE_FILES["fig4"]).exists()
    for key in ("fig5", "fig6", "fig7", "fig8"):
        assert (out / FIGURE_FILES[key]).stat().st_size > 10_000
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "Fig. 4 skipped: no tlog" in page
    assert "session did not finish" in page


@pytest.mark.parametrize("content", [None, "dir", b"\x89PNG\x00\xff", "not json\n{}\n", "",
                                     '{"seq": 0, "kind": "header", "data": {"format": "x/9"}}\n'])
def test_bad_journal_is_one_error_line_and_status_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str | bytes | None
) -> None:
    path = tmp_path / "journal.jsonl"
    if content == "dir":
        path.mkdir()
    elif isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content, encoding="utf-8")
    assert main(["report", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("groundtune: error: ")
    assert "journal" in err[0] or str(path) in err[0]
    assert not (tmp_path / "out" / "report.html").exists()


def test_journal_without_estimates_is_refused(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "journal.jsonl"
    path.write_text(JOURNAL.read_text(encoding="utf-8").splitlines()[0] + "\n", encoding="utf-8")
    assert main(["report", str(path)]) == 2
    assert "no accepted maneuver estimate" in capsys.readouterr().err


def _positions(path: Path) -> dict[str, list[np.ndarray]]:
    """Every Points2D row logged in an .rrd, read back with rerun's own reader, per entity."""
    from rerun.chunk import RrdReader

    rows: dict[str, list[np.ndarray]] = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if n.endswith(":positions")]
        for name in names:
            rows.setdefault(chunk.entity_path, []).extend(
                np.asarray(r, dtype=float) for r in batch.column(name).to_pylist()
                if r is not None)
    return rows


@pytest.mark.slow
def test_replay_rrd_logs_maneuvers_with_the_journal_roles(tmp_path: Path) -> None:
    """Replaying maneuvers 1 and 3 of the example: roles from the journal beside the tlog, and
    maneuver 1 identified exactly as in flight (same window, band and airspeed)."""
    truth = _truth()
    spans = [(r["event"]["maneuver"], r["event"]["start_s"], r["event"]["end_s"])
             for r in _raw_lines()[1:]
             if r["kind"] == "event" and r["event"]["__type__"] == "ManeuverWindowReady"]
    windows = [s for s in spans if s[0] in (0, 2)]
    args = ["replay", str(EXAMPLE / "flight.tlog"), "--band", "0.2", "2.0", "--v0", "24.384",
            "--json", "--rrd", str(tmp_path / "replay.rrd")]
    for _, t0, t1 in windows:
        args += ["--window", repr(t0), repr(t1)]
    assert main(args) == 0
    rows = _positions(tmp_path / "replay.rrd")
    role1, role3 = truth["roles"][0], truth["roles"][2]
    assert (role1, role3) == ("baseline", "perturbation")
    (m1,) = rows[f"/splane/{role1}/m01/poles"]
    (m3,) = rows[f"/splane/{role3}/m03/poles"]
    assert m3.shape == (2, 2)
    poles = np.linalg.eigvals(truth["accepted"][0])
    want = np.column_stack([poles.real, -poles.imag])
    np.testing.assert_allclose(m1[np.argsort(m1[:, 1])], want[np.argsort(want[:, 1])], atol=1e-4)
    assert len(rows["/splane/target/poles"][0]) == 2
    assert not any(path.startswith("/splane/update/") for path in rows)


def test_explicit_missing_tlog_is_an_error(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "none.tlog"
    assert main(["report", str(JOURNAL), "--tlog", str(missing), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(missing) in err[0]


def test_theta_falls_back_to_the_identification_notes(tmp_path: Path) -> None:
    """A journal whose observations carry no θ: the driver's notes supply it."""
    out, noted = [], {}
    for r in _raw_lines():
        if r["kind"] == "event" and r["event"]["__type__"] == "EstimateReady":
            r["event"]["observation"]["theta"] = None
            r["event"]["observation"]["theta_cov"] = None
        if r["kind"] == "note" and r["what"] == "identification":
            noted[r["data"]["maneuver"]] = r["data"]["theta"]
        out.append(json.dumps(r))
    path = tmp_path / "journal.jsonl"
    path.write_text("\n".join(out) + "\n", encoding="utf-8")
    data = report_data(read_journal(path), str(path))
    assert data.theta_names[0] == "L_alpha"
    for p in data.maneuvers:
        np.testing.assert_array_equal(p.theta, noted[p.number - 1])
        assert np.all(np.isfinite(p.theta_sigmas))
