"""Firmware physics servers: lock-step rate against their fake firmware, beside the plain SITL.

All in one run (absolute times on shared machines are noisy), each case flying the same number
of physics seconds from trim:

- ``ardupilot_json_lockstep``: ``python -m sitl_bridge ardupilot-physics`` in its own process
  (as with real firmware), the fake ArduPlane (tests/integration/fake_ardupilot.py) in this one,
  one servo packet per 2.5 ms physics step (400 frames per second of physics time) over
  loopback UDP, each answered before the next is sent;
- ``px4_hil_lockstep``: ``python -m sitl_bridge px4-hil --start air`` in its own process, the
  lean fake PX4 (tests/integration/fake_px4.py ``LeanFakePx4``: its own MAVLink 2 framing, as
  cheap as a compiled firmware's) in this one, HIL_SENSOR / HIL_ACTUATOR_CONTROLS per 4 ms
  step (250 Hz) plus HIL_GPS at 10 Hz, over loopback TCP;
- ``px4_hil_lockstep_pymavlink_client``: the same against the protocol tests' fake PX4
  (pymavlink parsing and packing: the client's own cost then dominates);
- ``ardupilot_session_only`` / ``px4_session_only``: the servers' protocol sessions fed in
  process without sockets or a client (the servers' own cost per frame);
- ``sitl_simulation``: ``sitl_bridge.sim.Simulation.advance`` (the in-process SITL: airframe,
  SAS, actuator, sensors; RK4 at 400 Hz).

Figures are × real time (physics seconds per wall second), the median of ``--repeats``
interleaved runs, with the 1-minute load average before and after: the lock-step cases wait
for two process wake-ups per frame, so they drop when the machine is loaded. Prints one JSON
object, then a table. Never asserts anything.
Usage: ``python bench/firmware_physics.py [--seconds S] [--repeats N]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "integration"))
os.environ.setdefault("MAVLINK20", "1")

from fake_ardupilot import FakeArduPilot, neutral_pwm, servo_packet  # noqa: E402
from fake_px4 import FakePx4, LeanFakePx4, controls  # noqa: E402

from sitl_bridge.config import SimConfig  # noqa: E402
from sitl_bridge.firmware.airframe_driver import (  # noqa: E402
    PX4_MIN_NOISE,
    AirframeDriver,
    DriverOptions,
    SurfaceCommand,
)
from sitl_bridge.firmware.ardupilot_json import ArduPilotSession, ServoMap  # noqa: E402
from sitl_bridge.firmware.ardupilot_server import load_parm  # noqa: E402
from sitl_bridge.firmware.px4_hil import Px4HilSession  # noqa: E402
from sitl_bridge.model._jit import HAVE_NUMBA  # noqa: E402
from sitl_bridge.sim import Simulation  # noqa: E402

TRIM_THROTTLE_PWM = 1315
TRIM_THROTTLE = 0.31546


def _start(args: list[str], marker: str) -> tuple[subprocess.Popen[str], int]:
    env = {**os.environ, "MAVLINK20": "1", "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "sitl_bridge", *args, "--port", "0"],
                            stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    return proc, int(line.split(marker)[1].split()[0])


def _stop(proc: subprocess.Popen[str]) -> None:
    proc.terminate()
    try:
        proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()


def ardupilot_lockstep(seconds: float) -> float:
    """Physics seconds per wall second, server process against the fake ArduPlane."""
    proc, port = _start(["ardupilot-physics"], "udp=127.0.0.1:")
    try:
        fw = FakeArduPilot(("127.0.0.1", port))
        pwm = neutral_pwm(throttle=TRIM_THROTTLE_PWM)
        fw.fly(400, pwm)  # warm-up (compilation, first packets)
        frames = int(seconds * 400)
        t0 = time.perf_counter()
        fw.fly(frames, pwm)
        wall = time.perf_counter() - t0
        fw.close()
    finally:
        _stop(proc)
    return frames / 400.0 / wall


def px4_lockstep(seconds: float, lean: bool = False) -> float:
    """Physics seconds per wall second, HIL server process against the fake PX4."""
    proc, port = _start(["px4-hil", "--start", "air", "--boot-speedup", "0.01"],
                        "tcp=127.0.0.1:")
    try:
        px4: FakePx4 | LeanFakePx4 = (LeanFakePx4(("127.0.0.1", port)) if lean
                                      else FakePx4(("127.0.0.1", port)))
        if isinstance(px4, FakePx4):
            px4.keep = False
        ctrl = controls(throttle=TRIM_THROTTLE)
        px4.fly(250, ctrl, armed=True)
        steps = int(seconds * 250)
        t0 = time.perf_counter()
        px4.fly(steps, ctrl, armed=True)
        wall = time.perf_counter() - t0
        px4.close()
    finally:
        _stop(proc)
    return steps / 250.0 / wall


def ardupilot_session_only(seconds: float) -> float:
    """The JSON session's own rate: packets decoded, stepped, encoded, no sockets."""
    params, _ = load_parm(None)
    session = ArduPilotSession(AirframeDriver(SimConfig(), DriverOptions(step_s=0.0025)),
                               ServoMap.from_params(params))
    frames = int(seconds * 400)
    packets = [servo_packet(i, neutral_pwm(throttle=TRIM_THROTTLE_PWM)) for i in range(frames)]
    t0 = time.perf_counter()
    for p in packets:
        session.handle(p)
    return seconds / (time.perf_counter() - t0)


