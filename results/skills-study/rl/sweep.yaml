name: skills-study-rl
description: reskill vs reskill-no-prior on Slippery Push with the 200-epoch released-beta
  skill model; 3 seeds x 100k
tasks:
- fetch-slippery-push
methods:
  reskill:
    method: null
    set:
      skills.beta: 1.0e-08
      skills.kl_reduction: sum
  reskill-no-prior:
    method: null
    set:
      skills.beta: 1.0e-08
      skills.kl_reduction: sum
seeds: 3
budget:
  env_steps: 100000
  eval_every: 10000
  eval_episodes: 20
  checkpoint_every: 1
resources:
  cpus_per_trial: 1
  max_retries: 1
artifacts:
  profile: default
  dataset_episodes: null
  dataset_workers: null
  skill_epochs: 200
  seed: null
  episode_end: null
  noise_period: null
