"""Monte Carlo campaigns of in-process tuning sessions, their summary, and the information bound.

- :func:`run_campaign`: N sessions of :func:`groundtune.simdrive.run_session`, one seed each,
  on W local processes (``concurrent.futures``) or on a dask.distributed cluster
  (``dask_address``), with a progress line on stderr. Same seeds -> same records, whichever
  executor ran them (each session is deterministic in its seed).
- :func:`summarize`: the campaign metrics as a pure function of the run records:
  success (declared converged **and** the truth oracle within every threshold), false
  convergence (declared converged, truth outside), maneuvers and flight seconds to
  convergence (median, 90th percentile, max), coverage of the reported +-2 sigma bands of
  tau, theta, gamma and k against the truth (Wilson 95 % interval), the ratio of the reported
  sigma to the observed scatter, and the bias of the final metrics.
- :func:`information_bound`: the Cramer-Rao bound on the metrics for one maneuver of the
  scenario at the target gains (output error on alpha, q and a_z with the SITL's white sensor
  noise, the delay known) and the flight time it implies for a +-2 sigma band inside the
  threshold: the physical limit strategies are compared with.
- :func:`diagnose`: where the sessions go wrong (end categories, bias by role and by maneuver
  index, noise against the reported sigma, stop-test errors, Gauss-Newton steps and
  finite-difference sensitivities scored on the truth, rejections, airspeed drift), also a
  pure function of the run records; :func:`counterfactual_steps` replays the Gauss-Newton
  updates on the truth oracle with the measured S and gamma made exact (needs the oracle).

Coverage conventions: a band "covers" when ``|estimate - truth| <= 2 sigma``. tau: the delay of
maneuver 1 against the oracle's delay at the start gains; theta and gamma: the estimate at the
final gains (gamma pooled over the maneuvers flown there, theta of the last one) against the
oracle at the final gains; k: the final gains with sigma from cov(k) = M^-1 of the last
Gauss-Newton step against the gains where the oracle meets the targets. ``per-maneuver`` rows
use every accepted maneuver's estimate against the oracle at its own gains.
"""

from __future__ import annotations

import math
import multiprocessing
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from groundtune.errors import ScenarioError
from groundtune.scenario import Scenario
from groundtune.simdrive import RunRecord, apply_strategy, run_session, target_gains

__all__ = ["Rate", "Spread", "Coverage", "CampaignSummary", "InformationBound",
           "run_campaign", "summarize", "information_bound", "wilson_interval",
           "format_summary", "format_side_by_side", "Diagnosis", "diagnose", "format_diagnosis",
           "StepScore", "counterfactual_steps", "format_steps", "replayed_gains", "gn_quads"]

FloatArray = NDArray[np.float64]
ProgressFn = Callable[[int, int, RunRecord], None]


# --- summary types ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Rate:
    """A binomial proportion with its Wilson 95 % interval."""

    k: int
    n: int
    value: float
    lo: float
    hi: float


@dataclass(frozen=True)
class Spread:
    """Median, 90th percentile and maximum of a sample (NaN when empty)."""

    n: int
    median: float
    p90: float
    max: float


@dataclass(frozen=True)
class Coverage:
    """Coverage of the reported +-2 sigma bands of one quantity against the truth.

    Attributes
    ----------
    name : quantity (``tau_s``, ``theta.M_alpha``, ``gamma.zeta``, ``k.SAS_KQ``; a
        ``per-maneuver`` prefix for the rows over every accepted maneuver).
    rate : fraction of bands containing the truth.
    sigma_ratio : rms of the reported sigma over the standard deviation of (estimate - truth)
        (1 = calibrated, < 1 optimistic).
    robust_ratio : 1 / (1.4826 MAD of (estimate - truth) / sigma): the same, insensitive to a
        few outliers.
    bias, rel_bias : mean of (estimate - truth), and of (estimate - truth) / |truth|.
    bias_sigma : mean of (estimate - truth) / sigma (bias in units of the reported sigma).
    """

    name: str
    rate: Rate
    sigma_ratio: float
    robust_ratio: float
    bias: float
    rel_bias: float
    bias_sigma: float


@dataclass(frozen=True)
class CampaignSummary:
    """The campaign metrics (see the module doc).

    Attributes
    ----------
    scenario, strategy : what was run; runs : number of run records.
    converged, success : declared converged; converged and truth within the threshold.
    false_convergence : converged but truth outside, over all runs.
    false_given_converged : the same over the converged runs.
    truth_within : truth within the threshold at the final gains (declared or not).
    maneuvers, flight_s : excitations and maneuver seconds of the converged runs.
    maneuvers_all, flight_s_all : the same over every run.
    final_error : per metric, the spread of |truth - target| / target at the final gains.
    coverage : band coverage rows.
    ends : (reason, count) of how the sessions ended, most frequent first.
    rejections, refusals : total rejected estimates and safety refusals.
    wall_s : spread of the sessions' wall-clock times [s].
    """

    scenario: str
    strategy: str
    runs: int
    converged: Rate
    success: Rate
    false_convergence: Rate
    false_given_converged: Rate
    truth_within: Rate
    maneuvers: Spread
    flight_s: Spread
    maneuvers_all: Spread
    flight_s_all: Spread
    final_error: tuple[tuple[str, Spread], ...]
    coverage: tuple[Coverage, ...]
    ends: tuple[tuple[str, int], ...]
    rejections: int
    refusals: int
    wall_s: Spread


