"""Shared test configuration: Hypothesis profiles (derandomized in CI) and headless Rerun."""

from __future__ import annotations

import os

# One BLAS thread: the suite shares 2 cores, and multithreaded BLAS on small matrices only
# contends (a multisine design took 7 s instead of 0.4 s under load).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from hypothesis import HealthCheck, settings  # noqa: E402  (after the BLAS setting)

os.environ.setdefault("RERUN_ANALYTICS", "0")
os.environ.setdefault("MAVLINK20", "1")

settings.register_profile(
    "ci", derandomize=True, deadline=None, max_examples=60,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", deadline=None, max_examples=40)
settings.load_profile("ci" if os.environ.get("CI") else os.environ.get("HYPOTHESIS_PROFILE", "dev"))
