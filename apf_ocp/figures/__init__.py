"""Figures drawn from Results: the world under every trajectory (flow, banks, islands,
sandbars, start and goal), trajectory and study plots, time histories, animations.

Layer 8: imports the foundation, ``world``, ``model`` and ``sim`` (Results); never a solver.
"""
