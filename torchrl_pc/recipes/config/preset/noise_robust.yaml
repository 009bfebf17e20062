# @package _global_
# The controller torchrl-pc evaluate reports (the paper's Fig 4-6): train with output noise
# and give the policy the last 8 outputs and the 8 inputs it commanded, so it can estimate the
# output from its own inputs (the plant forgets its past as 0.6^k) instead of reacting to
# every noisy sample; run episodes to max_steps (no termination at settle) so that holding
# the setpoint is trained, not only reaching it; train the whole budget and keep the solved
# policy with the lowest criterion IAE. Measured in docs/benchmarks/baselines.md.
defaults:
  - fast
  - _self_

env:
  output_noise_var: 0.1      # train under the noise of Fig 6a
  reward_on: noise_free      # the simulator scores the true output, not the noisy sample
  history_y: 8               # y_{t-1}..y_{t-8} in the observation
  history_u: 8               # u_{t-1}..u_{t-8}
  settle_steps: 0            # the paper ends an episode after 5 in-band steps; holding the
                             # setpoint barely enters the data

eval:
  stop_when_solved: false    # train all of collector.total_frames (200k) ...
  keep: best_solved          # ... and keep the solved evaluation with the lowest IAE
