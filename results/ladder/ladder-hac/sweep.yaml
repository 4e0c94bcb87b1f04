name: ladder-hac
description: hac on fetch-reach-stock and fetch-push-control, 2 seeds x 100k env steps
  (baseline sanity rung)
tasks:
- fetch-reach-stock
- fetch-push-control
methods:
  hac:
    method: null
    set: {}
seeds: 2
budget:
  env_steps: 100000
  eval_every: 10000
  eval_episodes: 20
  checkpoint_every: 1
resources:
  cpus_per_trial: 1
  max_retries: 1
artifacts: default
