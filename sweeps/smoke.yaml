# The whole pipeline in a few minutes on 2 cores: demonstrations -> skill model -> ReSkill and an ablation
# and a flat baseline on Slippery Push. Tiny artifacts and budgets: checks the plumbing, says nothing about
# the methods. Used by the tests and by the README's main command.
name: smoke
description: whole pipeline, tiny artifacts and budgets
tasks: [fetch-slippery-push]
methods:
  reskill: {set: {rollout_steps: 500, warmup_steps: 500}}
  reskill-no-residual: {set: {rollout_steps: 500, warmup_steps: 500}}
  ppo: {set: {n_steps: 500, batch_size: 100}}
seeds: 1
budget: {env_steps: 2000, eval_every: 1000, eval_episodes: 5}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: {profile: small, dataset_episodes: 100, skill_epochs: 2}
