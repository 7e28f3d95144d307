"""Procedural maritime scenes with exact ground truth, for tests, the demo and offline work."""

from .scene import IGNORE, Obstacle, SyntheticFrame, generate_scenes, generate_sequence, render_frame
from .world import FACINGS, World, make_world

__all__ = ["FACINGS", "IGNORE", "Obstacle", "SyntheticFrame", "World", "generate_scenes", "generate_sequence",
           "make_world", "render_frame"]
