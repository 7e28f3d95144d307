"""Training WaSR: losses, data, augmentation and the Lightning trainer."""
