# @package _global_
# Recipe defaults: chosen for wall time on a 2-core CPU (measured in benchmarks/time_to_solve.py).
env:
  num_envs: 64           # plants stepped in parallel (one tensor op)
  reward: paper          # eq (1)
  reward_c: 5.0          # in-band reward c (the paper leaves it open)
  reward_precision: 0.0  # in-band slope (0: eq (1) exactly, flat in the band)
  epsilon: 0.01          # band half-width of eq (1), the journal's value: inside the band the
                         # reward is flat, so the band sets the offset the policy leaves; 0.05
                         # left offsets the criterion (final |e| <= 0.02) fails
  reward_on: measured     # measured | noise_free
  max_steps: 200         # episode truncation (paper)
  settle_steps: 5        # terminate after 5 consecutive in-band steps (paper)
  setpoints: null        # default: integers in the y bounds (paper: 0..10)
  include_error: false   # observation <y, y_set> (paper)
  history_y: 0
  history_u: 0
  output_noise_var: 0.0
  input_noise_var: 0.0

agent:
  actor_hidden: [64, 64]       # small nets update 2-3x faster than 400-300 on a CPU
  critic_hidden: [64, 64]
  actor_batch_norm: false      # the paper batch-normalises; measured slower here (notebooks/)
  critic_batch_norm: false
  critic_action_layer: 0       # the action joins at the input: 3x faster to solve than DDPG's
                               # layer 1 here (benchmarks/time_to_solve.py; preset paper uses 1)
  action_mode: invert          # inverting gradients, eq (5)
  invert_margin: 0.1           # widen eq (5)'s bounds by 10 % of the range each side
  init_scale: 0.003            # final layers U[-3e-3, 3e-3]
  max_move: null               # velocity-form actor (u_{t-1} + move), fraction of range per step
  exploration: ou              # Ornstein-Uhlenbeck noise (paper)
  ou_theta: 0.15
  sigma_init: 0.1              # OU sigma as a fraction of the action range, annealed ...
  sigma_end: 0.02              # ... linearly down to this ...
  sigma_anneal_frames: 50000   # ... over this many frames

loss:
  gamma: 0.9             # shorter horizon than the paper's 0.99: the plant settles in ~10 steps
  loss_function: l2
  target_update: soft    # soft (tau) | hard (copy every hard_every updates, the paper's text)
  tau: 0.002             # slow targets: stability after the first solve 0.88 -> 0.98 (5 seeds)
  hard_every: 500

optim:
  actor_lr: 1.0e-3
  critic_lr: 1.0e-3
  critic_weight_decay: 0.0
  grad_clip: null
  lr_after_solve: 0.1    # scale both learning rates once the criterion first holds: keeps a
                         # solved policy solved (benchmarks/time_to_solve.py --stability 20)

replay:
  size: 100000
  prioritized: true      # prioritized experience replay (paper)
  alpha: 0.6
  beta: 0.4              # importance-sampling exponent, annealed to beta_end
  beta_end: 1.0
  beta_anneal_frames: 50000
  batch_size: 128

collector:
  frames_per_batch: 256      # 4 steps of the 64 plants per collection
  updates_per_batch: 32      # update-to-data ratio 1/8
  init_random_frames: 1024   # random-policy transitions before learning (Algorithm 1, line 2)
  total_frames: 200000
  trim: false                # collect with the actor inside the eval trim (needs eval.trim_gain)

eval:
  every_frames: 1024         # evaluate the solved criterion this often (~50 ms each)
  stop_when_solved: true     # stop at the first solved evaluation ...
  evals_after_solve: 0       # ... after this many more evaluations (stability measurement)
  max_wall_time_s: null
  figure_every: 10           # log a step-response figure every this many evaluations (and at solves)
  keep: last_solved          # policy.pt: the last solved evaluation's actor, or best_solved (lowest IAE)
  policy: live               # evaluate/export the live actor, or `target` (the Polyak-averaged one)
  sigma_after_solve: null    # cap the exploration sigma once solved (0.02: no gain in stability)
  trim_gain: null            # judge the actor inside an integrating setpoint trim with this gain per
  trim_window: 0.1           # sample (null: the bare actor), integrating only while |e| <= window
