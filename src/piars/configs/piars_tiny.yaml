# One PI-ARS iteration of two 3-step rollouts on the easy stepping stones (-v1, a few seconds): a
# real run folder, with a checkpoint and a replay buffer, for the tests of eval, render, export
# and deploy and for benchmarks/deploy_latency.py. PyTorch's initialisation, every layer random,
# so that the images move the command.
description: "one PI-ARS iteration of two 3-step rollouts on the easy stepping stones: a real run folder in seconds, for tests and tools"
algo: piars
seed: 0
env:
  id: piars/EasySteppingStones-v1
  kwargs: {time_limit_s: 1.0}
  max_episode_steps: 3
policy:
  name: visual
  kwargs: {init: torch}
ars:
  variant: V2-t
  num_directions: 1
  top_directions: 1
  step_size: 0.05
  noise_std: 0.05
  noise_table_size: 300000
  record_fraction: 1.0
pi:
  batch_size: 4
  k: 1
replay:
  capacity_steps: 50
eval:
  every: 100
  episodes: 0
backend:
  name: serial
  workers: 1
train:
  max_iterations: 1
  progress: false
