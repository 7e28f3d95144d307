# WaSR-T (Zust & Kristan, "Temporal Context for Robust Maritime Obstacle Detection", IROS 2022,
# arXiv 2203.05352) as its published code trains it: lojzezust/WaSR-T train.py (its defaults,
# and the README's "Model training" command: --batch-size 2 --epochs 100 on 4 GPUs) and
# wasr_t/train.py (LitModel).  The paper's figures come from this code.
# The ResNet-101 backbone of torchvision's DeepLabV3 trained on COCO (pretrained=True),
# T = 5 context frames (--hist-len 5), encoder gradients through the frame and the one
# context frame before it (--backbone-grad-steps 2; the older four are encoded without
# gradients), RMSprop (alpha 0.9, momentum 0.9, weight decay 1e-6), base lr 1e-6 for the
# backbone, 10x for the other weights, 20x for their biases, poly 0.9 over 100 epochs stepped
# per epoch, one pass over the training set per epoch, batch 2 per GPU, DDP with synchronised
# batch norm, 32-bit, 512x384, WaSR's augmentation (flip, shift-scale-rotate, colour jitter
# with gamma, Gaussian and ISO noise: wasr_t/data/transforms.py) applied alike to the frame
# and its context frames, separation loss weight 0.01, focal loss averaged over all pixels,
# the checkpoint chosen by the validation obstacle IoU.
# Data: MaSTr1325 with its context frames (the published mastr1325_context.zip unpacked as
# images_hist/, NAME_0.jpg the frame just before NAME).  The published run reads the
# dataset files configs/mastr1325_train.yaml (image_list all_list_hist.txt: 1,324 images)
# and configs/mastr1325_val.yaml (val_list_hist.txt: 26 of them); give those files, with
# their paths set, as the roots, or a MaSTr1325 folder with images_hist/ and its split lists.
# LaRS trains the same way: data.train={format: lars, root: <LaRS train folder>} (the frames
# before each image in its images_seq/).
# Budget on the 1,324 images at batch 2: 662 steps per epoch on one GPU, 66,200 in all; on
# 4 GPUs each takes 331 images an epoch, 165 steps, 16,500 in all.
# Not here: MaSTr1478 (the published --additional-train-config configs/mastr153_all.yaml:
# each sample drawn from the 153 extra images with probability 0.5).
# Relative paths resolve against the working directory.
#   wasr train --config wasrt_paper data.train.root=/data/mastr1325/mastr1325_train.yaml \
#     data.val.root=/data/mastr1325/mastr1325_val.yaml
seed: 0
output: runs/wasrt_paper
model:
  name: wasrt_resnet101
  imu: null
  weights: null
  backbone_weights: coco
  decoder_init: default
  backbone_grad_steps: 2
data:
  train: {format: mastr, root: data/mastr1325/mastr1325_train.yaml, split: null}
  val: {format: mastr, root: data/mastr1325/mastr1325_val.yaml, split: null}
  size: null
  batch_size: 2
  val_batch_size: 2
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
