# DAgger (docs/DAGGER.md): a depth student of the stone-course oracle on uneven stepping stones.
# The student is the paper's network with each leg's foothold x and z offset chosen over 31
# bins (the oracle's 5 mm grid of x offsets); the oracle labels every step in the workers.
# 24 episodes of 40 s per round, the first executed by the oracle, then beta falls by 0.8 a
# round; 1,500 Adam steps (batch 256) over the aggregated dataset (at most 250,000
# observations, 850 MB) per round; 12 rounds. Evaluation: 5 fixed courses (eval seed 1000) at
# 40 s every 3 rounds.
description: "DAgger: a depth student of the oracle on uneven stepping stones (binned footholds, 12 rounds)"
algo: dagger
seed: 0
env:
  id: piars/UnevenSteppingStones-v1
  kwargs: {engine: mujoco}  # engine: pybullet for the paper's engine
  max_episode_steps: 800
policy:
  name: visual
  kwargs: {action_bins: 31}
dagger:
  teacher: oracle
  episodes_per_round: 24
  beta_first: 1.0
  beta_decay: 0.8
  capacity_steps: 250000
  gradient_steps: 1500
  batch_size: 256
  learning_rate: 1.0e-3
  liftoff_weight: 10.0
eval:
  every: 3
  episodes: 5
  fixed_episodes: true
  seed: 1000
  max_episode_steps: 800
train:
  max_iterations: 12
  checkpoint_every: 1
