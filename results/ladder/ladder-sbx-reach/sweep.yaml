name: ladder-sbx-reach
description: sac-her on the SBX backend on fetch-reach-stock, 2 seeds x 20k env steps
  (rung 5's reach figure, sbx)
tasks:
- fetch-reach-stock
methods:
  sac-her-sbx:
    method: sac-her
    set:
      backend: sbx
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
