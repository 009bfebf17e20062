# @package _global_
# For a real plant, where interactions cost more than compute: few plants, many updates per
# transition (update-to-data ratio 1), frequent evaluation. Everything else as preset/fast.yaml.
defaults:
  - fast
  - _self_

env:
  num_envs: 8                # plants stepped in parallel

agent:
  sigma_anneal_frames: 5000  # exploration annealed over the short budget

replay:
  beta_anneal_frames: 5000

collector:
  frames_per_batch: 32       # 4 steps of the 8 plants per collection
  updates_per_batch: 32      # update-to-data ratio 1
  init_random_frames: 256    # random-policy transitions before learning (Algorithm 1, line 2)

eval:
  every_frames: 256          # evaluate the solved criterion this often