@dataclass(frozen=True)
class InformationBound:
    """Cramer-Rao bound for one maneuver at the target gains.

    Attributes
    ----------
    gains : the target gains (the oracle meets the targets there).
    metric_names, metrics : the oracle's metrics at those gains.
    sigma_one : per metric, the bound on sigma from one maneuver.
    threshold_abs : per metric, threshold x |target|.
    maneuvers_needed : per metric, maneuvers so that 2 sigma / sqrt(N) <= threshold (>= 1).
    window_s : seconds of one maneuver [s]; flight_s : window_s x max(maneuvers_needed) [s].
    theta_sigma : the bound on the LOES parameters' sigma from one maneuver.
    """

    gains: tuple[float, ...]
    metric_names: tuple[str, ...]
    metrics: tuple[float, ...]
    sigma_one: tuple[float, ...]
    threshold_abs: tuple[float, ...]
    maneuvers_needed: tuple[float, ...]
    window_s: float
    flight_s: float
    theta_sigma: tuple[float, ...]


# --- campaigns ----------------------------------------------------------------------------------


def _task(seed: int, scenario: Scenario, strategy: str, truth_target: tuple[float, ...],
          truth_every: bool, retrim: bool) -> RunRecord:
    """One session (top level so that process pools and dask can pickle it)."""
    return run_session(scenario, seed, strategy=strategy, truth_every=truth_every,
                       truth_target=truth_target, retrim=retrim)


def run_campaign(scenario: Scenario, seeds: Sequence[int], *, strategy: str = "paper",
                 workers: int = 1, dask_address: str | None = None,
                 progress: IO[str] | None = None, truth_every: bool = True,
                 retrim: bool = False,
                 on_record: Callable[[RunRecord], None] | None = None) -> tuple[RunRecord, ...]:
    """Run one in-process session per seed; return the records in seed order.

    Parameters
    ----------
    scenario : the base scenario; strategy : a :func:`groundtune.simdrive.apply_strategy` spec.
    seeds : one session per seed.
    workers : local processes (1: in this process); ignored with ``dask_address``.
    dask_address : scheduler address of a dask.distributed cluster (``tcp://127.0.0.1:8786``).
    progress : stream for the progress line (None: silent).
    truth_every : oracle at every maneuver's gains too (per-maneuver coverage).
    retrim : diagnostic: every maneuver from a fresh trim (see ``simdrive.run_session``).
    on_record : called with each record as it completes (completion order).
    """
    if workers < 1:
        raise ScenarioError(f"workers must be >= 1, got {workers}")
    if len(set(seeds)) != len(seeds):
        raise ScenarioError("seeds must be distinct")
    apply_strategy(scenario, strategy)  # validate before starting workers
    target = target_gains(scenario)
    args = (scenario, strategy, target, truth_every, retrim)
    bar = _Progress(progress, len(seeds), f"{scenario.name} [{strategy}]")
    done: dict[int, RunRecord] = {}
    for rec in _executor(seeds, args, workers, dask_address):
        done[rec.seed] = rec
        bar.update(rec)
        if on_record is not None:
            on_record(rec)
    bar.close()
    return tuple(done[s] for s in seeds)


def _executor(seeds: Sequence[int], args: tuple[Any, ...], workers: int,
              dask_address: str | None) -> Iterable[RunRecord]:
    if dask_address is not None:
        yield from _on_dask(seeds, args, dask_address)
    elif workers == 1 or len(seeds) <= 1:
        for s in seeds:
            yield _task(s, *args)
    else:
        ctx = multiprocessing.get_context("fork" if sys.platform != "win32" else "spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            futures = [pool.submit(_task, s, *args) for s in seeds]
            for fut in as_completed(futures):
                yield fut.result()


def _on_dask(seeds: Sequence[int], args: tuple[Any, ...], address: str) -> Iterable[RunRecord]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError as err:  # pragma: no cover - depends on the install
        raise ScenarioError("--dask needs dask.distributed: pip install 'groundtune[dask]'"
                            ) from err
    with Client(address, timeout=30) as client:  # type: ignore[no-untyped-call]
        futures = client.map(_task, list(seeds), *[[a] * len(seeds) for a in args], pure=False)
        for fut in dask_completed(futures):  # type: ignore[no-untyped-call]
            yield fut.result()


class _Progress:
    """A one-line progress bar on a text stream."""

    def __init__(self, stream: IO[str] | None, total: int, label: str) -> None:
        self.stream, self.total, self.label = stream, total, label
        self.n = self.converged = self.success = 0
        self.t0 = time.perf_counter()

    def update(self, rec: RunRecord) -> None:
        self.n += 1
        self.converged += rec.converged
        self.success += rec.success
        if self.stream is None:
            return
        el = time.perf_counter() - self.t0
        eta = el / self.n * (self.total - self.n)
        filled = int(30 * self.n / max(self.total, 1))
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (30 - filled)}] "
                          f"{self.n}/{self.total} converged {self.converged} "
                          f"success {self.success}  {el:.0f} s, ETA {eta:.0f} s ")
        self.stream.flush()

    def close(self) -> None:
        if self.stream is not None:
            self.stream.write("\n")
            self.stream.flush()


# --- summary ------------------------------------------------------------------------------------


def wilson_interval(k: int, n: int, z: float = 1.959964) -> Rate:
    """k successes out of n with the Wilson score interval (95 % by default)."""
    if n <= 0:
        return Rate(k, n, math.nan, math.nan, math.nan)
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return Rate(k, n, p, max(0.0, centre - half), min(1.0, centre + half))


