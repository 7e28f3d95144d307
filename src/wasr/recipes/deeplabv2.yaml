# DeepLab-v2 without CRF (Chen et al., TPAMI 2018): ResNet-101 at output stride 8,
# ASPP-L with dilations 6/12/18/24 summed.
# The WaSR paper (Bovcon & Kristan, ICRA 2020) trained its comparison networks on MaSTr1325
# with WaSR's schedule; this recipe is wasr_paper with only the network changed:
# RMSProp with momentum 0.9, lr 1e-4 for every layer, polynomial decay 0.9 per step,
# 5 epochs of 54,325 freshly augmented samples (the paper's augmented set), images at
# 512x384, batch 3, the paper's online augmentation (mirroring, rotations, elastic water,
# colour transfer), the focal loss averaged over the labelled pixels (loss.gamma=0 makes it
# plain cross-entropy), L2 0.1 * 1e-6 * sum ||w||^2 / 2 over the convolution weights,
# the resnet101 encoder from torchvision's ImageNet weights, the new layers Xavier-initialised.
# Budget at batch 3 on one GPU: 18,108 steps per epoch, 90,540 in all.
# The separation loss stays off (weight 0): it is WaSR's contribution, which the
# off-the-shelf networks of the comparison do not have; the encoder's layer3 goes out as
# `aux`, so loss.separation_weight=0.01 trains this network with it too.
# Relative paths resolve against the working directory.
#   wasr train --config deeplabv2 data.train.root=/data/mastr1325 data.val.root=/data/mastr1325
seed: 0
output: runs/deeplabv2
model:
  name: deeplabv2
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
  separation_weight: 0.0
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
