# The published PyTorch WaSR recipe (lojzezust/WaSR, the one that produced wasr_rn101_imu.pth):
# the ResNet-101 backbone of torchvision's DeepLabV3 trained on COCO (what its
# pretrained=True loads), RMSprop (alpha 0.9, momentum 0.9, weight decay 1e-6), base lr
# 1e-6 for the backbone, 10x for decoder weights and BN gamma, 20x for decoder biases and
# BN beta, poly 0.9 over 50 epochs stepped per epoch, one pass over the training set per
# epoch, batch 3 per GPU, DDP with synchronised batch norm, its augmentation (flip,
# shift-scale-rotate, colour jitter with gamma, Gaussian and ISO noise), separation loss
# weight 0.01, focal loss averaged over all pixels, checkpoint on the validation obstacle IoU.
# Budget on MaSTr1325 (1,299 training images) at batch 3: 433 steps per epoch on one GPU,
# 21,650 in all; each of N GPUs takes ceil(1299 / N) images an epoch (108 steps on 4).
# Relative paths resolve against the working directory.
#   wasr train --config wasr_pytorch data.train.root=/data/mastr1325 data.val.root=/data/mastr1325
seed: 0
output: runs/wasr_pytorch
model:
  name: wasr_resnet101_imu
  imu: null
  weights: null
  backbone_weights: coco
  decoder_init: default
  backbone_grad_steps: null
data:
  train: {format: mastr, root: data/mastr1325, split: train}
  val: {format: mastr, root: data/mastr1325, split: val}
  size: null
  batch_size: 3
  val_batch_size: 3
  workers: 4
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
  lr: 1.0e-06
  decoder_lr_mult: 10
  bias_lr_mult: 20
  alpha: 0.9
  momentum: 0.9
  weight_decay: 1.0e-06
  poly_power: 0.9
  schedule: epoch
trainer:
  epochs: 50
  max_steps: -1
  max_minutes: null
  precision: 32-true
  accelerator: auto
  devices: auto
  num_nodes: 1
  strategy: auto  # ddp on several GPUs; num_nodes for several machines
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
