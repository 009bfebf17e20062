# @package _global_
# Train for the plant as it really is: every plant of the batched env is a member of the
# model's family, drawn anew at each reset (gain x0.7-1.4 per input, time constants
# x0.6-1.6, dead time -1 to +2 samples: the ranges of the model-error grid of
# torchrl-pc evaluate model_error=true), judged by the family criterion (the nominal plant,
# the gain x dead-time corners, each range's ends and every dead time of the range must all
# settle), with move suppression in
# the reward (an MPC's input-rate weight), which made the learned loop hold the corners
# better in the measurements of docs/model_error.md.
defaults:
  - fast
  - _self_

plant:
  family:
    gain: [0.7, 1.4]
    time: [0.6, 1.6]
    delay: [-1, 2]

env:
  move_penalty: 2.0

eval:
  max_wall_time_s: 300
