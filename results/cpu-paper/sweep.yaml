name: cpu-paper
description: Slippery Push, Table Cleanup, Pyramid Stack; ReSkill, ablations and every
  baseline; 3 seeds x 100k env steps
tasks:
- fetch-slippery-push
- fetch-table-cleanup
- fetch-pyramid-stack
methods:
  reskill:
    method: null
    set: {}
  reskill-no-residual:
    method: null
    set: {}
  reskill-no-prior:
    method: null
    set: {}
  spirl:
    method: null
    set: {}
  parrot:
    method: null
    set: {}
  sac-her:
    method: null
    set: {}
  bc-finetune:
    method: null
    set: {}
  hac:
    method: null
    set: {}
  ppo:
    method: null
    set: {}
  scripted:
    method: null
    set: {}
seeds: 3
budget:
  env_steps: 100000
  eval_every: 10000
  eval_episodes: 20
  checkpoint_every: 1
resources:
  cpus_per_trial: 1
  max_retries: 1
artifacts: default
