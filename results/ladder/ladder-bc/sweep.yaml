name: ladder-bc
description: bc-finetune's step-0 (BC only) policy and scratch sac-her on fetch-place-multigoal
  and fetch-slippery-push, 3 seeds
tasks:
- fetch-place-multigoal
- fetch-slippery-push
methods:
  bc-finetune:
    method: null
    set: {}
  sac-her:
    method: null
    set: {}
seeds: 3
budget:
  env_steps: 2000
  eval_every: 1000
  eval_episodes: 100
  checkpoint_every: 1
resources:
  cpus_per_trial: 1
  max_retries: 1
artifacts: default
