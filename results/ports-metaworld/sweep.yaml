name: ports-metaworld
description: Meta-World push-wall and slippery push; ReSkill, no-residual, SAC+HER,
  the expert; 2 seeds x 50k env steps
tasks:
- metaworld-push-wall
- metaworld-slippery-push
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
  env_steps: 50000
  eval_every: 10000
  eval_episodes: 10
  checkpoint_every: 1
resources:
  cpus_per_trial: 1
  max_retries: 1
artifacts:
  profile: default
  dataset_episodes: 2000
  dataset_workers: null
  skill_epochs: 10
  seed: null
  episode_end: null
  noise_period: null
