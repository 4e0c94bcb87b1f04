# The skill-model study's RL check (results/skills-study/README.md): ReSkill against its isotropic-prior
# ablation on the study's model closest to the paper's contrast, the released beta (1e-8 on a summed KL)
# trained for the paper's 200 epochs (static meaningful skills: prior 0.41, N(0, I) 0.23). The trials reuse
# the study's store entry (the same settings and artifact profile), so nothing is trained offline.
#
#   reskill-bench sweep experiments/specs/skills-study-rl.yaml --out results/skills-study/rl --parallel 2
#   reskill-bench report results/skills-study/rl
name: skills-study-rl
description: reskill vs reskill-no-prior on Slippery Push with the 200-epoch released-beta skill model; 3 seeds x 100k
tasks: [fetch-slippery-push]
methods:
  reskill: {set: {skills.beta: 1.0e-8, skills.kl_reduction: sum}}
  reskill-no-prior: {set: {skills.beta: 1.0e-8, skills.kl_reduction: sum}}
seeds: 3
budget: {env_steps: 100_000, eval_every: 10_000, eval_episodes: 20}
artifacts: {profile: default, skill_epochs: 200}
resources: {cpus_per_trial: 1, max_retries: 1}
