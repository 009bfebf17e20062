# @package _global_
# For noisy measurements (the paper's Fig 6): train with output noise and give the policy a
# short history of outputs and inputs, so it can filter instead of reacting to every sample.
# Evaluated, like every preset, on the nominal solved criterion; the noise scenarios of
# recipes/evaluate.py measure what the history buys.
defaults:
  - fast
  - _self_

env:
  output_noise_var: 0.1      # train under the noise of Fig 6a
  reward_on: noise_free      # the simulator scores the true output, not the noisy sample
  history_y: 4               # y_{t-1}..y_{t-4} in the observation
  history_u: 2               # u_{t-1}, u_{t-2}
