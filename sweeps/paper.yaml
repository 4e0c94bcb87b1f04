# The paper's protocol at its published scale: four Fetch tasks, ReSkill and its ablations against SPiRL
# and every baseline, skills from 40,000-episode datasets trained for 200 epochs, 5 seeds.
# Meant for a cluster: `reskill-bench sweep paper.yaml --address HEAD:6379` with results and
# $RESKILL_BENCH_CACHE on shared storage.
name: paper
description: the paper's protocol at full scale (cluster)
tasks: [fetch-slippery-push, fetch-table-cleanup, fetch-pyramid-stack, fetch-complex-hook]
methods:
  reskill: {}
  reskill-no-residual: {}
  reskill-no-prior: {}
  spirl: {}
  parrot: {}
  hac: {}
  bc-finetune: {}
  sac: {}
  sac-her: {}
  ppo: {}
  scripted: {}
seeds: 5
budget: {env_steps: 1_000_000, eval_every: 20_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 2}
artifacts: paper
