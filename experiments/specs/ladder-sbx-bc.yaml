# Ladder rung 11 on the SBX backend: bc-finetune's step-0 policy on fetch-slippery-push with its SAC learner
# on SBX (the cloned weights are copied into SBX's actor). Same budget as ladder-bc.yaml; the BC policy is the
# default profile's, shipped in results/cpu-paper/artifacts/. Needs: pip install -e ".[sbx]".
name: ladder-sbx-bc
description: bc-finetune (SAC on SBX) at step 0 on fetch-slippery-push, 3 seeds x 100 eval episodes (rung 11, sbx)
tasks: [fetch-slippery-push]
methods:
  bc-finetune-sbx: {method: bc-finetune, set: {sac.backend: sbx}}
seeds: 3
budget: {env_steps: 2_000, eval_every: 1_000, eval_episodes: 100}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
