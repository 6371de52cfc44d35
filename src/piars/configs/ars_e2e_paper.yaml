# End-to-end ARS (no PI, the same network) with the paper's settings (Sec. IV-D and
# Appendix A), meant for a Ray cluster:
# 1024 antithetic directions per iteration (2048 episodes), the top 512 in the step, up to 4000
# iterations but at most 2,000,000 training episodes (see docs/ARS.md on the paper's count),
# no PI and no replay (record_fraction 0). noise_std and step_size are drawn per trial
# from U[0.005, 0.05] by `piars sweep`; the values here serve a single run. Episodes are the
# task's 40 s (800 policy steps).
description: "End-to-end ARS on uneven stepping stones with the paper's settings (1024 directions, top 512), for a Ray cluster"
algo: ars_e2e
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
  record_fraction: 0.0
eval:
  every: 10
  episodes: 10
backend:
  name: ray
train:
  max_iterations: 4000
  max_episodes: 2000000
  checkpoint_every: 10
