# The published PyTorch WaSR recipe (lojzezust/WaSR, the one that produced wasr_rn101_imu.pth):
# RMSprop (alpha 0.9, momentum 0.9, weight decay 1e-6), base lr 1e-6 for the backbone,
# 10x for decoder weights and BN gamma, 20x for decoder biases and BN beta, poly 0.9 over
# 50 epochs stepped per epoch, batch 3 per GPU, DDP with synchronised batch norm,
# separation loss weight 0.01, focal loss averaged over all pixels, checkpoint on the
# validation obstacle IoU.  Paths are relative to this file.
#   wasr train --config configs/wasr_pytorch.yaml data.train.root=/data/mastr1325 data.val.root=/data/mastr1325
seed: 0
output: runs/wasr_pytorch
model:
  name: wasr_resnet101_imu
  backbone_weights: imagenet
data:
  train: {format: mastr, root: ../data/mastr1325, split: train}
  val: {format: mastr, root: ../data/mastr1325, split: val}
  size: [512, 384]
  batch_size: 3
  val_batch_size: 3
  workers: 4
augment:
  recipe: pytorch
loss:
  separation_weight: 0.01
  gamma: 2.0
  normalization: all_pixels
  l2: 0.0
optim:
  lr: 1.0e-6
  decoder_lr_mult: 10
  bias_lr_mult: 20
  alpha: 0.9
  momentum: 0.9
  weight_decay: 1.0e-6
  poly_power: 0.9
  schedule: epoch
trainer:
  epochs: 50
  precision: 32-true
  accelerator: auto
  devices: auto
  strategy: auto          # ddp on several GPUs; num_nodes for several machines
  sync_batchnorm: true
  checkpoint_every_steps: 500
