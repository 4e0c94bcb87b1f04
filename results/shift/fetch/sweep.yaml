name: shift-fetch
description: Slippery Push friction and Pyramid Stack block size, scaled until the
  demonstrators fail; ReSkill vs no residual; 3 seeds x 300k env steps
tasks:
- fetch-slippery-push@sliding_friction=1.0
- fetch-slippery-push@sliding_friction=0.25
- fetch-slippery-push@sliding_friction=0.2
- fetch-slippery-push@sliding_friction=0.15
- fetch-slippery-push@sliding_friction=0.1
- fetch-slippery-push@sliding_friction=0.05
- fetch-pyramid-stack@big_half=0.035
- fetch-pyramid-stack@big_half=0.065
- fetch-pyramid-stack@big_half=0.08
- fetch-pyramid-stack@big_half=0.1
- fetch-pyramid-stack@big_half=0.12
methods:
  reskill:
    method: null
    set: {}
  reskill-no-residual:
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
