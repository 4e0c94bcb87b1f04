name: ladder-reach-dense
description: ppo on fetch-reach-dense-stock, 2 seeds x 100k env steps (rung 6's dense-reward
  figure)
tasks:
- fetch-reach-dense-stock
methods:
  ppo:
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
