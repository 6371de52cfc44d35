# PI-SAC: SAC (sac_stones) plus the PI losses on the same encoder, one PI step (batch 128,
# k = 5) every 2 SAC gradient steps, on uneven stepping stones; the settings of docs/RESULTS.md
# section 4. Episodes are the task's 40 s (800 policy steps).
description: "PI-SAC (SAC + the PI losses) on uneven stepping stones, 3,000 s (docs/RESULTS.md section 4)"
algo: pisac
seed: 0
env:
  id: piars/UnevenSteppingStones-v1
  max_episode_steps: 800
policy:
  name: visual
sac:
  steps_per_iteration: 500
  batch_size: 128
  learning_starts: 500
  pi_every: 2
pi:
  batch_size: 128
replay:
  capacity_steps: 50000
eval:
  every: 2
  episodes: 2
train:
  max_iterations: null
  max_wall_s: 3000
  checkpoint_every: 2
