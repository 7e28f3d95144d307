# The published eWaSR recipe (tersekmatija/eWaSR at 443bd4a, train.py and wasr/train.py, the one
# that produced ewasr_resnet18_imu.pth and ewasr_resnet18.pth): the IMU model
# (MODEL = "ewasr_resnet18_imu"), its ResNet-18 from torchvision's ImageNet weights
# (resnet18(pretrained=True)), RMSprop (alpha 0.9, MOMENTUM 0.9, WEIGHT_DECAY 1e-6), base
# LEARNING_RATE 1e-6 for the backbone, 10x for the decoder's weights and BN gamma, 20x for
# everything else of the decoder (biases, BN beta, the MetaFormer layer scales: its
# 'weight' in name rule), poly LR_DECAY_POW 0.9 over NUM_EPOCHS 100 stepped per epoch,
# one pass over the training set per epoch, DEVICE_BATCH_SIZE 4 on one GPU (devices: 1, as the
# published run; trainer.devices=N runs DDP with N times that batch, synchronised batch norm),
# PRECISION 32, WaSR's augmentation (datasets/transforms.py: flip, shift-scale-rotate,
# colour jitter with gamma, Gaussian and ISO noise), separation loss SL_LAMBDA 0.01 on layer3,
# focal loss at the labels' scale averaged over all pixels.  (Its README's example command
# trains 50 epochs: trainer.epochs=50.)  The published run keeps the checkpoint of the lowest
# validation loss; this trainer keeps best.ckpt by the validation obstacle IoU and last.ckpt.
# Budget on MaSTr1325 (1,299 training images) at batch 4: 324 steps per epoch on one GPU
# (the last partial batch dropped), 32,400 in all.
# Relative paths resolve against the working directory.
#   wasr train --config ewasr data.train.root=/data/mastr1325 data.val.root=/data/mastr1325
seed: 0
output: runs/ewasr
model:
  name: ewasr_resnet18_imu
  imu: null
  weights: null
  backbone_weights: imagenet
  decoder_init: default
  backbone_grad_steps: null
data:
  train: {format: mastr, root: data/mastr1325, split: train}
  val: {format: mastr, root: data/mastr1325, split: val}
  size: null
  batch_size: 4
  val_batch_size: 4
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
  epochs: 100
  max_steps: -1
  max_minutes: null
  precision: 32-true
  accelerator: auto
  devices: 1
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
