# Ladder rung 5's affordable figure on the SBX backend (backend=sbx, baselines/sac_backend.py): sac-her on
# fetch-reach-stock, 2 seeds x 20k, the same spec as ladder-sac-reach.yaml but for the backend. Needs the
# optional extra: pip install -e ".[sbx]".
name: ladder-sbx-reach
description: sac-her on the SBX backend on fetch-reach-stock, 2 seeds x 20k env steps (rung 5's reach figure, sbx)
tasks: [fetch-reach-stock]
methods:
  sac-her-sbx: {method: sac-her, set: {backend: sbx}}
seeds: 2
budget: {env_steps: 20_000, eval_every: 2_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
