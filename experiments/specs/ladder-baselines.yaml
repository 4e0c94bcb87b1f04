# Ladder, baseline rungs on the no-shift control task: SPiRL and PARROT from the same demonstrations and
# artifact profile as ReSkill's rung 2 (ladder-control.yaml), >= 50 % final success within 300k env
# steps each. ~8-10 min a trial on one core once the artifacts exist.
name: ladder-baselines
description: spirl and parrot on fetch-push-control, 3 seeds x 300k env steps (baseline sanity rungs)
tasks: [fetch-push-control]
methods:
  spirl: {}
  parrot: {}
seeds: 3
budget: {env_steps: 300_000, eval_every: 20_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
