"""Skill models: the ReSkill beta-VAE skill embedding with its state-conditioned flow prior.

Public API (used by the RL agents)::

    model = load_skill_model(path)          # frozen, eval mode
    z = model.prior_to_z(g, s0)             # z = f^-1(g; s0), g in the flow's base space
    a = model.decode(z, s)                  # closed-loop action in [-1, 1]
    meaningful(object_positions)            # the meaningful-skill test (docs/methods.md)
"""

from reskill_bench.skills.config import CONFIGS, PAPER, RELEASED, SkillConfig, get_config
from reskill_bench.skills.meaningful import (DEFAULT_THRESHOLD, bootstrap_ci, displacement, meaningful,
                                             run_skill_analysis)
from reskill_bench.skills.model import SkillModel, load_skill_model, read_checkpoint, save_skill_model
from reskill_bench.skills.train import evaluate, train_skill_model

__all__ = [
    "CONFIGS", "PAPER", "RELEASED", "SkillConfig", "get_config",
    "DEFAULT_THRESHOLD", "bootstrap_ci", "displacement", "meaningful", "run_skill_analysis",
    "SkillModel", "load_skill_model", "read_checkpoint", "save_skill_model",
    "evaluate", "train_skill_model",
]
