"""The fault matrix's harness: a SITL vehicle behind a fault relay, and a live driver that
switches the fault on at a session's phase (used by ``bench/faults.py``, which judges the cells).

:class:`FaultDriver` is the real :class:`groundtune.session.app.LiveDriver` with hooks that
watch the session's phase, the vehicle's true gains (read from the simulation, not from the
link) and what the session believes it flies. :class:`_Fleet` holds the vehicle and restarts it
for the ``restart`` fault; :class:`_Counted` counts what the connection sent, for the tlog check.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from groundtune.evaluation.sim_setup import sim_config
from groundtune.link.connection import Connection
from groundtune.link.params_io import ParamIO
from groundtune.link.profiles import load_profile
from groundtune.link.telemetry import Telemetry
from groundtune.protocol import session as ses
from groundtune.session.app import LINK_TIMEOUT_S, PARAM_TRIES, LiveDriver
from groundtune.session.journal import JournalWriter, journal_header
from groundtune.session.scenario import Scenario
from groundtune.testing.relay import FaultRelay, Faults
from sitl_bridge.server import ServerConfig, SitlServer, make_simulation

PRE_SESSION: dict[str, float] = {"SAS_KALPHA": -0.02, "SAS_KQ": 0.01}
FAULTS: dict[str, Faults] = {
    "none": Faults(),
    "drop20": Faults(drop=0.2),
    "delay": Faults(delay_s=(0.05, 0.3)),
    "duplicate": Faults(duplicate=0.5),
    "reorder": Faults(reorder=0.3, reorder_s=0.15),
    "corrupt": Faults(corrupt=0.1),
    "cut": Faults(drop=1.0),
    "restart": Faults(),  # the vehicle restarts: a new SITL, parameters from its file
}
# How long each fault lasts [s wall]: about one maneuver window (26 s of vehicle time, a sign
# pair) at the default 10x for the packet faults; a cut longer than the 5-s link timeout: a link
# loss (a shorter radio dropout is flown through: bench/radio_loss.py).
FAULT_S: dict[str, float] = {"none": 2.6, "drop20": 2.6, "delay": 2.6, "duplicate": 2.6,
                             "reorder": 2.6, "corrupt": 2.6, "cut": 8.0, "restart": 0.0}
PHASES = ("before_maneuver", "during_maneuver", "during_write", "during_revert")

_GAIN_ATOL = 1e-6  # float32 parameter storage


@dataclass(frozen=True)
class CellSpec:
    """One cell of the matrix.

    Attributes
    ----------
    fault, phase : keys of :data:`FAULTS` and :data:`PHASES`.
    at_maneuver : maneuver index (0-based) whose phase triggers the fault.
    fault_s : how long the fault lasts [s wall] (None: :data:`FAULT_S`).
    speedup : SITL clock [vehicle s per wall s]. seed : SITL noise and relay seed.
    stop_after : harness stop after this many estimates past the fault (None: run to the end).
    max_wall_s : harness stop after this long [s wall], whatever happens.
    """

    fault: str
    phase: str
    at_maneuver: int = 1
    fault_s: float | None = None
    speedup: float = 10.0
    seed: int = 5
    stop_after: int | None = None
    max_wall_s: float = 240.0




@dataclass
class _Watch:
    """The harness's view of one session (shared with the relay timer thread)."""

    spec: CellSpec
    relay: FaultRelay
    fault_on_at: float | None = None
    fault_off: bool = False
    estimates_after: int = 0
    events_fed: int = 0
    harness_stop: str = ""
    out_of_bounds: list[str] = field(default_factory=list)
    wrong_gains: list[str] = field(default_factory=list)
    mismatch: dict[int, str] = field(default_factory=dict)  # maneuver -> what was flown
    fleet: _Fleet | None = None

    def fault_on(self) -> None:
        if self.fault_on_at is not None:
            return
        self.fault_on_at = time.monotonic()
        if self.spec.fault == "restart" and self.fleet is not None:
            self.fleet.restart()
        f = FAULTS[self.spec.fault]
        self.relay.faults["up"] = self.relay.faults["down"] = f
        length = self.spec.fault_s if self.spec.fault_s is not None else FAULT_S[self.spec.fault]
        timer = threading.Timer(length, self._off)
        timer.daemon = True
        timer.start()

    def _off(self) -> None:
        self.relay.faults["up"] = self.relay.faults["down"] = Faults()
        self.fault_off = True


