"""Synthetic scans with known truth: the device's meshes, the laser scanner model, and the pairs the
regression tests and samples are made of.
"""
