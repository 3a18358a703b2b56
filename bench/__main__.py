"""``python -m bench``: the speed benchmarks of :mod:`bench.speed` (JSON object, then a table)."""

from __future__ import annotations

from bench.speed import main

if __name__ == "__main__":
    raise SystemExit(main())