class FaultDriver(LiveDriver):
    """A :class:`LiveDriver` that switches the relay's fault on at the cell's phase."""

    watch: _Watch
    fleet: _Fleet
    limits: dict[str, tuple[float, float]]

    def feed(self, event: ses.Event) -> None:
        if not isinstance(event, ses.Tick):
            self.watch.events_fed += 1
        super().feed(event)
        w, plan = self.watch, self.session.plan
        if isinstance(event, ses.EstimateReady) and w.fault_off:
            w.estimates_after += 1
        if isinstance(event, ses.EstimateReady) and event.maneuver in w.mismatch:
            w.wrong_gains.append(w.mismatch[event.maneuver])  # and its data was used
        at_phase = plan is not None and plan.index == w.spec.at_maneuver
        if at_phase and self.session.state is ses.State.SETTLING:
            if w.spec.phase == "before_maneuver":
                w.fault_on()
            elif w.spec.phase == "during_revert" and not w.harness_stop:
                self._harness_stop("abort to exercise the revert")

    def _execute(self, cmd: ses.Command) -> None:
        w = self.watch
        if isinstance(cmd, ses.WriteGains) and w.spec.phase == "during_write" \
                and cmd.maneuver == w.spec.at_maneuver:
            w.fault_on()
        if isinstance(cmd, ses.RevertGains) and w.spec.phase == "during_revert":
            w.fault_on()
        if isinstance(cmd, ses.StartExcitation):
            w.mismatch.pop(cmd.maneuver, None)  # flown again
        super()._execute(cmd)
        if isinstance(cmd, ses.StartExcitation) and w.spec.phase == "during_maneuver" \
                and cmd.maneuver == w.spec.at_maneuver:
            w.fault_on()

    def _turn(self) -> None:
        super()._turn()
        self._watch_gains()
        w = self.watch
        if self._outcome is not None or w.harness_stop:
            return
        if w.spec.stop_after is not None and w.estimates_after >= w.spec.stop_after:
            self._harness_stop(f"{w.estimates_after} estimate(s) after the fault")
        elif time.monotonic() - self._t_start > w.spec.max_wall_s:
            self._harness_stop(f"wall-time limit {w.spec.max_wall_s:g} s")

    def _harness_stop(self, why: str) -> None:
        self.watch.harness_stop = why
        self.feed(ses.OperatorAbort(self.now(), f"fault matrix harness: {why}"))

    def _watch_gains(self) -> None:
        truth = _truth(self.fleet.server)
        for name, value in truth.items():
            lo, hi = self.limits[name]
            inside = lo - _GAIN_ATOL <= value <= hi + _GAIN_ATOL
            if not inside and abs(value - PRE_SESSION[name]) > _GAIN_ATOL:
                self.watch.out_of_bounds.append(f"{name} = {value!r} on the vehicle")
        plan = self.session.plan
        if self.session.state is ses.State.EXCITING and plan is not None:
            believed = dict(self.session._vehicle)  # what the session thinks it flies
            if any(abs(truth[n] - believed[n]) > _GAIN_ATOL for n in truth):
                self.watch.mismatch.setdefault(
                    plan.index, f"maneuver {plan.index + 1} flown with {truth}, the session "
                    f"believes {believed}, and its estimate was used")

    _t_start: float = 0.0


# -- one cell ---------------------------------------------------------------------------------
def _vehicle(target: tuple[str, int], tmp: Path, scenario: Scenario, spec: CellSpec
             ) -> SitlServer:
    params = tmp / "vehicle.params"
    params.write_text("".join(f"{k},{v}\n" for k, v in PRE_SESSION.items()))
    sim = make_simulation(sim_config(scenario), seed=spec.seed)
    server = SitlServer(ServerConfig(udp_target=target, speedup=spec.speedup, seed=spec.seed,
                                     params_file=params), sim=sim)
    server.start()
    return server


