# Ladder, the scripted row: each Fetch task's own demonstrator (noise-free) on the task, 100 evaluation
# episodes per seed. Nothing learns, so a short budget only makes the trial complete.
name: ladder-scripted
description: scripted demonstrators on every Fetch task that has one, 3 seeds x 100 eval episodes
tasks: [fetch-place-multigoal, fetch-hook, fetch-slippery-push, fetch-push-control, fetch-table-cleanup,
        fetch-pyramid-stack, fetch-complex-hook]
methods:
  scripted: {}
seeds: 3
budget: {env_steps: 1_000, eval_every: 1_000, eval_episodes: 100}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
