# DDPG on the paper machine (SISO). Every key, its default and what it means live once, in
# the typed schema torchrl_pc/training/config.py (one dataclass per section, registered with
# hydra as `train_schema`; `torchrl-pc keys` prints them); this file and preset/*.yaml only override values, and a misspelt
# key fails at composition. `torchrl-pc train --cfg job` prints the composed config.
# `preset=paper` switches to the journal's hyperparameters (see preset/paper.yaml).
# Any key can be overridden on the command line, e.g. `torchrl-pc train seed=3`.
defaults:
  - train_schema
  - plant: paper_machine   # plant=<name>: any file in plant/ (the catalogue); or plant.tf=...
  - preset: fast
  - override hydra/job_logging: stdout
  - _self_

logger:
  exp_name: ddpg_siso

# hydra writes nothing: the recipe picks the run directory (run_dir, the resumed run's, or a
# new outputs/<date>/<time>) after the config is validated, and the run writes config.yaml there.
hydra:
  run:
    dir: .
  output_subdir: null
  job:
    chdir: false
