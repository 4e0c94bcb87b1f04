# Ladder, SAC + HER's rung: >= 80 % final success on fetch-push-stock (stock FetchPush physics) within 1M
# env steps, the budget in which published SB3 + HER results solve FetchPush. One SAC gradient step per env
# step runs at ~100-150 env steps/s on one core here, so a trial costs ~2-3 h: 2 seeds.
name: ladder-sac
description: sac-her on fetch-push-stock, 2 seeds x 1M env steps (baseline sanity rung)
tasks: [fetch-push-stock]
methods:
  sac-her: {}
seeds: 2
budget: {env_steps: 1_000_000, eval_every: 50_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
