"""Figures drawn from Results: the world under every trajectory (flow, banks, islands,
sandbars, start and goal), trajectory and study plots, time histories, animations.

Imports the foundation, ``world``, ``model`` and ``sim`` (Results); never a solver.
"""
