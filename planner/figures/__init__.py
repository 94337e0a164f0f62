"""Figures of the planner (matplotlib on Agg, imported only when a figure is drawn): the paths, the
training curves, the feasible region.
"""
