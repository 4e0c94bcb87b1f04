# The robosuite port's first results: skills from scripted pick-and-place demonstrations on the Panda (OSC
# position control, 20 Hz), transferred to the low-friction pick-and-place and to the pick-and-place with a
# fixed box across the cube-goal line. 100-step episodes, 10-step skills. robosuite is slow here, so the
# budget is small: 12 trained trials of 20k env steps and the scripted rows. The 1,000-episode dataset took
# ~70 min of one core (about 24 env steps/s with the demonstrator and the OSC controller) and the 10-epoch
# skill model 7 min; the model is shipped in results/ports-robosuite/artifacts/, so a fresh machine starts
# at the trials. Enough to show whether the port runs end to end and the skills act sensibly, not to rank
# methods. The paper's gate keeps the residual off for 20k env steps, this whole budget (a first run of the
# sweep had reskill and reskill-no-residual give the same curves on the obstacle task), so ReSkill's gate is
# compressed to it: open after the first 4k-step rollout, half-way at 10k, over 0.95 from 16k. The
# high level is the same in both arms (the warm-up and gate act on the residual alone).
name: ports-robosuite
description: robosuite slippery and obstacle pick-and-place; ReSkill, no-residual, SAC+HER, scripted; 2 seeds x 20k env steps
tasks: [robosuite-slippery-pick-place, robosuite-obstacle-pick-place]
methods:
  reskill: {set: {warmup_steps: 4000, gate_C: 6000.0, gate_k: 5.0e-4}}
  reskill-no-residual: {}
  sac-her: {}
  scripted: {}
seeds: 2
budget: {env_steps: 20_000, eval_every: 5_000, eval_episodes: 10}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: {profile: default, dataset_episodes: 1000, skill_epochs: 10}
