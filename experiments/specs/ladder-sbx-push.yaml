# Ladder rung 5 on the SBX backend: sac-her on fetch-push-stock, 2 seeds x 1M env steps (ladder-sac.yaml's
# spec, SAC on SBX). About 6 core-hours a seed on these machines: it runs in pieces; a trial's checkpoint
# (with its replay buffer) in the cache resumes it on the same machine. Needs: pip install -e ".[sbx]".
name: ladder-sbx-push
description: sac-her on the SBX backend on fetch-push-stock, 2 seeds x 1M env steps (rung 5, sbx)
tasks: [fetch-push-stock]
methods:
  sac-her-sbx: {method: sac-her, set: {backend: sbx}}
seeds: 2
budget: {env_steps: 1_000_000, eval_every: 50_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
