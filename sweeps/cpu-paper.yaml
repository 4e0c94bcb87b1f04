# The CPU sweep on the paper's claims: the four Fetch tasks (Slippery Push, Table Cleanup and Pyramid Stack
# with skills from fetch-place-multigoal; Complex Hook with skills from fetch-hook), ReSkill, its two
# ablations and every baseline, 3 seeds.
#
# Budget: 100k env steps a trial, chosen so the whole sweep fits about 16 core-hours on these machines.
# Measured single-core speeds here (steps/s): reskill ~460, reskill-no-residual ~815, ppo ~440, sac-her /
# parrot / bc-finetune (SAC, one update per env step) ~100-150, hac ~45-90. At 100k steps a (task, seed)
# costs about 80 core-minutes (hac ~25, each SAC-based method ~13, the rest 2-4 each), so 9 of them
# ~12 core-hours, plus the shared artifacts (one dataset, skill model, SPiRL model, PARROT flow and BC
# policy, all from fetch-place-multigoal: ~1 core-hour from a fresh cache). 150k would need ~18.
# What the budget rules out: asymptotic performance (the paper trains 1-2M steps a run) and any
# steps-to-threshold ratio beyond 100k; the ladder's 1M-step rung 3 is the longer ReSkill run.
#
# Measured once running (two trials sharing the two cores, first 13 trials): reskill and its ablations
# ~3 min a trial, spirl ~4.5 min, parrot ~45 min (30-48 env steps/s, not the ~100-150 of a free core). At
# that rate the SAC-based methods alone take ~20 core-hours, so the sweep runs over its 16-hour plan.
#
# Later (two trials sharing the two cores; Slippery Push, wall time at 100k from each run's metrics.csv):
# parrot 40-45 min (seed 2 161 min, 90 of them between 30k and 40k), sac-her 67-94, bc-finetune 57-62,
# hac 50-54. SB3's SAC update (batch 256, 256x256 actor and critics) is ~20-30 ms of CPU.
#
# In all (90 trials, each run's wall_s at 100k): 35.7 core-hours, over twice the plan; parrot, sac-her
# and bc-finetune 26.6 of them, hac 6.3, the other six methods 2.8.
#
# Commits: the first 56 trials ran at 97d3e41 (each trial's provenance.json records the commit of its last
# segment), the other 34 at 2183ada. A rerun of bc-finetune must be at or after 952dfa2: there BC trains
# its own 40 epochs instead of the profile's 8 (0.17 -> 0.48 on its demonstration task, docs/methods.md).
# Nothing a trial of this sweep computes changed between those commits otherwise.
#
# Complex Hook (added after the first 90 trials): its own artifacts, from fetch-hook (dataset, skill model,
# SPiRL model, PARROT flow, BC policy); a 100-step horizon, stepping at ~0.6-0.7x of Slippery Push.
#
# Resumable from committed results on a fresh clone: complete trials are skipped; the dataset is rebuilt
# byte-identically from its key; the trained models are imported from results/cpu-paper/artifacts/.
name: cpu-paper
description: Slippery Push, Table Cleanup, Pyramid Stack, Complex Hook; ReSkill, ablations and every baseline; 3 seeds x 100k env steps
tasks: [fetch-slippery-push, fetch-table-cleanup, fetch-pyramid-stack, fetch-complex-hook]
methods:
  reskill: {}
  reskill-no-residual: {}
  reskill-no-prior: {}
  spirl: {}
  parrot: {}
  sac-her: {}
  bc-finetune: {}
  hac: {}
  ppo: {}
  scripted: {}
seeds: 3
budget: {env_steps: 100_000, eval_every: 10_000, eval_episodes: 20}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
