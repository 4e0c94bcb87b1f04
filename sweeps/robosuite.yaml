# The robosuite port on one 2-core machine: skills from scripted pick-and-place demonstrations on the
# Panda (OSC position control, 20 Hz), transferred to Stack (placement 4.5 cm higher) and the low-friction
# pick-and-place. robosuite steps at ~40 env steps/s, so everything here is tiny: 100-step episodes,
# 10-step skills, a few thousand env steps per trial. Checks the plumbing, says nothing about the methods.
name: robosuite
description: robosuite Stack and slippery pick-and-place, ReSkill vs PPO vs scripted, tiny budgets
tasks: [robosuite-stack, robosuite-slippery-pick-place]
methods:
  reskill: {set: {rollout_steps: 500, warmup_steps: 500}}
  ppo: {set: {n_steps: 500, batch_size: 100}}
  scripted: {}
seeds: 1
budget: {env_steps: 2000, eval_every: 1000, eval_episodes: 3}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: {profile: small, dataset_episodes: 100, skill_epochs: 2}
