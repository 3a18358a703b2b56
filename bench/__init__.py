"""Benchmarks and experiment scripts (``python -m bench`` runs the speed benchmarks)."""
