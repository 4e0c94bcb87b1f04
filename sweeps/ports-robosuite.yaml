# The robosuite port's first results: skills from scripted pick-and-place demonstrations on the Panda (OSC
# position control, 20 Hz), transferred to the low-friction pick-and-place and to the pick-and-place with a
# fixed box across the cube-goal line. 100-step episodes, 10-step skills. robosuite steps at ~100 env
# steps/s on one core here, so the budget is small: about an hour on a 2-core machine from a fresh cache (a
# 1,000-episode dataset, a 10-epoch skill model, 12 trained trials of 20k env steps, the scripted rows).
# Enough to show whether the port runs end to end and the skills act sensibly, not to rank methods.
name: ports-robosuite
description: robosuite slippery and obstacle pick-and-place; ReSkill, no-residual, SAC+HER, scripted; 2 seeds x 20k env steps
tasks: [robosuite-slippery-pick-place, robosuite-obstacle-pick-place]
methods:
  reskill: {}
  reskill-no-residual: {}
  sac-her: {}
  scripted: {}
seeds: 2
budget: {env_steps: 20_000, eval_every: 5_000, eval_episodes: 10}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: {profile: default, dataset_episodes: 1000, skill_epochs: 10}
