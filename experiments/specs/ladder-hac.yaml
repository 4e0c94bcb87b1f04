# Ladder, HAC's rung: >= 90 % final success on stock FetchReach-v4 within 100k env steps, and its figure at
# the same budget on the no-shift control task. HAC steps ~50-90 env steps/s here (two levels of TD3-style
# updates per episode), so a trial costs ~20-35 min on one core: 2 seeds.
name: ladder-hac
description: hac on fetch-reach-stock and fetch-push-control, 2 seeds x 100k env steps (baseline sanity rung)
tasks: [fetch-reach-stock, fetch-push-control]
methods:
  hac: {}
seeds: 2
budget: {env_steps: 100_000, eval_every: 10_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
