# SAC with the paper's network (phi and the head as a tanh-Gaussian actor, docs/SAC.md) on
# uneven stepping stones, the settings of docs/RESULTS.md section 4: 500 environment steps per
# iteration, batch 128, 500 uniformly random warm-up steps, a 50,000-step replay, evaluation
# (2 episodes) every 2 iterations, stopped after the iteration that crosses 3,000 s. Episodes are
# the task's 40 s (800 policy steps).
description: "SAC with the paper's network on uneven stepping stones, 3,000 s (docs/RESULTS.md section 4)"
algo: sac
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
replay:
  capacity_steps: 50000
eval:
  every: 2
  episodes: 2
train:
  max_iterations: null
  max_wall_s: 3000
  checkpoint_every: 2
