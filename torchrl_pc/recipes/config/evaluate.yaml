defaults:
  - override hydra/job_logging: stdout
  - _self_
run: null            # the run directory to evaluate (holds policy.pt2 and summary.json)
scenarios: null      # list of scenario names; null: every scenario that fits the plant
model_error: false   # true: add the "Model error" table (torchrl_pc.evaluation.model_error)
mpc_horizon: null    # MPC prediction horizon (steps); null: 10 for the paper's plants, else
                     # from the plant's dead time and lag (evaluation.criterion.mpc_horizon_for)
logger:
  backend: none      # none | wandb (offline) | csv | tensorboard
  mode: offline
  project: torchrl-pc
  exp_name: evaluate
# hydra writes nothing: the report goes to <run>/report/ once the run is found.
hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