def _spread(values: Iterable[float]) -> Spread:
    v = np.asarray([x for x in values if math.isfinite(x)], dtype=np.float64)
    if v.size == 0:
        return Spread(0, math.nan, math.nan, math.nan)
    return Spread(int(v.size), float(np.median(v)), float(np.percentile(v, 90)), float(v.max()))


def summarize(records: Sequence[RunRecord]) -> CampaignSummary:
    """The campaign metrics from run records alone (pure; see the module doc).

    Raises
    ------
    ScenarioError
        If ``records`` is empty or mixes scenarios or strategies.
    """
    if not records:
        raise ScenarioError("no run records to summarize")
    if len({(r.scenario, r.strategy) for r in records}) > 1:
        raise ScenarioError("records mix scenarios or strategies: summarize each separately")
    n = len(records)
    conv = [r for r in records if r.converged]
    false = sum(1 for r in conv if not r.truth_within)
    r0 = records[0]
    return CampaignSummary(
        scenario=r0.scenario, strategy=r0.strategy, runs=n,
        converged=wilson_interval(len(conv), n),
        success=wilson_interval(sum(r.success for r in records), n),
        false_convergence=wilson_interval(false, n),
        false_given_converged=wilson_interval(false, len(conv)),
        truth_within=wilson_interval(sum(r.truth_within for r in records), n),
        maneuvers=_spread(r.maneuvers for r in conv), flight_s=_spread(r.flight_s for r in conv),
        maneuvers_all=_spread(r.maneuvers for r in records),
        flight_s_all=_spread(r.flight_s for r in records),
        final_error=_final_error(records), coverage=_coverage_rows(records),
        ends=tuple(Counter(_end_label(r) for r in records).most_common()),
        rejections=sum(len(r.rejections) for r in records),
        refusals=sum(len(r.refusals) for r in records),
        wall_s=_spread(r.wall_s for r in records),
    )


def _end_label(r: RunRecord) -> str:
    if r.stop_reason is not None:
        return f"{r.state}/{r.stop_reason}"
    return f"{r.state}: {r.reason.split(':')[0][:60]}"


def _final_error(records: Sequence[RunRecord]) -> tuple[tuple[str, Spread], ...]:
    r0 = records[0]
    out = []
    for i, name in enumerate(r0.metric_names):
        errs = [abs(r.truth_metrics[i] - r.targets[i]) / abs(r.targets[i]) for r in records
                if len(r.truth_metrics) > i]
        out.append((name, _spread(errs)))
    return tuple(out)


def _coverage(name: str, triples: Sequence[tuple[float, float, float]]) -> Coverage:
    """Coverage row from (estimate, sigma, truth) triples (non-finite ones skipped)."""
    t = np.asarray([x for x in triples if all(math.isfinite(v) for v in x)], dtype=np.float64)
    if t.size == 0:
        nan = math.nan
        return Coverage(name, wilson_interval(0, 0), nan, nan, nan, nan, nan)
    t = t.reshape(-1, 3)
    err = t[:, 0] - t[:, 2]
    inside = int(np.sum(np.abs(err) <= 2.0 * t[:, 1]))
    scatter = float(np.std(err, ddof=1)) if err.size > 1 else math.nan
    ratio = float(np.sqrt(np.mean(t[:, 1] ** 2))) / scatter if scatter > 0 else math.nan
    with np.errstate(divide="ignore", invalid="ignore"):
        z = err / t[:, 1]
        rel = err / np.abs(t[:, 2])
    mad = 1.4826 * float(np.median(np.abs(z - np.median(z)))) if z.size > 1 else math.nan
    return Coverage(name, wilson_interval(inside, int(err.size)), ratio,
                    1.0 / mad if mad > 0 else math.nan, float(np.mean(err)),
                    float(np.mean(rel)), float(np.mean(z)))


def _coverage_rows(records: Sequence[RunRecord]) -> tuple[Coverage, ...]:
    r0 = records[0]
    rows = [_coverage("tau_s", [(r.tau_s, r.tau_se_s, r.truth_tau_s) for r in records])]
    for i, name in enumerate(r0.theta_names):
        rows.append(_coverage(f"theta.{name}", [
            (r.final_theta[i], r.final_theta_sigma[i], r.truth_theta[i]) for r in records
            if len(r.final_theta) > i and len(r.truth_theta) > i]))
    for i, name in enumerate(r0.metric_names):
        rows.append(_coverage(f"gamma.{name}", [
            (r.final_metrics[i], r.final_sigma[i], r.truth_metrics[i]) for r in records
            if len(r.truth_metrics) > i]))
    for i, name in enumerate(r0.gain_names):
        rows.append(_coverage(f"k.{name}", [
            (r.final_gains[i], r.gain_sigma[i], r.truth_target_gains[i]) for r in records
            if len(r.truth_target_gains) > i]))
    rows.extend(_per_maneuver_rows(records))
    return tuple(rows)


def _per_maneuver_rows(records: Sequence[RunRecord]) -> list[Coverage]:
    r0 = records[0]
    ests = [e for r in records for e in r.estimates if e.truth_metrics]
    rows = []
    for i, name in enumerate(r0.metric_names):
        rows.append(_coverage(f"per-maneuver gamma.{name}", [
            (e.metrics[i], e.metrics_sigma[i], e.truth_metrics[i]) for e in ests]))
    for i, name in enumerate(r0.theta_names):
        rows.append(_coverage(f"per-maneuver theta.{name}", [
            (e.theta[i], e.theta_sigma[i], e.truth_theta[i]) for e in ests
            if len(e.theta) > i and len(e.truth_theta) > i]))
    return rows


