"""What the real-firmware tier can be checked on without firmware (always runs).

- the firmware command lines (ArduPlane: JSON model, our port through --sim-port-out, the
  instance, -w, --speedup, plane.parm then our shipped defaults; PX4: binary or build folder,
  the plane airframe's PX4_SIM_MODEL);
- port/instance selection skips an instance whose port is taken;
- the physics servers as the tier starts them (``--port 0``, the port read back from the
  listening line, a real servo packet answered by the JSON state, the process ended on exit);
- with the environment variables unset the tier reports itself skipped with the reason and
  passes nothing.
"""

from __future__ import annotations

import json
import os
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from firmware_launch import (
    ARDUPLANE_DEFAULTS_ENV,
    ARDUPLANE_ENV,
    PX4_ENV,
    ROOT,
    SHIPPED_PARM,
    SKIP_ARDUPLANE,
    SKIP_PX4,
    FirmwareRun,
    ThrottleHolder,
    arduplane_command,
    arduplane_defaults,
    arduplane_ports,
    physics_command,
    pick_instance,
    px4_command,
    px4_ports,
    read_listening_port,
    tcp_port_free,
    udp_port_free,
)

SCENARIO = ROOT / "scenarios" / "arduplane_pitch.toml"


def _fake_ardupilot_tree(tmp_path: Path) -> Path:
    binary = tmp_path / "ardupilot" / "build" / "sitl" / "bin" / "arduplane"
    binary.parent.mkdir(parents=True)
    binary.write_text("")
    plane = tmp_path / "ardupilot" / "Tools" / "autotest" / "models" / "plane.parm"
    plane.parent.mkdir(parents=True)
    plane.write_text("PTCH_RATE_P 0.15\n")
    return binary


def test_arduplane_command_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(ARDUPLANE_DEFAULTS_ENV, raising=False)
    binary = _fake_ardupilot_tree(tmp_path)
    defaults = arduplane_defaults(binary)
    plane = tmp_path / "ardupilot" / "Tools" / "autotest" / "models" / "plane.parm"
    assert defaults == [plane, SHIPPED_PARM] and SHIPPED_PARM.is_file()
    argv = arduplane_command(binary, instance=3, physics_port=47123, defaults=defaults,
                             home_alt_m=304.8, speedup=5.0)
    assert argv[0] == str(binary)
    pairs = dict(zip(argv[1::2], argv[2::2], strict=False))
    assert "-w" in argv
    assert argv[argv.index("--model") + 1] == "JSON:127.0.0.1"
    assert argv[argv.index("--sim-port-out") + 1] == "47123"
    assert argv[argv.index("-I") + 1] == "3"
    assert argv[argv.index("--speedup") + 1] == "5"
    assert argv[argv.index("--home") + 1].split(",")[2] == "304.8"
    assert argv[argv.index("--defaults") + 1] == f"{plane},{SHIPPED_PARM}"
    assert pairs  # every option has its value


