"""Geometry kernels shared by the stages: numpy and the standard library only."""
