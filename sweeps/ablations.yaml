# ReSkill against its ablations on the paper's four Fetch tasks (the paper's ablation table).
# At this budget one trial is hours on one core: run it on a cluster (--address) or trim it.
name: ablations
description: ReSkill vs no-residual vs no-prior on the four Fetch downstream tasks
tasks: [fetch-slippery-push, fetch-table-cleanup, fetch-pyramid-stack, fetch-complex-hook]
methods:
  reskill: {}
  reskill-no-residual: {}
  reskill-no-prior: {}
seeds: 5
budget: {env_steps: 1_000_000, eval_every: 20_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
