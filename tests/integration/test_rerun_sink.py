"""The Rerun sink: log a short synthetic session headless, read the .rrd back with rerun's reader.

The session is made of known second-order systems (ζ, ωn), so the expected pole positions,
the threshold region and the counts per maneuver and role are known without the sink's code.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from groundtune.core.excitation import ExcitationSpec, generate
from groundtune.core.identify import Identification, identify
from groundtune.core.loes import THETA_NAMES as CORE_THETA_NAMES
from groundtune.core.loes_sim import simulate_loes
from groundtune.core.metrics import metric_names
from groundtune.core.record import ShortPeriodRecord

os.environ.setdefault("RERUN_ANALYTICS", "0")

ZETA_D, OMEGA_D, THRESHOLD = 0.7, 5.0, 0.02
OPEN_LOOP = (0.80, 7.3)
# (index, role, zeta, omega_n): baseline, one perturbation per gain, two updates
SESSION = [
    (1, "baseline", 0.80, 7.30),
    (2, "perturbation", 0.78, 7.10),
    (3, "perturbation", 0.83, 6.60),
    (4, "update", 0.72, 5.40),
    (5, "update", 0.70, 5.02),
]
THETA_NAMES = ("L_alpha", "L_q", "L_eta", "M_alpha", "M_q", "M_eta")
N_SAMPLES, DT = 200, 0.02


def _poles(zeta: float, omega_n: float) -> np.ndarray:
    """Textbook under-damped pair -ζωn ± jωn√(1-ζ²) [rad/s], upper first."""
    wd = omega_n * np.sqrt(1.0 - zeta**2)
    return np.array([complex(-zeta * omega_n, wd), complex(-zeta * omega_n, -wd)])


@functools.cache
def _real_identification() -> Identification:
    """One genuine Identification (LOES simulator + core.identify) to copy the shape from."""
    theta = np.array([-1.5, 1.0, -0.1, -45.0, -6.0, -60.0])
    excitation = generate(ExcitationSpec("sweep", float(np.deg2rad(2.0)), 6.0), DT)
    return identify(simulate_loes(theta, 0.049, excitation))


def _identification(zeta: float, omega_n: float) -> Identification:
    """The real dataclasses with made-up, known values: poles of (ζ, ωn), R, θ and τ."""
    base = _real_identification()
    theta = np.array([-1.5, 1.0, -0.1, -50.0, -8.0, -60.0])
    loes = dataclasses.replace(
        base.loes, theta=theta, cov=np.diag((0.05 * theta) ** 2), poles=_poles(zeta, omega_n)
    )
    gamma = np.array([zeta, omega_n])
    metrics = dataclasses.replace(
        base.metrics,
        names=("zeta", "omega_n_rad_s"),
        values=gamma,
        cov=np.diag([0.02**2, 0.1**2]),
    )
    delay = dataclasses.replace(base.delay, tau_s=0.049, se_s=0.001)
    return dataclasses.replace(base, delay=delay, loes=loes, metrics=metrics)


def _record(index: int) -> ShortPeriodRecord:
    t = 20.0 * index + DT * np.arange(N_SAMPLES)
    u = 0.02 * np.sin(2 * np.pi * 1.0 * t)
    return ShortPeriodRecord(
        t_s=t,
        alpha_rad=0.04 + 0.5 * u,
        q_rad_s=2.0 * u,
        az_g=-1.0 + 3 * u,
        eta_rad=u,
        delta_rad=0.9 * u,
        v0_m_s=24.4,
    )


# --- logging and reading back ----------------------------------------------------------------
@pytest.fixture(scope="module")
def rrd_chunks(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[Any]]:
    """Log the session to an .rrd, read it back: entity path -> list of record batches."""
    from groundtune.viz.rerun_sink import RerunSink

    path = tmp_path_factory.mktemp("rrd") / "session.rrd"
    sink = RerunSink()
    sink.open("groundtune_test", rrd_path=path)
    sink.log_open_loop(_poles(*OPEN_LOOP))
    sink.log_targets(ZETA_D, OMEGA_D, THRESHOLD)
    for index, role, zeta, omega_n in SESSION:
        sink.log_gains(index, ["k_alpha", "k_q"], [0.01 * index, 0.04], [0.005, 0.002])
        ident = _identification(zeta, omega_n)
        sink.log_live_estimate(20.0 * index + 2.0, ident)
        sink.log_maneuver(index, role, _record(index), ident)
    sink.close()
    _check_cli_verifies(path)
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    assert [s.application_id for s in reader.recordings()] == ["groundtune_test"]
    assert len(reader.blueprints()) == 1
    chunks: dict[str, list[Any]] = defaultdict(list)
    for chunk in reader.stream():
        chunks[chunk.entity_path].append(chunk.to_record_batch())
    return chunks


def _check_cli_verifies(path: Path) -> None:
    rerun_cli = Path(sys.executable).with_name("rerun")
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    done = subprocess.run(
        [str(rerun_cli), "rrd", "verify", str(path)],
        env=env,
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert done.returncode == 0, done.stderr


def _positions(batches: list[Any]) -> list[np.ndarray]:
    """Every logged row of Points2D/LineStrips2D positions, as (n, 2) arrays."""
    rows: list[np.ndarray] = []
    for batch in batches:
        name = next(n for n in batch.schema.names if n.endswith((":positions", ":strips")))
        rows += [
            np.asarray(r, dtype=float) for r in batch.column(name).to_pylist() if r is not None
        ]
    return rows


def _strips(batches: list[Any]) -> list[list[np.ndarray]]:
    rows: list[list[np.ndarray]] = []
    for batch in batches:
        col = batch.column(next(n for n in batch.schema.names if n.endswith(":strips")))
        rows += [[np.asarray(s, dtype=float) for s in r] for r in col.to_pylist() if r is not None]
    return rows


def test_pole_points_per_maneuver_and_role(rrd_chunks: dict[str, list[Any]]) -> None:
    maneuver_paths = {
        p
        for p in rrd_chunks
        if p.endswith("/poles") and "/splane/" in p and not p.startswith("/splane/target")
    }
    expected = {f"/splane/{role}/m{index:02d}/poles" for index, role, _, _ in SESSION}
    assert maneuver_paths == expected
    per_role: dict[str, int] = defaultdict(int)
    for index, role, zeta, omega_n in SESSION:
        (row,) = _positions(rrd_chunks[f"/splane/{role}/m{index:02d}/poles"])
        assert row.shape == (2, 2)
        per_role[role] += row.shape[0]
        truth = _poles(zeta, omega_n)  # view coordinates are [Re, -Im] (2-D view: y down)
        np.testing.assert_allclose(row, np.column_stack([truth.real, -truth.imag]), atol=1e-5)
    assert dict(per_role) == {"baseline": 2, "perturbation": 4, "update": 4}


def test_static_scene(rrd_chunks: dict[str, list[Any]]) -> None:
    (ol,) = _positions(rrd_chunks["/splane/open_loop"])
    truth = _poles(*OPEN_LOOP)
    np.testing.assert_allclose(ol, np.column_stack([truth.real, -truth.imag]), atol=1e-5)
    (target,) = _positions(rrd_chunks["/splane/target/poles"])
    assert target.shape == (2, 2)
    # top of the screen (y < 0) must hold the pole with positive imaginary part
    assert target[:, 1].min() == pytest.approx(-OMEGA_D * np.sqrt(1 - ZETA_D**2), rel=1e-5)


def test_threshold_region_is_within_two_percent(rrd_chunks: dict[str, list[Any]]) -> None:
    (strips,) = _strips(rrd_chunks["/splane/target/threshold"])
    points = np.vstack(strips)
    s = points[:, 0] - 1j * points[:, 1]
    omega_n, zeta = np.abs(s), -s.real / np.abs(s)
    assert np.all(np.abs(omega_n / OMEGA_D - 1) <= THRESHOLD + 1e-5)
    assert np.all(np.abs(zeta / ZETA_D - 1) <= THRESHOLD + 1e-5)
    assert np.ptp(omega_n) == pytest.approx(2 * THRESHOLD * OMEGA_D, rel=1e-3)  # fills the band


def test_sigma_contours_surround_their_poles(rrd_chunks: dict[str, list[Any]]) -> None:
    for index, role, zeta, omega_n in SESSION:
        (contours,) = _strips(rrd_chunks[f"/splane/{role}/m{index:02d}/sigma2"])
        assert len(contours) == 2
        for contour, pole in zip(contours, _poles(zeta, omega_n), strict=True):
            x, y = pole.real, -pole.imag
            assert contour[:, 0].min() < x < contour[:, 0].max()
            assert contour[:, 1].min() < y < contour[:, 1].max()
            s = contour[:, 0] - 1j * contour[:, 1]  # on the 2σ ellipse: |ωn - ωn0| <= 2σ = 0.2
            assert np.all(np.abs(np.abs(s) - omega_n) <= 0.2 + 1e-4)


def test_nominal_path_joins_baseline_and_updates(rrd_chunks: dict[str, list[Any]]) -> None:
    last = _strips(rrd_chunks["/splane/nominal_path"])[-1]
    nominal = [(z, w) for _, role, z, w in SESSION if role != "perturbation"]
    upper = np.array([_poles(z, w)[0] for z, w in nominal])
    assert len(last) == 2
    np.testing.assert_allclose(last[0], np.column_stack([upper.real, -upper.imag]), atol=1e-5)


def test_time_series_estimates_and_gains(rrd_chunks: dict[str, list[Any]]) -> None:
    for index, _, _, _ in SESSION:
        for signal in ("alpha_deg", "q_deg_s", "az_g", "eta_deg", "delta_deg"):
            batches = rrd_chunks[f"/timeseries/{signal}/m{index:02d}"]
            assert sum(b.num_rows for b in batches if "vehicle_time" in b.schema.names) == N_SAMPLES
    for name in (*(f"theta/{n}" for n in THETA_NAMES), "delay/tau_ms"):
        rows = _scalar_rows(rrd_chunks[f"/estimates/{name}"])
        assert len(rows) == len(SESSION) and all(len(r) == 3 for r in rows)
    tau = _scalar_rows(rrd_chunks["/estimates/delay/tau_ms"])[0]
    np.testing.assert_allclose(tau, [49.0, 47.0, 51.0], atol=1e-9)  # ms, ±2σ with σ = 1 ms
    zeta_rows = _scalar_rows(rrd_chunks["/metrics/zeta/estimate"])
    np.testing.assert_allclose([r[0] for r in zeta_rows], [z for _, _, z, _ in SESSION])
    wn_target = _scalar_rows(rrd_chunks["/metrics/omega_n_rad_s/target"])
    assert len(wn_target) >= len(SESSION)
    np.testing.assert_allclose(wn_target[-1], [OMEGA_D, 0.98 * OMEGA_D, 1.02 * OMEGA_D])
    kq = _scalar_rows(rrd_chunks["/gains/k_q"])
    np.testing.assert_allclose(kq, [[0.04, 0.036, 0.044]] * len(SESSION))


def test_live_estimates(rrd_chunks: dict[str, list[Any]]) -> None:
    live = _positions(rrd_chunks["/splane/live"])
    assert len(live) == len(SESSION) and all(row.shape == (2, 2) for row in live)
    zeta_live = _scalar_rows(rrd_chunks["/metrics/zeta/live"])
    np.testing.assert_allclose([r[0] for r in zeta_live], [z for _, _, z, _ in SESSION])


def _scalar_rows(batches: list[Any]) -> list[list[float]]:
    rows: list[list[float]] = []
    for batch in batches:
        if "Scalars:scalars" in batch.schema.names:
            rows += [r for r in batch.column("Scalars:scalars").to_pylist() if r is not None]
    return rows


def test_sink_rejects_unknown_role_and_use_before_open() -> None:
    from groundtune.errors import GroundtuneError
    from groundtune.viz.rerun_sink import RerunSink

    sink = RerunSink()
    with pytest.raises(GroundtuneError, match="not open"):
        sink.log_open_loop(_poles(*OPEN_LOOP))
    sink.open("groundtune_test_disabled")  # no sink asked for: disabled, nothing written
    with pytest.raises(ValueError, match="'landing'.*baseline, perturbation, update"):
        sink.log_maneuver(1, "landing", _record(1), _identification(0.7, 5.0))
    sink.close()


def test_importing_groundtune_does_not_load_rerun() -> None:
    code = (
        "import sys, groundtune, groundtune.viz, groundtune.viz.rerun_sink; "
        "sys.exit(int('rerun' in sys.modules))"
    )
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0


def test_pole_metric_set_contour_is_the_ellipse_itself() -> None:
    from groundtune.viz.rerun_entities import pole_contours as _pole_contours

    names = ("pole_real_rad_s", "pole_imag_rad_s")
    up, low = _pole_contours(names, np.array([-3.0, 4.0]), np.diag([0.1**2, 0.3**2]))
    # [Re, -Im] view coordinates: upper pole drawn at y = -4, half-widths 2σ = 0.2 and 0.6
    np.testing.assert_allclose([up[:, 0].min(), up[:, 0].max()], [-3.2, -2.8], atol=1e-2)
    np.testing.assert_allclose([up[:, 1].min(), up[:, 1].max()], [-4.6, -3.4], atol=1e-2)
    np.testing.assert_allclose(low[:, 1], -up[:, 1])
    assert _pole_contours(("settling_time_s", "overshoot"), np.ones(2), np.eye(2)) == []


def test_real_identification_is_logged(tmp_path: Path) -> None:
    """A maneuver of the LOES simulator, identified by core.identify, goes through the sink."""
    from rerun.chunk import RrdReader

    from groundtune.viz.rerun_sink import RerunSink, SinkLayout

    assert SinkLayout().theta_names == CORE_THETA_NAMES  # the blueprint has a view for each
    assert SinkLayout().metric_names == metric_names("zeta_wn")
    ident = _real_identification()
    path = tmp_path / "real.rrd"
    sink = RerunSink()
    sink.open("groundtune_test_real", rrd_path=path)
    sink.log_maneuver(1, "baseline", _record(1), ident)
    sink.close()
    chunks: dict[str, list[Any]] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        chunks[chunk.entity_path].append(chunk.to_record_batch())
    (row,) = _positions(chunks["/splane/baseline/m01/poles"])
    poles = np.asarray(ident.loes.poles)
    np.testing.assert_allclose(row, np.column_stack([poles.real, -poles.imag]), atol=1e-4)
    assert {f"/estimates/theta/{n}" for n in CORE_THETA_NAMES} <= set(chunks)
    assert len(_strips(chunks["/splane/baseline/m01/sigma2"])[0]) == 2


@pytest.mark.integration
def test_serve_web_binds_localhost_and_serves_the_viewer() -> None:
    import socket
    import urllib.request

    from groundtune.viz.rerun_sink import RerunSink

    def free_port() -> int:
        with socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            return int(sock.getsockname()[1])

    grpc_port, web_port = free_port(), free_port()
    with RerunSink() as sink:
        sink.open("groundtune_test_web", serve_web=True, grpc_port=grpc_port, web_port=web_port)
        sink.log_open_loop(_poles(*OPEN_LOOP))
        assert sink.web_url == (
            f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc_port}%2Fproxy"
        )
        with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=10) as reply:
            assert reply.status == 200 and b"<html" in reply.read().lower()
        listeners = _tcp_listeners()
        assert listeners[grpc_port] == {"127.0.0.1"} and listeners[web_port] == {"127.0.0.1"}
        server = sink._server
    assert server is not None and server.poll() is not None  # stopped by close() ...
    deadline = time.monotonic() + 5.0  # ... with the real server behind the venv's wrapper
    while {grpc_port, web_port} & set(_tcp_listeners()) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not {grpc_port, web_port} & set(_tcp_listeners())


def _tcp_listeners() -> dict[int, set[str]]:
    """Listening TCP sockets from /proc/net/tcp{,6}: port -> local addresses (hex for IPv6)."""
    found: dict[int, set[str]] = defaultdict(set)
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            if state != "0A":  # LISTEN
                continue
            addr, port = local.split(":")
            ip = ".".join(str(b) for b in bytes.fromhex(addr)[::-1]) if len(addr) == 8 else addr
            found[int(port, 16)].add(ip)
    return found