def px4_session_only(seconds: float) -> float:
    """The HIL session's own rate: answers decoded, stepped, sensors encoded, no sockets."""
    from pymavlink.dialects.v20 import common as mavlink

    driver = AirframeDriver(SimConfig(), DriverOptions(step_s=0.004, noise=PX4_MIN_NOISE))
    session = Px4HilSession(driver)
    session.start()
    mav = mavlink.MAVLink(None)
    steps = int(seconds * 250)
    payloads = [mav.hil_actuator_controls_encode((i + 1) * 4000, controls(throttle=TRIM_THROTTLE),
                                                 129, 1).pack(mav)[10:-2] for i in range(steps)]
    t0 = time.perf_counter()
    for p in payloads:
        session.on_message(93, p)
    return seconds / (time.perf_counter() - t0)


def simulation(seconds: float) -> float:
    """The in-process SITL (sitl_bridge.sim) from trim."""
    sim = Simulation(SimConfig(), seed=1)
    t0 = time.perf_counter()
    sim.advance(seconds)
    return seconds / (time.perf_counter() - t0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0,
                        help="physics seconds per case and repeat (default 10)")
    parser.add_argument("--repeats", type=int, default=3,
                        help="interleaved repeats of every case; the median is reported")
    args = parser.parse_args()
    Simulation().advance(0.1)  # tables, trim and compilation outside the timing
    AirframeDriver().step(SurfaceCommand(0.0))
    s = args.seconds
    cases = {
        "ardupilot_json_lockstep": lambda: ardupilot_lockstep(s),
        "px4_hil_lockstep": lambda: px4_lockstep(s, lean=True),
        "px4_hil_lockstep_pymavlink_client": lambda: px4_lockstep(s),
        "ardupilot_session_only": lambda: ardupilot_session_only(s),
        "px4_session_only": lambda: px4_session_only(s),
        "sitl_simulation": lambda: simulation(s),
    }
    load_before = os.getloadavg()[0]
    runs: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.repeats):  # interleaved: a load change hits every case alike
        for name, case in cases.items():
            runs[name].append(case())
    results = {name: statistics.median(v) for name, v in runs.items()}
    report = {"real_time_factor": results, "all_runs": runs, "physics_s_per_case": s,
              "repeats": args.repeats, "ardupilot_frames_per_physics_s": 400,
              "px4_steps_per_physics_s": 250, "target_real_time_factor": 20.0,
              "compiled_path": HAVE_NUMBA, "cpu_count": os.cpu_count(),
              "load_average_1min": [load_before, os.getloadavg()[0]]}
    print(json.dumps(report, indent=2))
    print(f"{'case (median of ' + str(args.repeats) + ')':36s} {'x real time':>12s} "
          f"{'min':>8s} {'max':>8s}")
    for name, rtf in results.items():
        print(f"{name:36s} {rtf:12.1f} {min(runs[name]):8.1f} {max(runs[name]):8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
