# Ladder rung 4: the paper's meaningful-skill comparison, measured on the skills the agents themselves
# execute in their first 20k env steps of RL (the block moves > 1 cm during the skill), with the flow prior
# (reskill) and without it (reskill-no-prior: the high level acts in z, so early skills are z ~ N(0, I)),
# for the paper and the released skill configs. No residual: the gate would not open in 20k steps anyway.
# "released" rows: the released skill model's beta (1e-8 on a summed KL), decoder (128-64-32, BatchNorm,
# LeakyReLU, sees velocities) and flow lr 1e-3, trained with the default profile's epochs and lr; the agent
# stays the paper preset's, so only the skill space differs between the two pairs.
name: ladder-meaningful
description: meaningful skills in the first 20k env steps, flow prior vs isotropic, paper and released skill configs
tasks: [fetch-slippery-push]
methods:
  prior-paper: {method: reskill-no-residual, set: {meaningful_steps: 20000}}
  isotropic-paper: {method: reskill-no-residual, set: {meaningful_steps: 20000, prior: none}}
  prior-released: {method: reskill-no-residual, set: {meaningful_steps: 20000, skills.beta: 1.0e-8, skills.kl_reduction: sum, skills.decoder_hidden: [128, 64, 32], skills.decoder_activation: leaky_relu, skills.decoder_batchnorm: true, skills.decoder_velocities: true, skills.flow_lr: 1.0e-3}}
  isotropic-released: {method: reskill-no-residual, set: {meaningful_steps: 20000, prior: none, skills.beta: 1.0e-8, skills.kl_reduction: sum, skills.decoder_hidden: [128, 64, 32], skills.decoder_activation: leaky_relu, skills.decoder_batchnorm: true, skills.decoder_velocities: true, skills.flow_lr: 1.0e-3}}
seeds: 3
budget: {env_steps: 20_000, eval_every: 10_000, eval_episodes: 10}
resources: {cpus_per_trial: 1, max_retries: 1}
artifacts: default
