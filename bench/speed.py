"""Speed benchmarks in one run, each beside a reference measured in the same process and run.

Absolute times on shared machines are noisy, so every measurement is printed beside a reference
doing the unavoidable part of the same work, and as a ratio:

1. ``identification``: :func:`groundtune.core.identify.identify` on one noisy 13-s maneuver
   window of the scenario (median of repeats) beside one ``scipy.signal.czt`` of the same five
   signals (α, q, a_z, η, δ) on the same frequency grid (median of repeats): the bare transform
   the identifier cannot avoid;
2. ``session``: complete in-process tuning sessions
(:func:`groundtune.evaluation.simdrive.run_session`,
   the session machine and tuner driving the SITL, truth oracle included) on a few seeds, beside
   the vehicle and flight seconds they simulate (real-time factors of the whole session) and
   beside the same number of bare :func:`sitl_bridge.sim.fly_maneuver` calls of the same
   excitation on a fresh simulation;
3. ``sitl``: the SITL's real-time factor (6-DOF, SAS at 50 Hz, sensors with noise at 50 Hz,
   RK4 at 400 Hz; with and without turbulence, compiled and pure Python) beside a plain NumPy RK4
   loop of a 2-state linear model at 400 Hz (``bench/sim_speed.py``'s functions).

Prints one JSON object, then a table. Never asserts timing.

Usage (from the repository root): ``.venv/bin/python -m bench [--quick]`` or
``.venv/bin/python bench/speed.py [--quick] [--seeds 1 2] [--repeats N]
[--sitl-seconds S] [--sitl-repeats N]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make ``bench`` importable as a package
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
import scipy  # noqa: E402
from scipy import signal  # noqa: E402

from bench.sim_speed import numpy_rk4_rtf, sitl_rtf  # noqa: E402
from groundtune.core.identify import frequency_grid, identify  # noqa: E402
from groundtune.core.record import ShortPeriodRecord  # noqa: E402
from groundtune.errors import GroundtuneError  # noqa: E402
from groundtune.evaluation.sim_setup import sim_config
from groundtune.evaluation.simdrive import run_session  # noqa: E402
from groundtune.evaluation.targets import target_gains  # noqa: E402
from groundtune.evaluation.variants import apply_strategy, variant  # noqa: E402
from groundtune.session.scenario import Scenario, builtin_scenario  # noqa: E402
from sitl_bridge.config import SimConfig  # noqa: E402
from sitl_bridge.model._jit import HAVE_NUMBA  # noqa: E402
from sitl_bridge.sim import Simulation, fly_maneuver  # noqa: E402

__all__ = ["Sizes", "IdentificationTiming", "SessionTiming", "SessionBench", "SitlTiming",
           "time_identification", "time_session", "time_sessions", "time_sitl", "main"]


#: Shortest SITL case [s]: ``bench/sim_speed.py`` flies a multisine as long as the case.
MIN_SITL_S = 0.5


@dataclass(frozen=True)
class Sizes:
    """How much each benchmark does: ``identify`` calls timed, session seeds, SITL seconds."""

    repeats: int
    seeds: tuple[int, ...]
    sitl_seconds: float
    sitl_repeats: int

    def __post_init__(self) -> None:
        if self.repeats < 1:
            raise ValueError(f"repeats must be >= 1, got {self.repeats}")
        if not self.seeds:
            raise ValueError("need at least one session seed, got none")
        if not self.sitl_seconds >= MIN_SITL_S:
            raise ValueError(f"SITL seconds must be >= {MIN_SITL_S} (one multisine harmonic "
                             f"in the excitation's band), got {self.sitl_seconds}")
        if self.sitl_repeats < 1:
            raise ValueError(f"SITL repeats must be >= 1, got {self.sitl_repeats}")


#: Default (~15 s on 2 cores) and ``--quick`` (~6 s) sizes.
DEFAULT_SIZES = Sizes(repeats=200, seeds=(1, 2, 3, 4, 5, 6), sitl_seconds=10.0, sitl_repeats=7)
QUICK_SIZES = Sizes(repeats=30, seeds=(1,), sitl_seconds=10.0, sitl_repeats=2)


@dataclass(frozen=True)
class IdentificationTiming:
    """Identification of one maneuver window beside one chirp-z transform of its signals.

    Attributes
    ----------
    window_s : record length [s]; samples : samples per signal; frequencies : grid size.
    repeats : timed calls of each.
    identify_median_s, identify_min_s : wall time of one ``identify`` call [s].
    czt_median_s, czt_min_s : wall time of one ``scipy.signal.czt`` of the 5 signals [s].
    identify_over_czt : ``identify_median_s / czt_median_s``.
    """

    window_s: float
    samples: int
    frequencies: int
    repeats: int
    identify_median_s: float
    identify_min_s: float
    czt_median_s: float
    czt_min_s: float
    identify_over_czt: float


@dataclass(frozen=True)
class SessionTiming:
    """One in-process session beside the same number of bare maneuvers.

    Attributes
    ----------
    seed : simulation seed; maneuvers : excitations flown; converged : declared converged.
    flight_s : maneuver data flown [s]; vehicle_s : vehicle time of the session [s].
    session_wall_s : wall time of ``run_session`` (truth oracle included) [s].
    drive_wall_s : the session's own wall time without the truth scoring (``RunRecord.wall_s``)
        [s].
    fly_wall_s : wall time of ``maneuvers`` bare ``fly_maneuver`` calls [s].
    """

    seed: int
    maneuvers: int
    converged: bool
    flight_s: float
    vehicle_s: float
    session_wall_s: float
    drive_wall_s: float
    fly_wall_s: float


@dataclass(frozen=True)
class SessionBench:
    """Sessions on several seeds and their totals.

    Attributes
    ----------
    scenario, strategy : what was run; runs : one :class:`SessionTiming` per seed.
    session_wall_s, drive_wall_s, fly_wall_s, flight_s, vehicle_s : sums over the runs [s].
    vehicle_real_time_factor : ``vehicle_s / session_wall_s``.
    flight_real_time_factor : ``flight_s / session_wall_s``.
    fly_real_time_factor : ``flight_s / fly_wall_s`` (the bare maneuvers).
    session_over_fly : ``session_wall_s / fly_wall_s``.
    drive_over_fly : ``drive_wall_s / fly_wall_s`` (the session without the truth scoring).
    """

    scenario: str
    strategy: str
    runs: tuple[SessionTiming, ...]
    session_wall_s: float
    drive_wall_s: float
    fly_wall_s: float
    flight_s: float
    vehicle_s: float
    vehicle_real_time_factor: float
    flight_real_time_factor: float
    fly_real_time_factor: float
    session_over_fly: float
    drive_over_fly: float


@dataclass(frozen=True)
class SitlTiming:
    """Real-time factors (simulated seconds per wall second) of the SITL and the reference.

    Attributes
    ----------
    simulated_s : simulated seconds per run [s]; repeats : runs per case.
    sensor_rate_hz, fcs_rate_hz, integration_rate_hz : the SITL's rates [Hz].
    real_time_factor : case name -> median real-time factor of its runs.
    samples : case name -> real-time factor of each run.
    sitl_over_numpy_rk4 : ``sitl_6dof`` over ``numpy_rk4_2state``.
    compiled_path : numba is available (the compiled model path).
    """

    simulated_s: float
    repeats: int
    sensor_rate_hz: float
    fcs_rate_hz: float
    integration_rate_hz: float
    real_time_factor: dict[str, float]
    samples: dict[str, list[float]]
    sitl_over_numpy_rk4: float
    compiled_path: bool


# --- helpers ------------------------------------------------------------------------------------


def _timed(fn: Callable[[], Any], repeats: int) -> list[float]:
    """Wall times of ``repeats`` calls of ``fn`` [s]."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _ratio(num: float, den: float) -> float:
    """``num / den``, NaN when ``den`` is not positive."""
    return num / den if den > 0.0 else math.nan


