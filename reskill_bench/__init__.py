"""reskill-bench: a benchmark and ablation harness for skill-based RL in robot manipulation.

Importing the package registers every task of the suite as a Gymnasium id (``reskill_bench/...-v0``).

The public API, importable from here (each name loads its module on first use, so ``import reskill_bench``
stays light):

- tasks: :func:`get_task`, :func:`list_tasks`, :func:`make_task` (a task or a variant ``BASE@PARAM=VALUE``);
- methods: :class:`Method`, :func:`get_method`, :class:`ArtifactSpec`, :class:`ArtifactSettings`;
- one trial: :class:`TrialConfig`, :func:`resolve` (validated), :func:`build` (its agent),
  :func:`run_trial` (trained and evaluated into a run directory), :func:`evaluate`, :func:`policy_from_run`;
- sweeps: :func:`load_spec`, :func:`run_sweep`; the artifact store: :class:`ArtifactStore`;
- analysis: :func:`load_runs` (a sweep's runs), :func:`iqm_ci`, :func:`probability_of_improvement_ci`,
  :func:`build_report`.
"""

import os as _os

# One trial per core is the harness's model: an unset OpenMP pool makes numpy/torch spread every small
# operation over all cores and slows parallel trials several-fold. Set it yourself to override.
_os.environ.setdefault("OMP_NUM_THREADS", "1")

__version__ = "0.1.0"

# Mesa's OpenGL (OSMesa, EGL) and torch's triton each bring an LLVM, and triton loaded after Mesa segfaults
# the process (torch imports it with the first optimizer). MuJoCo loads Mesa on import when MUJOCO_GL names
# it, so triton goes first then; reskill_bench.render does the same before it picks a backend itself.
if _os.environ.get("MUJOCO_GL", "").strip().lower() in ("osmesa", "egl"):
    import importlib.util as _ilu

    if _ilu.find_spec("triton") is not None:
        import triton  # noqa: F401

from reskill_bench.tasks import load_suites as _load_suites  # noqa: E402

_load_suites()

#: public name -> the module that defines it
_API = {
    "get_task": "reskill_bench.tasks", "list_tasks": "reskill_bench.tasks", "make_task": "reskill_bench.tasks",
    "Method": "reskill_bench.methods", "get_method": "reskill_bench.methods",
    "ArtifactSpec": "reskill_bench.methods", "ArtifactSettings": "reskill_bench.methods",
    "TrialConfig": "reskill_bench.trial", "resolve": "reskill_bench.trial", "build": "reskill_bench.trial",
    "run_trial": "reskill_bench.runner", "evaluate": "reskill_bench.runner",
    "policy_from_run": "reskill_bench.policies",
    "load_spec": "reskill_bench.sweep.spec", "run_sweep": "reskill_bench.sweep.driver",
    "ArtifactStore": "reskill_bench.store",
    "load_runs": "reskill_bench.analysis.curves", "iqm_ci": "reskill_bench.analysis.stats",
    "probability_of_improvement_ci": "reskill_bench.analysis.stats", "build_report": "reskill_bench.analysis.report",
}
__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        import importlib

        value = getattr(importlib.import_module(_API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'reskill_bench' has no attribute {name!r}")
