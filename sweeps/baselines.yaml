# ReSkill against every baseline on the four Fetch tasks. At this budget: a cluster job.
name: baselines
description: ReSkill vs SPiRL, PARROT, HAC, BC + fine-tune, SAC, SAC+HER, PPO and the scripted controllers
tasks: [fetch-slippery-push, fetch-table-cleanup, fetch-pyramid-stack, fetch-complex-hook]
methods:
  reskill: {}
  spirl: {}
  parrot: {}
  hac: {}
  bc-finetune: {}
  sac: {}
  sac-her: {}
  ppo: {}
  scripted: {}
seeds: 5
budget: {env_steps: 1_000_000, eval_every: 20_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
