"""Datasets, frame sources and transforms."""
