# @package _global_
# The journal's hyperparameters (Spielberg et al. 2019; FACTS.md), side by side with the
# fast defaults (the schema, torchrl_pc/training/config.py). Why each default differs: docs/recipes.md.
# Keys not named here keep the schema's defaults.
env:
  num_envs: 1            # one plant, as in the paper (fast: 64 in parallel)
  reward: paper
  reward_c: 5.0          # not given in the paper
  epsilon: 0.01          # journal
  reward_on: measured
  max_steps: 200
  settle_steps: 5
  setpoints:             # the journal's half-integer setpoints
    kind: finite
    values: [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5, 6.0, 6.5, 7.0, 7.5, 8.0, 8.5, 9.0, 9.5, 10.0]
  include_error: false
  history_y: 0
  history_u: 0
  output_noise_var: 0.01 # journal: trained with output noise variance 0.01
  input_noise_var: 0.0

agent:
  actor_hidden: [400, 300]
  critic_hidden: [400, 300]
  actor_batch_norm: true
  critic_batch_norm: true
  critic_action_layer: 1
  action_mode: invert
  invert_margin: 0.0     # eq (5) exactly
  init_scale: 0.003
  exploration: ou
  ou_theta: 0.15
  sigma_init: 0.3        # journal sigma 0.3 of the action scale, "higher variance early"
  sigma_end: 0.05
  sigma_anneal_frames: 50000

loss:
  gamma: 0.99
  loss_function: l2
  target_update: soft
  tau: 0.001
  hard_every: 500

optim:
  actor_lr: 1.0e-4
  critic_lr: 1.0e-4
  critic_weight_decay: 1.0e-4
  grad_clip: null
  lr_after_solve: 1.0

replay:
  size: 50000
  prioritized: true
  alpha: 0.6
  beta: 0.4
  beta_end: 1.0
  beta_anneal_frames: 100000
  batch_size: 128

collector:
  frames_per_batch: 1    # one update per plant step, as in Algorithm 1
  updates_per_batch: 1
  init_random_frames: 1000
  total_frames: 100000   # 500 episodes x 200 steps

eval:
  every_frames: 2000
  stop_when_solved: true
  evals_after_solve: 0
  max_wall_time_s: null
