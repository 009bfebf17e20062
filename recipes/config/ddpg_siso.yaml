# DDPG on the paper machine (SISO). Defaults are tuned for speed on a 2-core CPU;
# `preset=paper` switches to the journal's hyperparameters (see preset/paper.yaml).
# Any key can be overridden on the command line, e.g. `python recipes/ddpg_siso.py seed=3`.
defaults:
  - preset: fast
  - _self_

seed: 0                  # seeds torch and the env's own generator
resume: null             # a run directory (or its checkpoint.pt) to continue from
init_from: null          # or a trained run to start from (its networks; fresh replay and optimisers):
                         # online re-learning after a plant change, e.g. plant.gain_scale=2
run_dir: null            # where the run writes; default: hydra's outputs/<date>/<time>

plant:
  name: paper_machine    # catalogue entry: paper_machine | distillation_column
  kwargs: {}             # arguments of the catalogue factory (e.g. {tau: 75.0, dt: 10.0})
  tf: null               # or your own plant: {num: [...], den: [...], dt: 1.0} (discrete)
                         #   or {num, den, sample_time: 1.0} (continuous, zero-order hold)
  u_bounds: null         # [low, high]; required with tf, else the catalogue's
  y_bounds: null
  gain_scale: 1.0        # multiplies the plant's gain (B and D); 2: the journal's plant change

logger:
  backend: wandb         # wandb | csv | tensorboard | none
  mode: offline          # wandb mode; `wandb sync <run_dir>/wandb/offline-run-*` uploads later
  project: torchrl-pc
  exp_name: ddpg_siso

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  job:
    chdir: false
