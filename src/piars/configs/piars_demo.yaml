# `piars demo` (`make demo`): PI-ARS on uneven stepping stones with the quick preset's settings,
# stopped after about 7 minutes of training so that training plus the final video fit in 10
# minutes on 2 cores. The run folder is runs/demo/.
description: "What piars demo / make demo trains: PI-ARS on uneven stepping stones for about 7 minutes"
algo: piars
seed: 0
env:
  id: piars/UnevenSteppingStones-v1
  kwargs: {engine: mujoco}  # engine: pybullet for the paper's engine
  max_episode_steps: 200
policy:
  name: visual
ars:
  variant: V2-t
  num_directions: 8
  top_directions: 4
  step_size: 0.02
  noise_std: 0.02
  noise_table_size: 2000000
  record_fraction: 1.0
pi:
  batch_size: 256
  steps_per_iteration: 2
replay:
  capacity_steps: 20000
eval:
  every: 2
  episodes: 4
train:
  max_iterations: 200
  max_wall_s: 420
  checkpoint_every: 2
