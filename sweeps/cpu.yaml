# Sized for one 2-core machine in under an hour from a fresh cache (an estimate from its parts): collecting
# the 10,000-episode dataset (~3 min at 2 workers' measured 56 episodes/s), training the skill model (20
# epochs, 25-84 s each measured, by load), then the 12 trials, 23 min measured with both artifacts cached. What it can say at this
# scale: whether skills from the 10,000-episode demonstration set give ReSkill early successes on Slippery
# Push where flat PPO from scratch has none, whether the residual matters in the first 150k steps, how
# often early skills are "meaningful", and how far the shift hurts the scripted push controller itself.
# What it cannot say: anything about asymptotic performance (the paper trains ~10x longer, 5 seeds, 4 tasks)
# or the 3-5x sample-efficiency claim. The skill model trains 20 epochs, not the paper's 200 (~80 s an
# epoch on one core here).
name: cpu
description: Slippery Push, ReSkill vs no-residual vs PPO vs scripted, 3 seeds x 150k env steps
tasks: [fetch-slippery-push]
methods:
  reskill: {}
  reskill-no-residual: {}
  ppo: {}
  scripted: {}
seeds: 3
budget: {env_steps: 150_000, eval_every: 10_000, eval_episodes: 10}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: {profile: default, skill_epochs: 20}
