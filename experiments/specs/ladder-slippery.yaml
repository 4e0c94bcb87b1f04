# Ladder rung 3: ReSkill with and without the residual on the released-equivalent Slippery Push, 1M env
# steps, 3 seeds. Target: ReSkill's final-success IQM >= 0.5, and ReSkill >= no-residual once the gate is
# open. ~25 min a trial on one core (6 trials: ~75 min on 2 cores).
name: ladder-slippery
description: reskill and reskill-no-residual on fetch-slippery-push, 3 seeds x 1M env steps (learnability rung 3)
tasks: [fetch-slippery-push]
methods:
  reskill: {}
  reskill-no-residual: {}
seeds: 3
budget: {env_steps: 1_000_000, eval_every: 50_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
