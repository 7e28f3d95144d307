# The paper's recipe (Bovcon & Kristan, ICRA 2020, and the TensorFlow original):
# RMSProp with momentum 0.9, lr 1e-4 for every layer, polynomial decay 0.9 per step,
# 5 epochs, images at 512x384, separation loss weight 1.0, focal loss averaged over the
# labelled pixels, L2 regularisation 0.1 * 1e-6 * sum ||w||^2 / 2 as an explicit term.
# The paper augmented MaSTr1325 offline (54,325 images); here the same operations run
# online: mirroring, rotations of +-5 and +-15 degrees, elastic deformation of the water,
# colour transfer between training images.  Paths are relative to this file.
seed: 0
output: runs/wasr_paper
model:
  name: wasr_resnet101_imu
  backbone_weights: imagenet
data:
  train: {format: mastr, root: ../data/mastr1325, split: train}
  val: {format: mastr, root: ../data/mastr1325, split: val}
  size: [512, 384]
  batch_size: 3
  workers: 4
augment:
  recipe: paper
loss:
  separation_weight: 1.0
  normalization: labelled_pixels
  l2: 1.0e-7
optim:
  lr: 1.0e-4
  decoder_lr_mult: 1
  bias_lr_mult: 1
  alpha: 0.9
  momentum: 0.9
  weight_decay: 0.0
  poly_power: 0.9
  schedule: step
trainer:
  epochs: 5
  checkpoint_every_steps: 500
