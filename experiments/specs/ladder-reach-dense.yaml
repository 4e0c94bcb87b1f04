# Ladder rung 6's second figure: PPO on FetchReachDense-v4 (fetch-reach-dense-stock), the dense-reward twin of
# the rung's sparse FetchReach. It separates "PPO cannot learn from the sparse reward in 200k steps" from "this
# PPO is broken". 2 seeds x 100k env steps, ~10 min a trial on one core.
name: ladder-reach-dense
description: ppo on fetch-reach-dense-stock, 2 seeds x 100k env steps (rung 6's dense-reward figure)
tasks: [fetch-reach-dense-stock]
methods:
  ppo: {}
seeds: 2
budget: {env_steps: 100_000, eval_every: 10_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