# --- the information bound ----------------------------------------------------------------------


def information_bound(scenario: Scenario, gains: Sequence[float] | None = None
                      ) -> InformationBound:
    """Cramer-Rao bound on the metrics for one maneuver at ``gains`` (default: the target gains).

    Output error in the frequency domain on the harmonic grid of the maneuver's record inside
    the identification band: outputs alpha, q and a_z of the LOES ``(sI - A)^-1 B e^{-s tau}``
    driven by the noise-free stick, with the SITL's white sensor noise (per-bin power
    ``sigma^2 dt T``); the LOES is the oracle's at ``gains``, the delay known. Fisher
    information ``F = sum 2 Re(J^H J) / P`` over bins and outputs; cov(theta) >= F^-1; the
    metrics' bound by the unscented transform of the identifier.

    Raises
    ------
    ScenarioError
        If the target gains are unknown (the oracle could not be matched to the targets).
    """
    from groundtune.simdrive import truth_at, truth_delay

    k = tuple(gains) if gains is not None else target_gains(scenario)
    if not k:
        raise ScenarioError(f"{scenario.name}: no gains meet the targets on the truth oracle")
    tau = truth_delay(scenario) if scenario.strategy["hold_tau"] else None
    metrics, theta_t, tau_t = truth_at(scenario, k, tau)
    theta = np.asarray(theta_t, dtype=np.float64)
    info = _fisher(scenario, k, theta, tau_t)
    cov: FloatArray = np.asarray(np.linalg.inv(info), dtype=np.float64)
    from groundtune.core.metrics import estimate_metrics

    gam = estimate_metrics(theta, cov, scenario.identification["metric_set"])
    sigma = np.sqrt(np.diag(gam.cov))
    thr = np.asarray([m.threshold * abs(m.target) for m in scenario.metrics])
    needed = np.maximum((2.0 * sigma / thr) ** 2, 1.0)
    exc = scenario.excitation
    window = exc["lead_s"] + exc["duration_s"] + exc["tail_s"]
    return InformationBound(
        tuple(float(x) for x in k), tuple(gam.names), tuple(float(v) for v in metrics),
        tuple(float(s) for s in sigma), tuple(float(t) for t in thr),
        tuple(float(x) for x in needed), window, float(window * np.max(np.ceil(needed))),
        tuple(float(s) for s in np.sqrt(np.diag(cov))))


def _fisher(scenario: Scenario, gains: Sequence[float], theta: FloatArray, tau: float
            ) -> FloatArray:
    from sitl_bridge.config import DEFAULT_SENSOR_SIGMA

    freq, eta_f, dt, span, v0 = _stick_spectrum(scenario, gains)
    cfg = scenario.sim_config()
    sig = np.array([DEFAULT_SENSOR_SIGMA[c] for c in ("alpha_rad", "q_rad_s", "az_g")])
    power = (sig * cfg.noise_scale) ** 2 * dt * span
    if not np.all(power > 0):
        raise ScenarioError(f"{scenario.name}: noise_scale 0 gives no information bound")
    jac = np.stack([_d_outputs(theta, i, freq, eta_f, tau, v0) for i in range(theta.size)],
                   axis=-1)  # (bins, outputs, params)
    info = np.zeros((theta.size, theta.size))
    for j in range(3):
        block = jac[:, j, :]
        info += 2.0 * np.real(block.conj().T @ block) / power[j]
    return info


def _stick_spectrum(scenario: Scenario, gains: Sequence[float]
                    ) -> tuple[FloatArray, NDArray[np.complex128], float, float, float]:
    from groundtune.core.fourier import finite_fourier
    from groundtune.core.identify import frequency_grid
    from sitl_bridge.sim import Simulation, fly_maneuver

    k = dict(zip(scenario.gain_names, gains, strict=True))
    cfg = scenario.sim_config(noise_scale=0.0, k_alpha=k.get("SAS_KALPHA", 0.0),
                              k_q=k.get("SAS_KQ", 0.0))
    exc = scenario.excitation
    rec = fly_maneuver(Simulation(cfg, seed=0), scenario.excitation_spec(),
                       lead_s=exc["lead_s"], tail_s=exc["tail_s"])
    freq = frequency_grid(rec, scenario.identify_options())
    eta = (rec.eta_rad - rec.eta_rad[0]).reshape(-1, 1)
    eta_f = finite_fourier(eta, rec.dt_s, freq)[:, 0]
    return freq, eta_f, rec.dt_s, rec.duration_s, rec.v0_m_s


def _outputs(theta: FloatArray, freq: FloatArray, eta_f: NDArray[np.complex128], tau: float,
             v0: float) -> NDArray[np.complex128]:
    """(bins, 3) LOES alpha [rad], q [rad/s], a_z [g] spectra."""
    g = 9.80665
    la, lq, le, ma, mq, me = theta
    s = 2j * np.pi * freq
    u = eta_f * np.exp(-s * tau)
    det = (s - la) * (s - mq) - lq * ma
    alpha = ((s - mq) * le + lq * me) * u / det
    q = (ma * le + (s - la) * me) * u / det
    az = (v0 / g) * (la * alpha + (lq - 1.0) * q + le * u) / g
    return np.column_stack([alpha, q, az])


