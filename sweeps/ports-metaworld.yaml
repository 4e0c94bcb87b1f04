# The Meta-World port's first results: skills from push-v3 expert demonstrations (Meta-World's own
# SawyerPushV3Policy plus smooth noise), transferred to the wall (an obstacle between object and goal) and
# the low-friction push. 200-step episodes, 10-step skills. The skill model (10 epochs on a 2,000-episode
# dataset) is shipped in results/ports-metaworld/artifacts/, so a fresh machine goes straight to the trials
# (without it: the dataset, 37 min on 2 cores, and 12 min of training). Measured per 50k-env-step trial:
# ReSkill and no-residual ~1-5 min, SAC+HER ~70 min on a shared core (one SAC update per env step).
# About 5 core-hours in all, nearly all of it SAC+HER. Enough to show whether the port's skills transfer at
# all, not to rank methods.
name: ports-metaworld
description: Meta-World push-wall and slippery push; ReSkill, no-residual, SAC+HER, the expert; 2 seeds x 50k env steps
tasks: [metaworld-push-wall, metaworld-slippery-push]
methods:
  reskill: {}
  reskill-no-residual: {}
  sac-her: {}
  scripted: {}
seeds: 2
budget: {env_steps: 50_000, eval_every: 10_000, eval_episodes: 10}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: {profile: default, dataset_episodes: 2000, skill_epochs: 10}
