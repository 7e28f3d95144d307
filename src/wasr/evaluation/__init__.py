"""Evaluation on the MODS, MODD2 and LaRS protocols."""