def _d_outputs(theta: FloatArray, i: int, freq: FloatArray, eta_f: NDArray[np.complex128],
               tau: float, v0: float) -> NDArray[np.complex128]:
    h = 1e-6 * max(1.0, abs(float(theta[i])))
    up, dn = theta.copy(), theta.copy()
    up[i] += h
    dn[i] -= h
    diff = _outputs(up, freq, eta_f, tau, v0) - _outputs(dn, freq, eta_f, tau, v0)
    return np.asarray(diff / (2.0 * h))


# --- tables -------------------------------------------------------------------------------------


def _pct(r: Rate, compact: bool = False) -> str:
    if r.n == 0:
        return "n/a"
    if compact:
        return f"{100 * r.value:.1f} % [{100 * r.lo:.0f}-{100 * r.hi:.0f}]"
    return f"{100 * r.value:5.1f} % [{100 * r.lo:.0f}-{100 * r.hi:.0f}] ({r.k}/{r.n})"


def _sp(s: Spread, unit: str = "") -> str:
    if s.n == 0:
        return "n/a"
    return f"{s.median:.4g} / {s.p90:.4g} / {s.max:.4g}{unit}"


def _cov_cell(c: Coverage, compact: bool) -> str:
    if compact:
        return f"{_pct(c.rate, True)} r{c.sigma_ratio:.2f} b{c.bias_sigma:+.2f}s"
    return (f"{_pct(c.rate)} sigma-ratio {c.sigma_ratio:.2f} (robust {c.robust_ratio:.2f}) "
            f"bias {100 * c.rel_bias:+.2f} % = {c.bias_sigma:+.2f} sigma")


def _summary_lines(s: CampaignSummary, compact: bool = False) -> list[tuple[str, str]]:
    lines = [
        ("runs", str(s.runs)),
        ("declared converged", _pct(s.converged, compact)),
        ("success (converged and truth in threshold)", _pct(s.success, compact)),
        ("false convergence (of all runs)", _pct(s.false_convergence, compact)),
        ("false convergence (of converged)", _pct(s.false_given_converged, compact)),
        ("truth in threshold at final gains (any end)", _pct(s.truth_within, compact)),
        ("maneuvers to convergence med/p90/max", _sp(s.maneuvers)),
        ("flight s to convergence med/p90/max", _sp(s.flight_s, " s")),
        ("maneuvers, all runs med/p90/max", _sp(s.maneuvers_all)),
    ]
    lines += [(f"|truth - target|/target {n} med/p90/max", _sp(sp)) for n, sp in s.final_error]
    rows = [c for c in s.coverage if not compact or c.name.split(".")[0] in
            ("tau_s", "gamma", "k", "per-maneuver gamma")]
    lines += [(f"coverage {c.name}", _cov_cell(c, compact)) for c in rows]
    lines += [("ends", ", ".join(f"{k} {v}" for k, v in s.ends)),
              ("rejected estimates / safety refusals", f"{s.rejections} / {s.refusals}"),
              ("session wall s med/p90/max", _sp(s.wall_s, " s"))]
    if compact:
        lines = [(k, v) for k, v in lines if k != "ends"]
    return lines


def format_summary(s: CampaignSummary, bound: InformationBound | None = None) -> str:
    """A plain-text table of one campaign (and the information bound)."""
    lines = _summary_lines(s)
    if bound is not None:
        lines += _bound_lines(bound)
    width = max(len(k) for k, _ in lines)
    head = f"{s.scenario} [{s.strategy}]"
    return "\n".join([head, "-" * len(head)] + [f"{k:<{width}}  {v}" for k, v in lines])


def _bound_lines(b: InformationBound) -> list[tuple[str, str]]:
    return [
        ("CRB target gains", ", ".join(f"{g:.4g}" for g in b.gains)),
        ("CRB sigma one maneuver", ", ".join(
            f"{n} {s:.4g} ({100 * s / abs(m):.2f} %)"
            for n, s, m in zip(b.metric_names, b.sigma_one, b.metrics, strict=True))),
        ("CRB maneuvers for 2 sigma in threshold", ", ".join(
            f"{n} {x:.2f}" for n, x in zip(b.metric_names, b.maneuvers_needed, strict=True))),
        ("CRB flight s for 2 sigma in threshold", f"{b.flight_s:.0f} s"),
    ]


def format_side_by_side(summaries: Sequence[CampaignSummary],
                        labels: Sequence[str] | None = None) -> str:
    """Several campaigns' tables as columns (same rows, compact cells).

    Coverage cells read ``rate [95 % interval] r<sigma ratio> b<bias in sigma>s``.
    """
    names = list(labels) if labels is not None else [s.strategy for s in summaries]
    cols = [dict(_summary_lines(s, compact=True)) for s in summaries]
    keys = [k for k, _ in _summary_lines(summaries[0], compact=True)]
    width = max(len(k) for k in keys)
    colw = [max(len(n), *(len(c.get(k, "")) for k in keys)) for n, c in
            zip(names, cols, strict=True)]
    head = f"{'':<{width}}  " + "  ".join(f"{n:<{w}}" for n, w in zip(names, colw, strict=True))
    rows = [f"{k:<{width}}  " + "  ".join(f"{c.get(k, ''):<{w}}" for c, w in
                                          zip(cols, colw, strict=True)) for k in keys]
    return "\n".join([head, "-" * len(head)] + rows)


