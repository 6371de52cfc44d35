# PI-ARS with the paper's settings (Sec. IV-D and Appendix A), meant for a Ray cluster:
# 1024 antithetic directions per iteration (2048 episodes), the top 512 in the step, up to 4000
# iterations but at most 2,000,000 training episodes (see docs/ARS.md on the paper's count),
# PI batch 512, k from the task (5; 30 on indoor navigation), Adam 1e-4, 2 PI steps per ARS
# step. noise_std and step_size are drawn per trial from U[0.005, 0.05] by `piars sweep`; the
# values here serve a single run. Episodes are the task's 40 s (800 policy steps).
description: "PI-ARS on uneven stepping stones with the paper's settings (1024 directions, top 512), for a Ray cluster"
algo: piars
seed: 0
env:
  id: piars/UnevenSteppingStones-v1
  kwargs: {engine: mujoco}  # engine: pybullet for the paper's engine
  max_episode_steps: 800
policy:
  name: visual
ars:
  variant: V2-t
  num_directions: 1024
  top_directions: 512
  step_size: 0.02
  noise_std: 0.02
  noise_table_size: 25000000
  record_fraction: 1.0
pi:
  batch_size: 512
  learning_rate: 0.0001
  steps_per_iteration: 2
replay:
  capacity_steps: 1000000
eval:
  every: 10
  episodes: 10
backend:
  name: ray
train:
  max_iterations: 4000
  max_episodes: 2000000
  checkpoint_every: 10
