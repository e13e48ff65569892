"""Relative-state estimation from an artificial lateral line for a follower robotic fish."""

__version__ = '0.1.0'
