description: 'DAgger student of the stone-course oracle (docs/DAGGER.md): the paper''s
  VisualPolicy with its plain head, squared error, stride_change_weight 3, the teacher''s
  toes 2 cm inside the edges; 16 rounds, 384 episodes, 198,030 labels on MuJoCo, seed
  0; on the 50 final courses (seed 2000, 40 s) 43/50 crossed, 8.77 m'
algo: dagger
seed: 0
init_from: null
env:
  id: piars/UnevenSteppingStones-v1
  kwargs:
    engine: mujoco
  max_episode_steps: 800
policy:
  name: visual
  kwargs:
    action_bins: 0
  searched: null
eval:
  every: 3
  episodes: 5
  fixed_episodes: true
  seed: 1000
  max_episode_steps: 800
  at_start: false
backend:
  name: serial
  workers: null
  ray_address: null
train:
  max_iterations: 16
  max_episodes: null
  max_wall_s: null
  target_eval_return: null
  checkpoint_every: 1
  keep_checkpoints: 3
  progress: false
dagger:
  teacher: oracle
  teacher_safety_margin_m: 0.02
  episodes_per_round: 24
  beta_first: 1.0
  beta_decay: 0.8
  beta_min: 0.0
  capacity_steps: 250000
  depth_format: uint16_mm
  epochs: 2
  gradient_steps: 1500
  batch_size: 256
  learning_rate: 0.001
  max_grad_norm: 10.0
  liftoff_weight: 10.0
  stride_change_weight: 3.0
  obs_clip: 10.0
