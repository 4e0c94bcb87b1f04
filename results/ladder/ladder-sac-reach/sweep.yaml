name: ladder-sac-reach
description: sac-her on fetch-reach-stock, 2 seeds x 20k env steps (baseline sanity
  figure for rung 5)
tasks:
- fetch-reach-stock
methods:
  sac-her:
    method: null
    set: {}
seeds: 2
budget:
  env_steps: 20000
  eval_every: 2000
  eval_episodes: 20
  checkpoint_every: 1
resources:
  cpus_per_trial: 1
  max_retries: 1
artifacts: default
