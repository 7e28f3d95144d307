# A few minutes on a laptop CPU: the light IMU model on synthetic MaSTr1325-style data.
#   wasr synth --layout mastr --out runs/synth-mastr --frames 40
#   wasr train --config cpu_smoke
# Relative paths resolve against the working directory.
seed: 0
output: runs/cpu_smoke
model:
  name: wasr_resnet18_imu
  backbone_weights: null
data:
  train: {format: mastr, root: runs/synth-mastr, split: train}
  val: {format: mastr, root: runs/synth-mastr, split: val}
  size: [128, 96]
  batch_size: 4
  val_batch_size: 8
  workers: 0
augment:
  recipe: pytorch
loss:
  separation_weight: 0.01
optim:
  lr: 1.0e-4
  decoder_lr_mult: 1
  bias_lr_mult: 1
  schedule: step
trainer:
  epochs: 3
  precision: 32-true
  accelerator: cpu
  devices: 1
  checkpoint_every_steps: 2
  log_every_steps: 1
