# Shift severity on Fetch: where the skills' own demonstrators fail, does the residual recover?
#
# Two severity axes, each a task's shift scaled level by level (task variants BASE@PARAM=VALUE, see
# docs/tasks.md), from no shift to where the noise-free demonstrator fails:
# - Slippery Push's sliding friction: 1.0 (the demonstrations' friction), 0.25 (the released task), then
#   0.2, 0.15, 0.1, 0.05; the noise-free push demonstrator solves 1.00, 0.86, 0.70, 0.50, 0.18, 0.01.
# - Pyramid Stack's big block, half its side in m: 0.035 (the released task), 0.065, 0.08, 0.10, 0.12; the
#   pick-and-place demonstrator solves 1.00, 0.82, 0.67, 0.42, 0.38 (its top rises above the lift height).
# Those figures, and the skills' oracle at each level, are levels.json (experiments/shift_levels.py, 100
# episodes per level on reset seeds 0-99).
#
# Arms: ReSkill and its no-residual ablation, the skills of fetch-place-multigoal (the default profile's
# model, shipped in artifacts/). The residual's gate is the same at every level, the paper preset's: a
# 20,000-step warm-up with the residual closed (w = 0), then w = 1 / (1 + exp(-k (t - C))) with C = 10,000
# env steps after the warm-up and k = 3e-4 (so w ~ 0.05 at 20k, 0.5 at 30k, 0.95 at 40k). The
# no-residual arm keeps w = 0 throughout.
#
# Budget: 300k env steps, 3 seeds: a 0.1-friction probe at 150k left both arms near zero, and ReSkill first
# rose after 110k. About 17 core-minutes per level and seed (both arms), 11 levels x 3 seeds ~9.5 core-hours.
#
#   reskill-bench sweep shift-fetch --out results/shift/fetch
#   python experiments/shift_levels.py shift-fetch --out results/shift/fetch
#   reskill-bench report results/shift/fetch
name: shift-fetch
description: Slippery Push friction and Pyramid Stack block size, scaled until the demonstrators fail; ReSkill vs no residual; 3 seeds x 300k env steps
tasks:
  - fetch-slippery-push@sliding_friction=1.0
  - fetch-slippery-push@sliding_friction=0.25
  - fetch-slippery-push@sliding_friction=0.2
  - fetch-slippery-push@sliding_friction=0.15
  - fetch-slippery-push@sliding_friction=0.1
  - fetch-slippery-push@sliding_friction=0.05
  - fetch-pyramid-stack@big_half=0.035
  - fetch-pyramid-stack@big_half=0.065
  - fetch-pyramid-stack@big_half=0.08
  - fetch-pyramid-stack@big_half=0.1
  - fetch-pyramid-stack@big_half=0.12
methods:
  reskill: {}
  reskill-no-residual: {}
seeds: 3
budget: {env_steps: 300_000, eval_every: 20_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