def fly_window(scenario: Scenario, seed: int) -> ShortPeriodRecord:
    """One noisy maneuver window of the scenario's excitation at its start gains."""
    plan = scenario.excitation_plan()
    sim = Simulation(sim_config(scenario), seed=seed)
    return fly_maneuver(sim, scenario.excitation_spec(), lead_s=plan.lead_s, tail_s=plan.tail_s)


def czt_reference(record: ShortPeriodRecord, freq_hz: np.ndarray) -> np.ndarray:
    """One chirp-z transform of the five record signals on the (uniform) grid ``freq_hz``."""
    cols = np.column_stack([record.alpha_rad, record.q_rad_s, record.az_g, record.eta_rad,
                            record.delta_rad])
    w0 = 2.0 * math.pi * float(freq_hz[0]) * record.dt_s
    dw = 2.0 * math.pi * float(freq_hz[-1] - freq_hz[0]) / (freq_hz.size - 1) * record.dt_s
    out: np.ndarray = signal.czt(cols, m=freq_hz.size, w=np.exp(-1j * dw), a=np.exp(1j * w0),
                                 axis=0)
    return out


def warm_up() -> float:
    """Compile and load everything timed later (JIT paths, tables, trim) [s of wall time]."""
    t0 = time.perf_counter()
    Simulation().advance(0.1)
    Simulation(SimConfig(turbulence_w20_m_s=2.0), seed=1).advance(0.1)
    Simulation(fast=False).advance(0.05)
    return time.perf_counter() - t0


