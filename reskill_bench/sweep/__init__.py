"""Sweeps: a validated spec of tasks x methods x seeds, run in parallel on Ray, resumable."""

from reskill_bench.sweep.spec import SweepSpec, Trial, expand, load_spec

__all__ = ["SweepSpec", "Trial", "expand", "load_spec"]
