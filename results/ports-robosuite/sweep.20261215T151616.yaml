name: ports-robosuite
description: robosuite slippery and obstacle pick-and-place; ReSkill, no-residual,
  SAC+HER, scripted; 2 seeds x 20k env steps
tasks:
- robosuite-slippery-pick-place
- robosuite-obstacle-pick-place
methods:
  reskill:
    method: null
    set: {}
  reskill-no-residual:
    method: null
    set: {}
  sac-her:
    method: null
    set: {}
  scripted:
    method: null
    set: {}
seeds: 2
budget:
  env_steps: 20000
  eval_every: 5000
  eval_episodes: 10
  checkpoint_every: 1
resources:
  cpus_per_trial: 1
  max_retries: 1
artifacts:
  profile: default
  dataset_episodes: 1000
  dataset_workers: null
  skill_epochs: 10
  seed: null
  episode_end: null
  noise_period: null
