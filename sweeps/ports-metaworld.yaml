# The Meta-World port's first results: skills from push-v3 expert demonstrations (Meta-World's own
# SawyerPushV3Policy plus smooth noise), transferred to the wall (an obstacle between object and goal) and
# the low-friction push. 200-step episodes, 10-step skills. Budget: about an hour on a 2-core machine from a
# fresh cache: a 2,000-episode dataset (~400k env steps), a skill model of 10 epochs, then 12 trained trials
# of 50k env steps (ReSkill ~4 min, no-residual ~2, SAC+HER ~8 each on one core) and the expert.
# Enough to show whether the port's skills transfer at all, not to rank methods.
name: ports-metaworld
description: Meta-World push-wall and slippery push; ReSkill, no-residual, SAC+HER, the expert; 2 seeds x 50k env steps
tasks: [metaworld-push-wall, metaworld-slippery-push]
methods:
  reskill: {}
  reskill-no-residual: {}
  sac-her: {}
  scripted: {}
seeds: 2
budget: {env_steps: 50_000, eval_every: 10_000, eval_episodes: 10}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: {profile: default, dataset_episodes: 2000, skill_epochs: 10}