# --- diagnosis ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Diagnosis:
    """Where a campaign's sessions go wrong (every number from the run records alone).

    Attributes
    ----------
    categories : (label, count): success, false convergence (noise or bias), not converged with
        the truth inside at some flown baseline/update (missed stop) or never, aborted.
    bias_by_role : (role, per metric mean of (estimate - truth) / truth, per metric mean z).
    bias_by_index : (maneuver index, per-metric mean relative error, count): drift over the
        flight.
    noise_rel_sd : per metric, standard deviation of (estimate - truth) / truth over all
        maneuvers, and the median reported sigma / truth.
    stop_errors : at every baseline/update: (estimate inside & truth outside, estimate outside
        & truth inside, both inside, n).
    steps : Gauss-Newton updates scored on the truth: (n, truth error reduced, overshoot =
        sign of the truth error flipped on some metric with a larger magnitude).
    sensitivity_rel_error : median relative error of the measured finite-difference S columns
        against the same finite differences of the truth (Frobenius norm, per column).
    rejection_reasons : (first words of the reason, count).
    airspeed : (rms deviation of the window-mean airspeed (start and end samples) from the
        campaign median [m/s], per metric the
        slope of the relative error against that deviation [1/(m/s)]) over all maneuvers.
    """

    categories: tuple[tuple[str, int], ...]
    bias_by_role: tuple[tuple[str, tuple[float, ...], tuple[float, ...]], ...]
    bias_by_index: tuple[tuple[int, tuple[float, ...], int], ...]
    noise_rel_sd: tuple[tuple[str, float, float], ...]
    stop_errors: tuple[int, int, int, int]
    steps: tuple[int, int, int]
    sensitivity_rel_error: float
    rejection_reasons: tuple[tuple[str, int], ...]
    airspeed: tuple[float, tuple[float, ...]] = (math.nan, ())


def diagnose(records: Sequence[RunRecord]) -> Diagnosis:
    """Break a campaign's failures down (pure function of the run records)."""
    ests = [e for r in records for e in r.estimates if e.truth_metrics]
    return Diagnosis(
        categories=tuple(Counter(_category(r) for r in records).most_common()),
        bias_by_role=_bias_by_role(ests), bias_by_index=_bias_by_index(ests),
        noise_rel_sd=_noise(records[0].metric_names, ests),
        stop_errors=_stop_errors(records), steps=_steps(records),
        sensitivity_rel_error=_sensitivity_error(records),
        rejection_reasons=tuple(Counter(_short(reason) for r in records
                                        for _, reason in r.rejections).most_common(6)),
        airspeed=_airspeed(ests),
    )


def _airspeed(ests: Sequence[Any]) -> tuple[float, tuple[float, ...]]:
    sel = [e for e in ests if len(e.airspeed_m_s) == 2]
    if len(sel) < 3:
        return math.nan, ()
    v = np.array([0.5 * (e.airspeed_m_s[0] + e.airspeed_m_s[1]) for e in sel])
    dv = v - np.median(v)
    rel = np.array([_rel(e) for e in sel])
    slope = tuple(float(np.polyfit(dv, rel[:, i], 1)[0]) for i in range(rel.shape[1]))
    return float(np.sqrt(np.mean(dv ** 2))), slope


def _short(reason: str) -> str:
    return " ".join(reason.replace("identification failed: ", "").split()[:5])


def _category(r: RunRecord) -> str:
    if r.converged:
        return "success" if r.truth_within else "false convergence"
    if r.state != "done":
        return f"aborted ({_short(r.reason)})"
    visited = any(_inside(e.truth_metrics, r) for e in r.estimates if e.role != "perturbation")
    return ("not converged, truth was inside at a flown baseline/update" if visited
            else "not converged, truth never inside")


def _inside(values: Sequence[float], r: RunRecord) -> bool:
    from groundtune.simdrive import within

    return within(values, r.targets, r.thresholds)


def _rel(e: Any) -> FloatArray:
    t = np.asarray(e.truth_metrics, dtype=np.float64)
    return np.asarray((np.asarray(e.metrics) - t) / np.abs(t), dtype=np.float64)


def _z(e: Any) -> FloatArray:
    t = np.asarray(e.truth_metrics, dtype=np.float64)
    return np.asarray((np.asarray(e.metrics) - t) / np.asarray(e.metrics_sigma), dtype=np.float64)


def _bias_by_role(ests: Sequence[Any]) -> tuple[tuple[str, tuple[float, ...], tuple[float, ...]],
                                                 ...]:
    out = []
    for role in ("baseline", "update", "perturbation"):
        sel = [e for e in ests if e.role == role]
        if sel:
            out.append((role, tuple(float(x) for x in np.mean([_rel(e) for e in sel], axis=0)),
                        tuple(float(x) for x in np.mean([_z(e) for e in sel], axis=0))))
    return tuple(out)


def _bias_by_index(ests: Sequence[Any]) -> tuple[tuple[int, tuple[float, ...], int], ...]:
    by: dict[int, list[FloatArray]] = {}
    for e in ests:
        by.setdefault(e.index, []).append(_rel(e))
    return tuple((i, tuple(float(x) for x in np.mean(v, axis=0)), len(v))
                 for i, v in sorted(by.items()))


