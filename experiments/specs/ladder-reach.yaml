# Ladder, flat baselines' rung on stock FetchReach-v4 (fetch-reach-stock): PPO >= 90 % final success within
# 200k env steps. ~5 min a trial on one core.
name: ladder-reach
description: ppo on fetch-reach-stock, 3 seeds x 200k env steps (baseline sanity rung)
tasks: [fetch-reach-stock]
methods:
  ppo: {}
seeds: 3
budget: {env_steps: 200_000, eval_every: 10_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
