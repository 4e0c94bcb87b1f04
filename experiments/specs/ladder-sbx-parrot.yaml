# Ladder rung 9 on the SBX backend: parrot on fetch-push-control, as in ladder-baselines.yaml (300k env
# steps), with SAC on SBX. The PARROT flow is the default profile's, shipped in results/cpu-paper/artifacts/.
# Needs: pip install -e ".[sbx]".
name: ladder-sbx-parrot
description: parrot (SAC on SBX) on fetch-push-control, 2 seeds x 300k env steps (rung 9, sbx)
tasks: [fetch-push-control]
methods:
  parrot-sbx: {method: parrot, set: {backend: sbx}}
seeds: 2
budget: {env_steps: 300_000, eval_every: 20_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
