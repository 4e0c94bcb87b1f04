# Shift severity on Meta-World: push-v3's sliding friction scaled level by level, from the stock table to
# where Meta-World's own push expert fails (noise-free, 100 episodes: 0.94 at 1.0, 0.91 at 0.5, 0.61 at 0.35,
# 0.30 at 0.25 (the released slippery push), 0.11 at 0.15, 0.09 at 0.1). Those figures, and the skills'
# oracle per level, are levels.json (experiments/shift_levels.py).
#
# Arms: ReSkill and its no-residual ablation, skills from metaworld-push (the ports-metaworld model: 2,000
# expert episodes, 10 epochs; shipped in artifacts/). The residual's gate is the same at every level, the
# paper preset's: a 20,000-step warm-up with w = 0, then w = 1 / (1 + exp(-k (t - C))), C = 10,000 env
# steps after the warm-up, k = 3e-4. The no-residual arm keeps w = 0 throughout.
#
# Budget: 50k env steps (ports-metaworld's: both arms had settled by then), 5 seeds x 20 evaluation
# episodes. About 10 core-minutes per level and seed (both arms), 6 levels x 5 seeds ~5 core-hours.
#
#   reskill-bench sweep shift-metaworld --out results/shift/metaworld
#   python experiments/shift_levels.py shift-metaworld --out results/shift/metaworld
#   reskill-bench report results/shift/metaworld
name: shift-metaworld
description: Meta-World push with its sliding friction scaled until the expert fails; ReSkill vs no residual; 5 seeds x 50k env steps
tasks:
  - metaworld-slippery-push@friction_scale=1.0
  - metaworld-slippery-push@friction_scale=0.5
  - metaworld-slippery-push@friction_scale=0.35
  - metaworld-slippery-push@friction_scale=0.25
  - metaworld-slippery-push@friction_scale=0.15
  - metaworld-slippery-push@friction_scale=0.1
methods:
  reskill: {}
  reskill-no-residual: {}
seeds: 5
budget: {env_steps: 50_000, eval_every: 10_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: {profile: default, dataset_episodes: 2000, skill_epochs: 10}
