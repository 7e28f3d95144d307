# A few minutes on a laptop CPU: the light IMU model on synthetic MaSTr1325-style data.
#   wasr synth --layout mastr --out runs/synth-mastr --frames 40
#   wasr train --config cpu_smoke
# Relative paths resolve against the working directory.
seed: 0
output: runs/cpu_smoke
model:
  name: wasr_resnet18_imu
  imu: null
  weights: null
  backbone_weights: null
  decoder_init: default
  backbone_grad_steps: null
data:
  train: {format: mastr, root: runs/synth-mastr, split: train}
  val: {format: mastr, root: runs/synth-mastr, split: val}
  size: [128, 96]
  batch_size: 4
  val_batch_size: 8
  workers: 0
  skip_bad: false
  samples_per_epoch: null
augment:
  recipe: pytorch
  ops: null
loss:
  separation_weight: 0.01
  gamma: 2.0
  normalization: all_pixels
  l2: 0.0
optim:
  lr: 0.0001
  decoder_lr_mult: 1
  bias_lr_mult: 1
  alpha: 0.9
  momentum: 0.9
  weight_decay: 1.0e-06
  poly_power: 0.9
  schedule: step
trainer:
  epochs: 3
  max_steps: -1
  max_minutes: null
  precision: 32-true
  accelerator: cpu
  devices: 1
  num_nodes: 1
  strategy: auto
  sync_batchnorm: true
  accumulate_batches: 1
  checkpoint_every_steps: 2
  log_every_steps: 1
  val_every_epochs: 1
  progress: true
  logger: csv  # csv, tensorboard, mlflow or wandb (each but csv an extra)
  channels_last: false
  checkpointing: false
  compile: false
