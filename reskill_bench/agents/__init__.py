"""Agents: the plugin interface (:mod:`.base`), the PPO learner (:mod:`.ppo`) and ReSkill (:mod:`.reskill`)."""

from reskill_bench.agents.base import Agent

__all__ = ["Agent"]
