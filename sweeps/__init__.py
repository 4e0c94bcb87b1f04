"""The shipped sweep specs (YAML), installed as ``reskill_bench.sweep_specs``."""
