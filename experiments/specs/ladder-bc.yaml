# Ladder, BC rungs: the behaviour-cloned policy alone (the step-0 evaluation of bc-finetune, before any RL)
# on the demonstration task fetch-place-multigoal (target: >= 80 % of the demonstrators' success) and on
# fetch-slippery-push (target: >= 20 % and >= twice scratch SAC's step-0 figure, hence the sac-her row). The
# few RL steps after step 0 only make the trials complete; the rungs read the step-0 evaluation.
name: ladder-bc
description: bc-finetune's step-0 (BC only) policy and scratch sac-her on fetch-place-multigoal and fetch-slippery-push, 3 seeds
tasks: [fetch-place-multigoal, fetch-slippery-push]
methods:
  bc-finetune: {}
  sac-her: {}
seeds: 3
budget: {env_steps: 2_000, eval_every: 1_000, eval_episodes: 100}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
