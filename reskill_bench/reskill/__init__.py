"""ReSkill (Rana et al., CoRL 2022) and its ablations: the method, its agent, skill model and measures.

The package: :mod:`~reskill_bench.reskill.config` (the agent's settings and presets),
:mod:`~reskill_bench.reskill.agent` (high-level PPO through the flow prior + residual PPO),
:mod:`~reskill_bench.reskill.skill_config`, :mod:`~reskill_bench.reskill.model`,
:mod:`~reskill_bench.reskill.train` and :mod:`~reskill_bench.reskill.build` (the skill model: beta-VAE plus
RealNVP prior, and its artifact), :mod:`~reskill_bench.reskill.meaningful` and
:mod:`~reskill_bench.reskill.fidelity` (what the skills do). This module holds the methods themselves.

The method glues the three offline/online pieces together through the artifact store:

    demonstration dataset (collect, on the task's ``skills_from``)  ->  skill model (train-skills)
    ->  ReSkill agent (high-level PPO through the flow prior + residual PPO) on the downstream task

Settings (``--set``): ``preset=paper|released`` picks both the agent's and the skill model's named
configuration; ``skills.<field>=...`` sets a skill-model field (e.g. ``skills.beta=1e-3``); every other key
is an agent field (``residual=false``, ``hl.clip_ratio=0.3``, ``gate_C=18000``, ...).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from reskill_bench.errors import UserError, unknown_name
from reskill_bench.methods import ArtifactSettings, ArtifactSpec, Method
from reskill_bench.reskill.config import METHOD_OVERRIDES, ReSkillConfig, get_reskill_config
from reskill_bench.reskill.skill_config import SkillConfig, get_config


@dataclass(frozen=True)
class ReSkillTrialConfig:
    """The agent's config and the skill model's config of one ReSkill trial."""

    agent: ReSkillConfig
    skills: SkillConfig


class ReSkill(Method):
    name = "reskill"
    exact_resume = True  # the open skill, both rollout buffers and every RNG are in the checkpoint
    description = "ReSkill: high-level PPO through a state-conditioned flow prior over skills + residual PPO"
    requires = ("dataset", "skill-model")
    presets = {"paper": {}, "released": {}}
    #: agent overrides that define this method (the ablations set them)
    fixed: Mapping[str, Any] = METHOD_OVERRIDES["reskill"]

    def make_config(self, overrides: Mapping[str, Any] | None = None, task: str | None = None) -> ReSkillTrialConfig:
        overrides = dict(overrides or {})
        preset = str(overrides.pop("preset", "paper"))
        if preset not in self.presets:
            raise unknown_name(f"preset of method {self.name}", preset, self.presets)
        skill_over = {k.split(".", 1)[1]: v for k, v in overrides.items() if k.startswith("skills.")}
        agent_over = {k: v for k, v in overrides.items() if not k.startswith("skills.")}
        for key, value in self.fixed.items():
            if key in agent_over:
                given = getattr(get_reskill_config(preset, task=task, overrides={key: agent_over[key]}), key)
                if given != value:
                    shown = str(value).lower() if isinstance(value, bool) else value
                    raise UserError(f"method {self.name} fixes {key}={shown}; use method reskill to change it")
        agent_over.update(self.fixed)
        return ReSkillTrialConfig(agent=get_reskill_config(preset, task=task, overrides=agent_over),
                                  skills=get_config(preset, skill_over))

    def artifacts(self, task, config: ReSkillTrialConfig, settings: ArtifactSettings) -> dict[str, ArtifactSpec]:
        from reskill_bench.data.collect import demonstration_dataset
        from reskill_bench.reskill.build import skill_model_spec

        dataset = demonstration_dataset(task, settings)
        model = skill_model_spec(dataset, profile_skill_config(config.skills, settings))
        return {"dataset": dataset.recorded(), "skill_model": model}

    def build_agent(self, task, config: ReSkillTrialConfig, seed, artifacts, env_fn):
        from reskill_bench.reskill.build import MODEL_FILE
        from reskill_bench.reskill.model import load_skill_model

        model = load_skill_model(Path(artifacts["skill_model"]) / MODEL_FILE)
        if model.state_dim != task.skill_state_dim:
            raise UserError(f"skill model has state dim {model.state_dim}, task {task.name} needs "
                            f"{task.skill_state_dim}")
        from reskill_bench.reskill.agent import ReSkillAgent

        return ReSkillAgent(env_fn, model, config.agent, seed)


class ReSkillNoResidual(ReSkill):
    name = "reskill-no-residual"
    description = "ReSkill ablation: no residual policy (w = 0 throughout)"
    fixed = METHOD_OVERRIDES["reskill-no-residual"]


class ReSkillNoPrior(ReSkill):
    name = "reskill-no-prior"
    description = "ReSkill ablation: the high level acts in z directly (no flow prior)"
    fixed = METHOD_OVERRIDES["reskill-no-prior"]


def profile_skill_config(skills: SkillConfig, settings: ArtifactSettings) -> SkillConfig:
    """The skill config a trial trains under an artifact profile: the profile's epochs, and on the ``paper``
    preset its ``skill_overrides`` for every field the trial left at the preset's value."""
    from reskill_bench.reskill.skill_config import CONFIGS

    if settings.skill_epochs is not None:
        skills = dataclasses.replace(skills, epochs=settings.skill_epochs)
    if skills.name == "paper" and settings.skill_overrides:
        preset = CONFIGS["paper"]
        changes = {k: v for k, v in settings.skill_overrides if getattr(skills, k) == getattr(preset, k)}
        skills = dataclasses.replace(skills, **changes)
    return skills
