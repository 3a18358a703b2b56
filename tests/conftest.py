"""Shared test configuration: Hypothesis profiles (derandomized in CI) and headless Rerun."""

from __future__ import annotations

import os
import signal

# One BLAS thread: the suite shares 2 cores, and multithreaded BLAS on small matrices only
# contends (a multisine design took 7 s instead of 0.4 s under load).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from hypothesis import HealthCheck, settings  # noqa: E402  (after the BLAS setting)

# A suite started in the background of a non-interactive shell (`nohup ... &`) inherits SIGINT
# ignored, and so does every `groundtune tune` it starts (an ignored signal survives exec): the
# Ctrl-C tests' Ctrl-C is then lost and the session flies on (measured: both Ctrl-C tests failed
# in two such runs). Python arms Ctrl-C only where it does not find it ignored, so re-arm it here;
# a handler set here is reset to the default in the children, which then arm their own.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

os.environ.setdefault("RERUN_ANALYTICS", "0")
os.environ.setdefault("MAVLINK20", "1")

settings.register_profile(
    "ci", derandomize=True, deadline=None, max_examples=60,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", deadline=None, max_examples=40)
settings.load_profile("ci" if os.environ.get("CI") else os.environ.get("HYPOTHESIS_PROFILE", "dev"))
