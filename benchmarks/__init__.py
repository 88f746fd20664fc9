"""Benchmarks by purpose: ``speed`` (how fast), ``learning`` (how well a student learns), ``study`` (sweeps)."""
