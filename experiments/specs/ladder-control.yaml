# Ladder rung 2: ReSkill without the residual on the no-shift control task (the demonstrations' physics and
# start state, the released fixed goal). Skills that reproduce their demonstrations should solve it: the
# target is >= 60 % final success within 300k env steps. ~6 min a trial on one core once the artifacts exist.
name: ladder-control
description: reskill-no-residual on fetch-push-control, 3 seeds x 300k env steps (learnability rung 2)
tasks: [fetch-push-control]
methods:
  reskill-no-residual: {}
seeds: 3
budget: {env_steps: 300_000, eval_every: 20_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