# --- the benchmarks -----------------------------------------------------------------------------


def time_identification(scenario: Scenario, repeats: int, seed: int = 1) -> IdentificationTiming:
    """Median wall time of ``identify`` on one window beside one ``czt`` of its signals."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    record = fly_window(scenario, seed)
    options = scenario.identify_options()
    freq = frequency_grid(record, options)
    identify(record, options)  # first call (imports, caches) outside the timing
    ident = _timed(lambda: identify(record, options), repeats)
    czt = _timed(lambda: czt_reference(record, freq), max(repeats, 50))
    return IdentificationTiming(
        window_s=record.duration_s, samples=int(record.t_s.size), frequencies=int(freq.size),
        repeats=repeats, identify_median_s=statistics.median(ident), identify_min_s=min(ident),
        czt_median_s=statistics.median(czt), czt_min_s=min(czt),
        identify_over_czt=_ratio(statistics.median(ident), statistics.median(czt)))


def time_bare_maneuvers(scenario: Scenario, seed: int, count: int) -> float:
    """Wall time of ``count`` bare ``fly_maneuver`` calls on one fresh simulation [s]."""
    plan = scenario.excitation_plan()
    spec = scenario.excitation_spec()
    sim = Simulation(sim_config(scenario), seed=seed)
    t0 = time.perf_counter()
    for _ in range(count):
        fly_maneuver(sim, spec, lead_s=plan.lead_s, tail_s=plan.tail_s)
    return time.perf_counter() - t0


def time_session(scenario: Scenario, seed: int, strategy: str,
                 truth_target: tuple[float, ...]) -> SessionTiming:
    """One in-process session, then as many bare maneuvers as it flew."""
    t0 = time.perf_counter()
    rec = run_session(scenario, seed, strategy=strategy, truth_target=truth_target)
    wall = time.perf_counter() - t0
    return SessionTiming(seed=seed, maneuvers=rec.maneuvers, converged=rec.converged,
                         flight_s=rec.flight_s, vehicle_s=rec.vehicle_s, session_wall_s=wall,
                         drive_wall_s=rec.wall_s,
                         fly_wall_s=time_bare_maneuvers(scenario, seed, rec.maneuvers))


def time_sessions(scenario: Scenario, seeds: Sequence[int],
                  strategy: str = "paper") -> SessionBench:
    """Sessions on ``seeds`` (the oracle's target gains computed once, outside the timing)."""
    if not seeds:
        raise ValueError("need at least one seed, got none")
    target = target_gains(variant(scenario, strategy))
    runs = tuple(time_session(scenario, s, strategy, target) for s in seeds)
    sums = {k: float(sum(getattr(r, k) for r in runs)) for k in
            ("session_wall_s", "drive_wall_s", "fly_wall_s", "flight_s", "vehicle_s")}
    return SessionBench(
        scenario=scenario.name, strategy=strategy, runs=runs, **sums,
        vehicle_real_time_factor=_ratio(sums["vehicle_s"], sums["session_wall_s"]),
        flight_real_time_factor=_ratio(sums["flight_s"], sums["session_wall_s"]),
        fly_real_time_factor=_ratio(sums["flight_s"], sums["fly_wall_s"]),
        session_over_fly=_ratio(sums["session_wall_s"], sums["fly_wall_s"]),
        drive_over_fly=_ratio(sums["drive_wall_s"], sums["fly_wall_s"]))


_SITL_CASES: dict[str, Callable[[float], float]] = {
    "sitl_6dof": lambda s: sitl_rtf(s, 0.0),
    "sitl_6dof_turbulence": lambda s: sitl_rtf(s, 2.0),
    "sitl_6dof_pure_python": lambda s: sitl_rtf(s, 0.0, fast=False),
    "numpy_rk4_2state": numpy_rk4_rtf,
}


def time_sitl(seconds: float, repeats: int = 1) -> SitlTiming:
    """SITL real-time factors (sensors at 50 Hz) beside the NumPy RK4 reference.

    Each case is ``repeats`` runs of ``seconds`` simulated seconds (``bench/sim_speed.py``'s
    functions; the multisine's design is outside their timing), interleaved; the median counts.
    """
    if not seconds >= MIN_SITL_S:
        raise ValueError(f"SITL seconds must be >= {MIN_SITL_S} (one multisine harmonic in "
                         f"the excitation's band), got {seconds}")
    if repeats < 1:
        raise ValueError(f"SITL repeats must be >= 1, got {repeats}")
    samples: dict[str, list[float]] = {name: [] for name in _SITL_CASES}
    for _ in range(repeats):
        for name, case in _SITL_CASES.items():
            samples[name].append(case(seconds))
    rtf = {name: statistics.median(v) for name, v in samples.items()}
    cfg = SimConfig()
    return SitlTiming(simulated_s=seconds, repeats=repeats, sensor_rate_hz=cfg.sensor_rate_hz,
                      fcs_rate_hz=cfg.fcs_rate_hz, integration_rate_hz=cfg.integration_rate_hz,
                      real_time_factor=rtf, samples=samples,
                      sitl_over_numpy_rk4=_ratio(rtf["sitl_6dof"], rtf["numpy_rk4_2state"]),
                      compiled_path=HAVE_NUMBA)


# --- output -------------------------------------------------------------------------------------


def _ms(seconds: float) -> str:
    return f"{1e3 * seconds:.3f} ms"


def table(report: dict[str, Any]) -> str:
    """The report as a text table: measured, reference, ratio."""
    ide, ses, sit = report["identification"], report["session"], report["sitl"]
    n = len(ses["runs"])
    rows = [
        (f"identify, {ide['window_s']:.0f}-s window", _ms(ide["identify_median_s"]),
         f"czt 5x{ide['frequencies']}: {_ms(ide['czt_median_s'])}",
         f"{ide['identify_over_czt']:.1f}"),
        (f"session x{n} ({ses['maneuvers']} man.)", f"{ses['session_wall_s']:.2f} s",
         f"{ses['maneuvers']} fly_maneuver: {ses['fly_wall_s']:.2f} s",
         f"{ses['session_over_fly']:.2f}"),
        ("  of which drive (no truth)", f"{ses['drive_wall_s']:.2f} s",
         f"{ses['maneuvers']} fly_maneuver: {ses['fly_wall_s']:.2f} s",
         f"{ses['drive_over_fly']:.2f}"),
        ("session real-time factor", f"{ses['vehicle_real_time_factor']:.1f}",
         f"bare maneuvers: {ses['fly_real_time_factor']:.1f}",
         f"{ses['vehicle_real_time_factor'] / ses['fly_real_time_factor']:.2f}"),
    ]
    ref = sit["real_time_factor"]["numpy_rk4_2state"]
    rows += [(f"SITL RTF {name}", f"{rtf:.1f}", f"numpy rk4 2-state: {ref:.1f}",
              f"{_ratio(rtf, ref):.2f}")
             for name, rtf in sit["real_time_factor"].items() if name != "numpy_rk4_2state"]
    head = ("benchmark", "measured", "reference (same run)", "ratio")
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(4)]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                       for i, (c, w) in enumerate(zip(r, widths, strict=True)))
             for r in [head, *rows]]
    return "\n".join([lines[0], "-" * len(lines[0]), *lines[1:]])


