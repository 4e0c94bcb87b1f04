name: ladder-sbx-bc
description: bc-finetune (SAC on SBX) at step 0 on fetch-slippery-push, 3 seeds x
  100 eval episodes (rung 11, sbx)
tasks:
- fetch-slippery-push
methods:
  bc-finetune-sbx:
    method: bc-finetune
    set:
      sac.backend: sbx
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
