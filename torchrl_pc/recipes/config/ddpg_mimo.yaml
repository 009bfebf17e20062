# DDPG on the high-purity distillation column (eq 7), the paper's MIMO example.
# Starts from the schema's defaults (torchrl_pc/training/config.py, the fast preset) and
# overrides what the column needs.
defaults:
  - train_schema
  - plant: distillation_column   # plant/distillation_column.yaml: tau 75 min, dt 10 min
  - preset: fast
  - override hydra/job_logging: stdout
  - _self_

env:
  setpoints:             # reachable pairs only: y_set = G(0) u_ss, u_ss in the input box
    kind: reachable
    max_spread: 0.5      # |y1 - y2| <= 0.5 (journal)
    values: null         # (a finite sampler's key, e.g. from preset=paper: unused here)
  epsilon: 0.01          # both outputs within 0.01 for the in-band reward (a tighter band
                         # gave a lower IAE: docs/benchmarks/baselines.md)
  reward_units: output   # eq (1) in the outputs' own units, as the column was measured
                         # (its 0-5 box: `box` would halve that band; not measured here)

loss:
  gamma: 0.95            # journal MIMO value

logger:
  exp_name: ddpg_mimo

collector:
  total_frames: 1000000
  trim: true             # collect with the actor inside its trim too (the behaviour policy only;
                         # the critic still learns the bare actor's value): the replay then holds
                         # offset-free steady states (measured with lr_after_solve below:
                         # docs/benchmarks/baselines.md)

optim:
  lr_after_solve: 0.3    # keep learning faster once solved (fast preset: 0.1); fewer later
                         # evaluations stay solved, the kept best-solved policy is better

eval:
  max_wall_time_s: 600   # the issue's budget: solved within 10 minutes on a 2-core CPU
  evals_after_solve: 150 # keep refining (at lr_after_solve x the learning rate) after the first solve,
  keep: best_solved      # and export the solved policy with the lowest IAE (the IAE drifts
                         # between evaluations)
  trim_gain: 0.2         # deploy (and judge, and select) the actor inside an integrating setpoint
                         # trim (torchrl_pc.agents.integral_trim): it removes the weak-direction
                         # droop the bare actor leaves; null: the bare actor

# hydra writes nothing: the recipe picks the run directory (run_dir, the resumed run's, or a
# new outputs/<date>/<time>) after the config is validated, and the run writes config.yaml there.
hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
