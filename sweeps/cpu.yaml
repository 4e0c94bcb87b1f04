# Sized for one 2-core machine in about an hour (measured: see results/cpu/). What it can say at this
# scale: whether skills from the 10,000-episode demonstration set give ReSkill early successes on Slippery
# Push where flat PPO from scratch has none, whether the residual matters in the first 100k steps, how
# often early skills are "meaningful", and how far the shift hurts the scripted push controller itself.
# What it cannot say: anything about asymptotic performance (the paper trains ~10x longer, 5 seeds, 4 tasks)
# or the 3-5x sample-efficiency claim. The skill model trains 20 epochs, not the paper's 200 (~80 s an
# epoch on one core here).
name: cpu
description: Slippery Push, ReSkill vs no-residual vs PPO vs scripted, 2 seeds x 100k env steps
tasks: [fetch-slippery-push]
methods:
  reskill: {}
  reskill-no-residual: {}
  ppo: {}
  scripted: {}
seeds: 2
budget: {env_steps: 100_000, eval_every: 10_000, eval_episodes: 10}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: {profile: default, skill_epochs: 20}
