name: shift-metaworld
description: Meta-World push with its sliding friction scaled until the expert fails;
  ReSkill vs no residual; 5 seeds x 50k env steps
tasks:
- metaworld-slippery-push@friction_scale=1.0
- metaworld-slippery-push@friction_scale=0.5
- metaworld-slippery-push@friction_scale=0.35
- metaworld-slippery-push@friction_scale=0.25
- metaworld-slippery-push@friction_scale=0.15
- metaworld-slippery-push@friction_scale=0.1
methods:
  reskill:
    method: null
    set: {}
  reskill-no-residual:
    method: null
    set: {}
seeds: 5
budget:
  env_steps: 50000
  eval_every: 10000
  eval_episodes: 20
  checkpoint_every: 1
resources:
  cpus_per_trial: 1
  max_retries: 1
artifacts:
  profile: default
  dataset_episodes: 2000
  dataset_workers: null
  skill_epochs: 10
  seed: null
  episode_end: null
  noise_period: null
