name: cpu
description: Slippery Push, ReSkill vs no-residual vs PPO vs scripted, 3 seeds x 150k
  env steps
tasks:
- fetch-slippery-push
methods:
  reskill:
    method: null
    set: {}
  reskill-no-residual:
    method: null
    set: {}
  ppo:
    method: null
    set: {}
  scripted:
    method: null
    set: {}
seeds: 3
budget:
  env_steps: 150000
  eval_every: 10000
  eval_episodes: 10
  checkpoint_every: 1
resources:
  cpus_per_trial: 1
  max_retries: 1
artifacts:
  profile: default
  dataset_episodes: null
  dataset_workers: null
  skill_epochs: 20
  seed: null
