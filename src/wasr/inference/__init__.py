"""Inference for users: the Detector and its backends."""
