name: ladder-reach
description: ppo on fetch-reach-stock, 3 seeds x 200k env steps (baseline sanity rung)
tasks:
- fetch-reach-stock
methods:
  ppo:
    method: null
    set: {}
seeds: 3
budget:
  env_steps: 200000
  eval_every: 10000
  eval_episodes: 20
  checkpoint_every: 1
resources:
  cpus_per_trial: 1
  max_retries: 1
artifacts: default
