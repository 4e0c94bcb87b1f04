name: ladder-baselines
description: spirl and parrot on fetch-push-control, 3 seeds x 300k env steps (baseline
  sanity rungs)
tasks:
- fetch-push-control
methods:
  spirl:
    method: null
    set: {}
  parrot:
    method: null
    set: {}
seeds: 3
budget:
  env_steps: 300000
  eval_every: 20000
  eval_episodes: 20
  checkpoint_every: 1
resources:
  cpus_per_trial: 1
  max_retries: 1
artifacts: default
