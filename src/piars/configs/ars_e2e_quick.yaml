# End-to-end ARS (ARS over the whole network, phi and head, no PI) on uneven stepping stones,
# the PI-ARS quick preset's budget and settings otherwise: 8 antithetic directions per iteration
# (16 episodes), the top 4 in the step. Episodes end at 10 s (200 policy steps).
description: "End-to-end ARS (no PI) on uneven stepping stones, the PI-ARS quick budget (8 directions, 800 episodes)"
algo: ars_e2e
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
  noise_table_size: 20000000
  record_fraction: 0.0
eval:
  every: 2
  episodes: 4
train:
  max_episodes: 800
  checkpoint_every: 5
