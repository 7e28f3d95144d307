# The paper's recipe (Bovcon & Kristan, ICRA 2020, and the TensorFlow original):
# RMSProp with momentum 0.9, lr 1e-4 for every layer, polynomial decay 0.9 per step,
# ResNet-101 from torchvision's ImageNet weights and the new layers Xavier-initialised,
# 5 epochs of 54,325 samples (the size of the paper's offline-augmented MaSTr1325; here
# each sample is a training image augmented afresh), images at 512x384, batch 3,
# separation loss weight 1.0, focal loss averaged over the labelled pixels, L2
# regularisation 0.1 * 1e-6 * sum ||w||^2 / 2 over the convolution weights (the TF
# original's term).  Augmentation, online: mirroring, rotations of +-5 and +-15 degrees,
# elastic deformation of the water, colour transfer between training images.
# Budget at batch 3 on one GPU: 54,325 // 3 = 18,108 steps per epoch, 90,540 in all
# (wasr train --config wasr_paper --print-config shows it for a machine and data set).
# Relative paths resolve against the working directory.
#   wasr train --config wasr_paper data.train.root=/data/mastr1325 data.val.root=/data/mastr1325
seed: 0
output: runs/wasr_paper
model:
  name: wasr_resnet101_imu
  imu: null
  weights: null
  backbone_weights: imagenet
  decoder_init: xavier
  backbone_grad_steps: null
data:
  train: {format: mastr, root: data/mastr1325, split: train}
  val: {format: mastr, root: data/mastr1325, split: val}
  size: null
  batch_size: 3
  val_batch_size: 3
  workers: 4
  skip_bad: false
  samples_per_epoch: 54325
augment:
  recipe: paper
  ops: null
loss:
  separation_weight: 1.0
  gamma: 2.0
  normalization: labelled_pixels
  l2: 1.0e-07
optim:
  lr: 0.0001
  decoder_lr_mult: 1
  bias_lr_mult: 1
  alpha: 0.9
  momentum: 0.9
  weight_decay: 0.0
  poly_power: 0.9
  schedule: step
trainer:
  epochs: 5
  max_steps: -1
  max_minutes: null
  precision: 32-true
  accelerator: auto
  devices: auto
  num_nodes: 1
  strategy: auto
  sync_batchnorm: true
  accumulate_batches: 1
  checkpoint_every_steps: 500
  log_every_steps: 10
  val_every_epochs: 1
  progress: true
  logger: csv  # csv, tensorboard, mlflow or wandb (each but csv an extra)
  channels_last: false
  checkpointing: false
  compile: false
