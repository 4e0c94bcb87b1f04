# The Meta-World port on one 2-core machine: skills from push-v3 expert demonstrations (Meta-World's own
# SawyerPushV3Policy plus smooth noise), transferred to the wall (obstacle) and low-friction push, against
# flat PPO and the expert itself. 200-step episodes, 10-step skills (20 skills an episode); ~400 env steps/s.
# Small artifacts and budgets: a CPU-sized check that the port runs end to end, not a result.
name: metaworld
description: Meta-World push-wall and slippery push, ReSkill vs PPO vs the Meta-World expert, CPU-sized
tasks: [metaworld-push-wall, metaworld-slippery-push]
methods:
  reskill: {set: {rollout_steps: 2000, warmup_steps: 2000}}
  ppo: {set: {n_steps: 2000, batch_size: 200}}
  scripted: {}
seeds: 1
budget: {env_steps: 20_000, eval_every: 5_000, eval_episodes: 5}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: {profile: small, dataset_episodes: 500, skill_epochs: 5}
