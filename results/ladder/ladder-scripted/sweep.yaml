name: ladder-scripted
description: scripted demonstrators on every Fetch task that has one, 3 seeds x 100
  eval episodes
tasks:
- fetch-place-multigoal
- fetch-hook
- fetch-slippery-push
- fetch-push-control
- fetch-table-cleanup
- fetch-pyramid-stack
- fetch-complex-hook
methods:
  scripted:
    method: null
    set: {}
seeds: 3
budget:
  env_steps: 1000
  eval_every: 1000
  eval_episodes: 100
  checkpoint_every: 1
resources:
  cpus_per_trial: 1
  max_retries: 1
artifacts: default