class _Fleet:
    """The vehicle of a cell: one SITL server behind the relay, restartable."""

    def __init__(self, relay: FaultRelay, run: Path, scenario: Scenario, spec: CellSpec) -> None:
        self.relay, self.run, self.scenario, self.spec = relay, run, scenario, spec
        self.server = _vehicle(relay.address, run, scenario, spec)
        self.restarts = 0
        relay.target = self.server.udp_address  # type: ignore[assignment]

    def restart(self) -> None:
        """Stop the vehicle and start a fresh one (parameters from its file, clock from 0)."""
        self.close()
        self.restarts += 1
        self.server = _vehicle(self.relay.address, self.run, self.scenario, self.spec)
        self.relay.target = self.server.udp_address  # type: ignore[assignment]

    def close(self) -> None:
        self.server.stop()
        self.server.close()


def _truth(server: SitlServer) -> dict[str, float]:
    k_alpha, k_q = server.sim.gains
    return {"SAS_KALPHA": float(k_alpha), "SAS_KQ": float(k_q)}


class _Counted:
    """Counts the messages the connection sends, and the undecodable ones it received.

    A corrupted message id makes pymavlink deliver an ``UNKNOWN_<id>`` message (its CRC
    cannot be checked); the tlog keeps its bytes and the reader skips and counts it.
    """

    def __init__(self, conn: Connection) -> None:
        self.sent = 0
        self.unknown_in = 0
        conn.add_listener(self._on_message)
        self._inner = conn.master.mav.send_callback
        self._args = tuple(conn.master.mav.send_callback_args or ())
        conn.master.mav.set_send_callback(self)

    def _on_message(self, msg: Any) -> None:
        self.unknown_in += msg.get_type().startswith("UNKNOWN_")

    def __call__(self, msg: Any, *_: Any) -> None:
        self.sent += 1
        self._inner(msg, *self._args)


def _fly(spec: CellSpec, scenario: Scenario, url: str, run: Path, fleet: _Fleet,
         relay: FaultRelay) -> tuple[FaultDriver, _Watch, Connection, _Counted]:
    profile = load_profile(str(scenario.vehicle.get("profile", "sitl")))
    config = scenario.session_config(keep=False, mode="live")
    journal = JournalWriter(run / "journal.jsonl", journal_header(
        scenario, keep=False, mode="live", seed=spec.seed, connect=url))
    conn = Connection(url, tlog=run / "flight.tlog", link_timeout_s=LINK_TIMEOUT_S)
    counted = _Counted(conn)
    watch = _Watch(spec, relay, fleet=fleet)
    try:
        # the first cell of a fresh checkout compiles the SITL's physics (numba) before its
        # first heartbeat: beside two busy processes and the suite that took over 30 s
        # (clean-clone run of 2026-12-22); a vehicle that never answers still fails here
        vehicle = conn.wait_vehicle(timeout_s=120.0)
        params = ParamIO(conn, "c_cast", tries=PARAM_TRIES, link_guard=True)
        tel = Telemetry(profile, params.read_calibration(profile.calibration_params()),
                        system_id=vehicle.system_id)
        conn.add_listener(tel.feed)
        conn.request_streams(profile.streams_hz)
        conn.pump(0.5)
        gains = tuple((n, params.read(n)) for n in scenario.gain_names)
        driver = FaultDriver(conn, params, tel, ses.Session(config), journal, scenario,
                             progress=lambda _line: None, speedup=spec.speedup)
        limits = scenario.safety_limits()
        driver.watch, driver.fleet, driver._t_start = watch, fleet, time.monotonic()
        driver.limits = dict(zip(limits.gain_names, zip(limits.lower, limits.upper,
                                                        strict=True), strict=True))
        driver.run(ses.Start(driver.now(), gains))
        return driver, watch, conn, counted
    finally:
        journal.close()
        conn.close()