def _noise(names: Sequence[str], ests: Sequence[Any]) -> tuple[tuple[str, float, float], ...]:
    if len(ests) < 2:
        return ()
    rel = np.array([_rel(e) for e in ests])
    sig = np.array([np.asarray(e.metrics_sigma) / np.abs(e.truth_metrics) for e in ests])
    return tuple((n, float(np.std(rel[:, i], ddof=1)), float(np.median(sig[:, i])))
                 for i, n in enumerate(names))


def _stop_errors(records: Sequence[RunRecord]) -> tuple[int, int, int, int]:
    false_in = false_out = both = n = 0
    for r in records:
        for e in r.estimates:
            if e.role == "perturbation":
                continue
            est_in, tru_in = _inside(e.metrics, r), _inside(e.truth_metrics, r)
            n += 1
            false_in += est_in and not tru_in
            false_out += tru_in and not est_in
            both += est_in and tru_in
    return false_in, false_out, both, n


def _steps(records: Sequence[RunRecord]) -> tuple[int, int, int]:
    n = reduced = overshoot = 0
    for r in records:
        base = [e for e in r.estimates if e.role != "perturbation"]
        tgt, thr = np.asarray(r.targets), np.asarray(r.thresholds) * np.abs(r.targets)
        for a, b in zip(base, base[1:], strict=False):
            if b.role != "update" or b.index == 1 or a.gains == b.gains:
                continue  # maneuver 2 is the pole placement
            ea = (np.asarray(a.truth_metrics) - tgt) / thr
            eb = (np.asarray(b.truth_metrics) - tgt) / thr
            n += 1
            reduced += float(np.max(np.abs(eb))) < float(np.max(np.abs(ea)))
            overshoot += bool(np.any((np.sign(ea) != np.sign(eb)) & (np.abs(eb) > np.abs(ea))))
    return n, reduced, overshoot


def _sensitivity_error(records: Sequence[RunRecord]) -> float:
    errs: list[float] = []
    for r in records:
        ests = list(r.estimates)
        for i, e in enumerate(ests):
            if e.role != "perturbation":
                continue
            base = next((b for b in reversed(ests[:i]) if b.role != "perturbation"), None)
            if base is None:
                continue
            d = np.asarray(e.gains) - np.asarray(base.gains)
            j = int(np.argmax(np.abs(d)))
            col = (np.asarray(e.metrics) - np.asarray(base.metrics)) / d[j]
            tcol = (np.asarray(e.truth_metrics) - np.asarray(base.truth_metrics)) / d[j]
            scale = np.asarray(r.targets)
            if np.linalg.norm(tcol / scale) > 0:
                errs.append(float(np.linalg.norm((col - tcol) / scale)
                                  / np.linalg.norm(tcol / scale)))
    return float(np.median(errs)) if errs else math.nan


def format_diagnosis(d: Diagnosis, metric_names: Sequence[str]) -> str:
    """A plain-text report of :func:`diagnose`."""
    pct = "{:+.2f} %".format
    lines = ["where it goes wrong", "-------------------"]
    lines += [f"  {label}: {count}" for label, count in d.categories]
    lines.append("estimate bias vs truth by role (relative; in reported sigma):")
    lines += [f"  {role:<12} " + ", ".join(f"{n} {pct(100 * b)} ({z:+.2f} sigma)" for n, b, z in
                                            zip(metric_names, rel, zs, strict=True))
              for role, rel, zs in d.bias_by_role]
    lines.append("estimate bias by maneuver index (drift over the flight):")
    lines += [f"  #{i + 1:<3} n={c:<4} " + ", ".join(f"{n} {pct(100 * b)}" for n, b in
                                                     zip(metric_names, rel, strict=True))
              for i, rel, c in d.bias_by_index]
    lines.append("noise: sd of relative error, median reported sigma (relative):")
    lines += [f"  {n}: observed {100 * sd:.2f} %, reported {100 * rs:.2f} %"
              for n, sd, rs in d.noise_rel_sd]
    fi, fo, both, n = d.stop_errors
    lines.append(f"stop test at baselines/updates (n={n}): estimate in & truth out {fi}, "
                 f"estimate out & truth in {fo}, both in {both}")
    ns, red, over = d.steps
    lines.append(f"Gauss-Newton steps scored on the truth: {ns}, worst error reduced {red}, "
                 f"overshoot {over}")
    lines.append(f"finite-difference sensitivity columns: median relative error "
                 f"{100 * d.sensitivity_rel_error:.0f} % against the truth's")
    rms, slope = d.airspeed
    if slope:
        lines.append(f"airspeed during the windows: rms deviation {rms:.2f} m/s; relative error "
                     "per m/s: " + ", ".join(f"{n} {100 * b:+.2f} %" for n, b in
                                              zip(metric_names, slope, strict=True)))
    lines.append("rejections: " + (", ".join(f"{k} ({v})" for k, v in d.rejection_reasons)
                                   or "none"))
    return "\n".join(lines)


# --- counterfactual Gauss-Newton steps ----------------------------------------------------------


@dataclass(frozen=True)
class StepScore:
    """Gauss-Newton updates of a campaign replayed with parts of their input made exact.

    Each row: (case, n, median worst |truth - target| / threshold before the step, the same
    after (median, 90th percentile), steps whose truth lands inside every threshold). Cases:
    ``actual`` (the step flown), ``measured`` (recomputed here from the recorded S and gamma:
    the same gains as ``actual`` when the replay is faithful), ``true_S`` (the oracle's finite
    differences over the same perturbations, the measured gamma), ``true_gamma`` (the
    measured S, the oracle's gamma),
    ``true_S_true_gamma`` (both: what the finite-difference step itself does), ``newton`` (the
    oracle's local Jacobian and gamma: the exact Newton step).
    """

    rows: tuple[tuple[str, int, float, float, float, int], ...]