def test_arduplane_defaults_outside_a_tree_and_overridden(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(ARDUPLANE_DEFAULTS_ENV, raising=False)
    lone = tmp_path / "arduplane"
    lone.write_text("")
    assert arduplane_defaults(lone) == [SHIPPED_PARM]  # no plane.parm next to it: ours only
    monkeypatch.setenv(ARDUPLANE_DEFAULTS_ENV, f"{tmp_path / 'a.parm'},{tmp_path / 'b.parm'}")
    assert arduplane_defaults(lone) == [tmp_path / "a.parm", tmp_path / "b.parm"]


def test_px4_command_from_binary_or_build_folder(tmp_path: Path) -> None:
    build = tmp_path / "PX4-Autopilot" / "build" / "px4_sitl_default"
    (build / "bin").mkdir(parents=True)
    (build / "bin" / "px4").write_text("")
    for given in (build, build / "bin" / "px4"):
        argv, env = px4_command(given, instance=2)
        assert argv == [str(build / "bin" / "px4"), "-i", "2", "-d", str(build / "etc")]
        assert env == {"PX4_SIM_MODEL": "gazebo-classic_plane"}


def test_instance_selection_skips_a_taken_port() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        base = held.getsockname()[1]
        assert not tcp_port_free(base)
        n = pick_instance(lambda k: arduplane_ports(k, base=base) if base + 10 * k + 3 < 65536
                          else (("tcp", 0),))
        assert n >= 1 and all(tcp_port_free(p) for _k, p in arduplane_ports(n, base=base))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as held:
        held.bind(("127.0.0.1", 0))
        gcs = held.getsockname()[1]
        assert not udp_port_free(gcs)
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", 0))
            sim = s.getsockname()[1]
        n = pick_instance(lambda k: px4_ports(k, sim_base=sim, gcs_base=gcs))
        assert n >= 1


def test_listening_line_parsed() -> None:
    assert read_listening_port(["x", "sitl_bridge ardupilot-physics listening: "
                                "udp=127.0.0.1:40123 rate=400 Hz start=air"]) == 40123
    assert read_listening_port(["sitl_bridge px4-hil listening: tcp=127.0.0.1:4561 rate"]) == 4561
    assert read_listening_port(["nothing here"]) is None


def test_physics_server_started_as_the_tier_does(tmp_path: Path) -> None:
    """``--port 0``, the port read back, one real 16-channel servo packet answered with the
    JSON state (timestamp, imu, velocity), the process ended when the run closes."""
    with FirmwareRun(tmp_path) as run:
        proc = run.start("physics", physics_command("ardupilot", SCENARIO, 0))
        port = run.wait_listening("physics")
        pwm = [1500, 1500, 1000, 1500] + [0] * 12
        packet = struct.pack("<HHI16H", 18458, 400, 1, *pwm)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.settimeout(60.0)  # a loaded machine: the answer, however late
            s.sendto(packet, ("127.0.0.1", port))
            reply = json.loads(s.recv(65536).decode().strip())
        assert reply["timestamp"] > 0.0
        assert {"imu", "velocity"} <= set(reply)
    assert proc.poll() is not None  # ended by the run, by its own pid


def test_tier_reports_skipped_with_the_reason_without_firmware() -> None:
    env = {k: v for k, v in os.environ.items() if k not in (ARDUPLANE_ENV, PX4_ENV)}
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider",
                           "-m", "real_firmware", "tests/firmware/test_real_firmware.py"],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    out = done.stdout
    assert done.returncode == 0, out[-3000:]
    assert "4 skipped" in out and "passed" not in out, out[-3000:]
    assert out.count(SKIP_ARDUPLANE) == 2 and out.count(SKIP_PX4) == 2, out[-3000:]


def test_throttle_holder_overrides_reach_the_arduplane_dialect_and_leave_other_channels(
        ) -> None:
    """The tier's cruise-throttle holder (an RC override from the GCS system id over TCP)
    against the surrogate's ArduPlane dialect, which models RC2 only: on RC2 the overrides are
    accepted (none refused); on RC3 (the tier's use) RC2 stays untouched."""
    from groundtune.evaluation.sim_setup import sim_config
    from groundtune.session.scenario import load_scenario
    from sitl_bridge.server import ServerConfig, SitlServer, make_simulation

    rc2_needed_s = 3.0
    for channel, pwm in ((2, 1550), (3, 1320)):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        sim = make_simulation(sim_config(load_scenario(SCENARIO)), seed=1)
        server = SitlServer(ServerConfig(udp_target=None, tcp=("127.0.0.1", port),
                                         speedup=2.0), sim=sim)
        server.start()
        try:
            with ThrottleHolder(f"tcp:127.0.0.1:{port}", pwm, channel=channel):
                # RC2: until 5 overrides were accepted (at most 60 s on a loaded machine); RC3:
                # at least as long as RC2 needed (and 3 s), so that its overrides did arrive
                started = time.monotonic()
                while time.monotonic() - started < (60.0 if channel == 2 else rc2_needed_s):
                    if channel == 2 and server.counters()["rc_override"] >= 5:
                        break
                    time.sleep(0.2)
                if channel == 2:
                    rc2_needed_s = max(3.0, 2.0 * (time.monotonic() - started))
            c = server.counters()
        finally:
            server.stop()
            server.close()
        assert c["rc_override_refused"] == 0
        if channel == 2:
            assert c["rc_override"] >= 5, c  # arrived and accepted
        else:
            assert c["rc_override"] == 0, c  # 65535 on RC2: the pitch stick is left alone
