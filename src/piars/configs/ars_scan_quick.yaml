# The privileged reference of the second campaign (docs/RESULTS.md): ARS on the paper's head
# (64, 32 tanh) fed the true terrain heights along both foot lines (piars.envs.height_scan)
# and the proprioceptive state, no cameras and no encoder. Not a deployable policy: a robot has
# no such scan. It says how far the search gets when perception is perfect. The quick presets'
# budget and ARS settings otherwise; episodes end at 10 s (200 policy steps).
description: "ARS on the head over a true height scan (privileged reference, not deployable), the quick budget"
algo: ars
seed: 0
env:
  id: piars/UnevenSteppingStonesHeightScan-v0
  kwargs: {engine: mujoco}
  max_episode_steps: 200
policy:
  name: head
  kwargs: {hidden: [64, 32]}
ars:
  variant: V2-t
  num_directions: 8
  top_directions: 4
  step_size: 0.02
  noise_std: 0.02
  noise_table_size: 2000000
eval:
  every: 2
  episodes: 4
train:
  max_episodes: 800
  checkpoint_every: 5
