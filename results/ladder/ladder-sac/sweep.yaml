name: ladder-sac
description: sac-her on fetch-push-stock, 2 seeds x 1M env steps (baseline sanity
  rung)
tasks:
- fetch-push-stock
methods:
  sac-her:
    method: null
    set: {}
seeds: 2
budget:
  env_steps: 1000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 1
resources:
  cpus_per_trial: 1
  max_retries: 1
artifacts: default
