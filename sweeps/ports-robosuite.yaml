# The robosuite port's first results: skills from scripted pick-and-place demonstrations on the Panda (OSC
# position control, 20 Hz), transferred to the low-friction pick-and-place and to the pick-and-place with a
# fixed box across the cube-goal line. 100-step episodes, 10-step skills. robosuite is slow here, so the
# budget is small: 12 trained trials of 20k env steps and the scripted rows. The 1,000-episode dataset took
# ~70 min of one core (about 24 env steps/s with the demonstrator and the OSC controller) and the 10-epoch
# skill model 7 min; the model is shipped in results/ports-robosuite/artifacts/, so a fresh machine starts
# at the trials. Enough to show whether the port runs end to end and the skills act sensibly, not to rank
# methods.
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
