"""reskill-bench: a benchmark and ablation harness for skill-based RL in robot manipulation.

Importing the package registers every task of the suite as a Gymnasium id (``reskill_bench/...-v0``).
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

from reskill_bench.tasks import register_gym_ids as _register_gym_ids  # noqa: E402

_register_gym_ids()