def counterfactual_steps(scenario: Scenario, records: Sequence[RunRecord], *,
                         max_runs: int = 30, h: float = 1e-3) -> StepScore:
    """Score every Gauss-Newton update (after two perturbations) of the first ``max_runs``
    records on the truth oracle, with the measured S and gamma replaced by the oracle's.

    Needs the oracle (about 5 evaluations of 0.05 s per step); the records must come from
    ``scenario`` (their strategy spec is applied) with backward differences on two gains.
    """
    from groundtune.simdrive import truth_at, truth_delay

    sc = scenario if records[0].strategy == "paper" else apply_strategy(
        scenario, records[0].strategy)
    cfg = sc.tuner_config()
    tau = truth_delay(sc) if sc.strategy["hold_tau"] else None
    tgt, thr = np.asarray(cfg.targets), np.asarray(cfg.thresholds) * np.abs(cfg.targets)

    def oracle(k: FloatArray) -> FloatArray:
        return np.asarray(truth_at(sc, k, tau)[0], dtype=np.float64)

    cases = ("actual", "measured", "true_S", "true_gamma", "true_S_true_gamma", "newton")
    out: dict[str, list[tuple[float, float, bool]]] = {c: [] for c in cases}
    for r in records[:max_runs]:
        for quad in gn_quads(r):
            before = float(np.max(np.abs(np.asarray(quad[0].truth_metrics) - tgt) / thr))
            for c, k in replayed_gains(cfg, oracle, quad, h).items():
                err = np.abs(oracle(k) - tgt) / thr
                out[c].append((before, float(np.max(err)), bool(np.all(err <= 1.0))))
    rows = []
    for c in cases:
        v = np.asarray(out[c], dtype=np.float64).reshape(-1, 3)
        if v.shape[0]:
            rows.append((c, int(v.shape[0]), float(np.median(v[:, 0])),
                         float(np.median(v[:, 1])), float(np.percentile(v[:, 1], 90)),
                         int(v[:, 2].sum())))
    return StepScore(tuple(rows))


def replayed_gains(cfg: Any, oracle: Callable[[FloatArray], FloatArray],
                    quad: tuple[Any, Any, Any, Any], h: float) -> dict[str, FloatArray]:
    """Gains of one update recomputed with the measured S / gamma swapped for the oracle's."""
    from groundtune.core.tuner import MetricEstimate, Sensitivity, gauss_newton

    base, p1, p2, upd = quad
    kb = np.asarray(base.gains, dtype=np.float64)
    dk = np.array([p1.gains[0] - kb[0], p2.gains[1] - kb[1]])
    gm, gt = np.asarray(base.metrics), np.asarray(base.truth_metrics)
    s_est = np.column_stack([(np.asarray(p.metrics) - gm) / dk[j] for j, p in enumerate((p1, p2))])
    s_tru = np.column_stack([(np.asarray(p.truth_metrics) - gt) / dk[j]
                             for j, p in enumerate((p1, p2))])
    g0 = oracle(kb)
    s_loc = np.column_stack([(oracle(kb + h * e) - g0) / h for e in np.eye(kb.size)])
    cov = np.asarray(base.metrics_cov).reshape(gm.size, gm.size)

    def step(sens: FloatArray, gamma: FloatArray) -> FloatArray:
        est = MetricEstimate(cfg.metric_names, gamma, cov)
        s_obj = Sensitivity(sens, tuple(kb), tuple(dk), "counterfactual")
        return np.asarray(gauss_newton(cfg, tuple(kb), est, s_obj).gains_to)

    return {"actual": np.asarray(upd.gains), "measured": step(s_est, gm),
            "true_S": step(s_tru, gm),
            "true_gamma": step(s_est, gt), "true_S_true_gamma": step(s_tru, gt),
            "newton": step(s_loc, g0)}


def gn_quads(r: RunRecord) -> list[tuple[Any, Any, Any, Any]]:
    """(base, perturbation of gain 0, perturbation of gain 1, update) of each measured step."""
    e = list(r.estimates)
    quads = []
    for i in range(3, len(e)):
        base, p1, p2, upd = e[i - 3], e[i - 2], e[i - 1], e[i]
        if (upd.role == "update" and base.role != "perturbation" and p1.role == "perturbation"
                and p2.role == "perturbation" and len(base.gains) == 2
                and p1.gains[1] == base.gains[1] and p2.gains[0] == base.gains[0]
                and base.truth_metrics and p1.truth_metrics and p2.truth_metrics):
            quads.append((base, p1, p2, upd))
    return quads


def format_steps(s: StepScore) -> str:
    """A plain-text table of :func:`counterfactual_steps`."""
    lines = ["Gauss-Newton steps replayed on the truth (worst |truth - target| / threshold)",
             f"  {'case':<18} {'n':>4} {'before':>7} {'after med':>9} {'after p90':>9}  inside"]
    lines += [f"  {c:<18} {n:>4} {b:>7.2f} {a:>9.2f} {p:>9.2f}  {k}/{n}"
              for c, n, b, a, p, k in s.rows]
    return "\n".join(lines)
