"""The world a vehicle moves through, as CasADi expressions: currents and winds (analytic,
expression strings, gridded data and their splines), islands and the domain's banks, the
vehicles' dynamics and their relaxed control sets, and the attractive and repulsive potentials.

Imports only the foundation modules (``errors``, ``checks``).
"""
