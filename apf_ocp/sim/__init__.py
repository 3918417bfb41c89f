"""The one closed loop: the ``Law`` protocol, :func:`simulate` and its end rules, contact with
banks and islands on the substeps, the metrics, and the :class:`Result` every method returns
(JSON round trip, atomic writes).

Imports the foundation, ``world`` and ``model``.
"""
