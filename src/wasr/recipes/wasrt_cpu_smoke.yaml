# WaSR-T on a laptop CPU in well under a minute: the mobile WaSR-T (T = 5) on synthetic
# MaSTr1325-style scenes with their context frames, at 64x48, from scratch; the wasrt_paper
# recipe's losses, augmentation and backbone_grad_steps, with one learning rate of 1e-4
# for every layer decayed per step, so that a few steps move it.
#   wasr synth --layout mastr --out runs/synth-mastr-context --frames 12 --size 128x96 --context 5
#   wasr train --config wasrt_cpu_smoke
# Relative paths resolve against the working directory.
seed: 0
output: runs/wasrt_cpu_smoke
model:
  name: wasrt_mobilenet_v3
  imu: null
  weights: null
  backbone_weights: null
  decoder_init: default
  backbone_grad_steps: 2
data:
  train: {format: mastr, root: runs/synth-mastr-context, split: train}
  val: {format: mastr, root: runs/synth-mastr-context, split: val}
  size: [64, 48]
  batch_size: 2
  val_batch_size: 2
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
  epochs: 2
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
