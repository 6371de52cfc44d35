# PI-ARS on uneven stepping stones at a scale one 2-core machine runs (the `quick` preset).
# 8 antithetic directions per iteration (16 episodes), the top 4 in the step; every rollout
# feeds the replay buffer; 2 PI steps per iteration. Episodes end at 10 s (200 policy steps).
description: "PI-ARS on uneven stepping stones at one 2-core machine's scale (8 directions, 800 episodes)"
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
  max_episodes: 800
  checkpoint_every: 5
