description: 'PI-ARS seed 0 of the first campaign (git show b30506e:docs/results/campaign.json): 5024 training
  episodes on piars/UnevenSteppingStones-v0, 16 directions, top 8, step size 0.02,
  noise 0.02; on the 50 final courses 1.88 m, success 0.00'
algo: piars
seed: 0
env:
  id: piars/UnevenSteppingStones-v0
  kwargs:
    engine: mujoco
  max_episode_steps: 200
policy:
  name: visual
  kwargs: {}
  searched: null
ars:
  variant: V2-t
  num_directions: 16
  top_directions: 8
  step_size: 0.02
  noise_std: 0.02
  reward_shift: 0.0
  optimizer: sgd
  adam_beta1: 0.9
  adam_beta2: 0.999
  adam_eps: 1.0e-08
  noise_table_size: 2000000
  obs_clip: null
  record_fraction: 1.0
eval:
  every: 7
  episodes: 10
  fixed_episodes: true
  seed: 1000
  max_episode_steps: 800
  at_start: true
backend:
  name: serial
  workers: null
  ray_address: null
train:
  max_iterations: 1000
  max_episodes: 5024
  max_wall_s: null
  target_eval_return: null
  checkpoint_every: 5
  keep_checkpoints: 3
  progress: false
pi:
  k: 5
  batch_size: 256
  learning_rate: 0.0001
  steps_per_iteration: 2
  critic: dot
  temperature: 1.0
  reward_weight: 1.0
  reduction: sum
  max_grad_norm: null
  reward_normalization: running
replay:
  capacity_steps: 20000
  depth_format: uint16_mm
  min_valid_starts: 1