def _finite(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None (strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def _environment(quick: bool, warmup_s: float) -> dict[str, Any]:
    return {"python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "compiled_path": HAVE_NUMBA,
            "cpu_count": os.cpu_count(), "quick": quick, "warmup_s": warmup_s}


def _parser() -> argparse.ArgumentParser:
    doc = __doc__ or ""
    p = argparse.ArgumentParser(prog="python -m bench", description=doc.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="small sizes (~6 s)")
    p.add_argument("--scenario", default="paper_baseline", help="built-in scenario name")
    p.add_argument("--strategy", default="paper", help="strategy variant of the sessions")
    p.add_argument("--seeds", type=int, nargs="+", help="session seeds (default 1 to 6)")
    p.add_argument("--repeats", type=int, help="identify calls timed (default 200)")
    p.add_argument("--sitl-seconds", type=float,
                   help="simulated s per SITL run (default 10; the multisine's design, untimed, "
                        "grows fast with its length: 20 s ~0.7 s, 60 s ~25 s)")
    p.add_argument("--sitl-repeats", type=int, help="SITL runs per case (default 7)")
    return p


def run(args: argparse.Namespace) -> dict[str, Any]:
    """All three benchmarks as one JSON-ready dictionary."""
    sizes = QUICK_SIZES if args.quick else DEFAULT_SIZES
    sizes = Sizes(
        repeats=int(args.repeats if args.repeats is not None else sizes.repeats),
        seeds=tuple(args.seeds if args.seeds else sizes.seeds),
        sitl_seconds=float(args.sitl_seconds if args.sitl_seconds is not None
                           else sizes.sitl_seconds),
        sitl_repeats=int(args.sitl_repeats if args.sitl_repeats is not None
                         else sizes.sitl_repeats))
    scenario = builtin_scenario(args.scenario)
    if args.strategy != "paper":
        apply_strategy(scenario, args.strategy)  # a bad variant fails before any timing
    t0 = time.perf_counter()
    warmup = warm_up()
    stages: dict[str, Callable[[], Any]] = {
        "identification": lambda: time_identification(scenario, sizes.repeats),
        "session": lambda: time_sessions(scenario, sizes.seeds, args.strategy),
        "sitl": lambda: time_sitl(sizes.sitl_seconds, sizes.sitl_repeats),
    }
    report: dict[str, Any] = {}
    stage_wall: dict[str, float] = {}
    for name, stage in stages.items():
        t_stage = time.perf_counter()
        report[name] = asdict(stage())
        stage_wall[name] = time.perf_counter() - t_stage
    report["session"]["maneuvers"] = sum(r["maneuvers"] for r in report["session"]["runs"])
    report["environment"] = _environment(bool(args.quick), warmup)
    report["stage_wall_s"] = stage_wall  # each stage with its untimed set-up
    report["bench_wall_s"] = time.perf_counter() - t0
    return report


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmarks, print the JSON object then the table; return the exit code."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        report = run(args)
    except (GroundtuneError, ValueError) as err:
        parser.exit(2, f"{parser.prog}: error: {err}\n")
    print(json.dumps(_finite(report), indent=2, allow_nan=False))
    print()
    print(table(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
