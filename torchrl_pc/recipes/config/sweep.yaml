# A sweep on Ray Tune over any recipe key: `torchrl-pc sweep [sweep.<key>=...]`.
# Every key, its default and what it means live once, in SweepConfig
# (torchrl_pc/training/sweep.py, registered with hydra as `sweep_schema`). Examples:
#
#   torchrl-pc sweep 'sweep.params={agent.exploration: [ou, gaussian]}' sweep.seeds='[0,1,2]'
#   torchrl-pc sweep sweep.search=random sweep.num_samples=16 \
#       'sweep.params={loss.tau: {low: 0.0005, high: 0.01, log: true}, optim.actor_lr: [1e-4, 1e-3]}'
#   torchrl-pc sweep sweep.address=ray://head:10001 ...      # the same sweep on a cluster
defaults:
  - sweep_schema
  - _self_

sweep:
  # A short budget per trial unless a sweep says otherwise (recipe keys; any can go here).
  overrides:
    - eval.max_wall_time_s=120

hydra:
  run:
    dir: sweeps/${now:%Y-%m-%d}/${now:%H-%M-%S}
  job:
    chdir: false
