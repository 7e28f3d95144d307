# Synthetic pretraining that transfers to real frames (issue 29): eWaSR without IMU input, from random
# weights, on `wasr synth` scenes only (drawn as they are read: no files, no real frame, no weights from
# elsewhere), 30 minutes on a 2-core CPU.  Measured by benchmarks/sim2real.py on five real frames
# against the TF WaSR's masks (benchmarks/README.md, "Synthetic scenes on real frames").
# Why eWaSR: of the WaSR family it learns most per CPU second (2.4x the steps of wasr_resnet18 at
# 256x192); no IMU input, since the real frames it should transfer to come without IMU data.
# The rate decays (poly, per step) to zero at 1,200 steps, what a 2-core CPU trains in the 30 minutes: the
# weights at the end are those of a settled model, not a draw from the swings of a constant rate.
#   wasr train --config synthetic
#   wasr train --config synthetic model.weights=runs/synthetic/final.safetensors data.train={format: mastr, root: MY_DATA}
#       (1,200 steps again; trainer.max_steps=-1 trainer.epochs=N to count in epochs instead)
# Relative paths resolve against the working directory.
seed: 0
output: runs/synthetic
model:
  name: ewasr_resnet18
  imu: null
  weights: null
  backbone_weights: null
  decoder_init: default
  backbone_grad_steps: null
data:
  train: {format: synthetic, frames: 100000, seed: 0, size: null}
  val: {format: synthetic, frames: 64, seed: 1, size: null}
  size: [256, 192]
  batch_size: 4
  val_batch_size: 8
  workers: 0
  skip_bad: false
  samples_per_epoch: 2000
augment:
  recipe: pytorch
  ops: null
loss:
  separation_weight: 0.01
  gamma: 2.0
  normalization: all_pixels
  l2: 0.0
optim:
  lr: 0.0003
  decoder_lr_mult: 1
  bias_lr_mult: 1
  alpha: 0.9
  momentum: 0.9
  weight_decay: 1.0e-06
  poly_power: 0.9
  schedule: step
trainer:
  epochs: 10000
  max_steps: 1200
  max_minutes: 30
  precision: 32-true
  accelerator: cpu
  devices: 1
  num_nodes: 1
  strategy: auto
  sync_batchnorm: true
  accumulate_batches: 1
  checkpoint_every_steps: 200
  log_every_steps: 20
  val_every_epochs: 1
  progress: true
  logger: csv
  channels_last: false
  checkpointing: false
  compile: false
