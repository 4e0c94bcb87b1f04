# Ladder, SAC + HER's affordable figure: >= 90 % final success on stock FetchReach-v4 (fetch-reach-stock)
# within 20k env steps, with the sweeps' SAC settings (learning starts at 5k, one update per env step).
# Rung 5's FetchPush target needs ~1M env steps, 10-12 core-hours a trial here; FetchReach is the Fetch task
# where HER is known to work within a few thousand updates, so this tells a broken SAC + HER from a slow one
# in ~15 min a trial. Evaluated every 2k to show when it learns.
name: ladder-sac-reach
description: sac-her on fetch-reach-stock, 2 seeds x 20k env steps (baseline sanity figure for rung 5)
tasks: [fetch-reach-stock]
methods:
  sac-her: {}
seeds: 2
budget: {env_steps: 20_000, eval_every: 2_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
