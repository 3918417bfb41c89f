"""The ``apf-ocp`` command: the parser and its commands (``commands.py``), ``solve`` and
``plot`` (``solve.py``), and the helpers they share (``support.py``: output paths checked
before any work, the log, progress).

The top layer: it may import every other component.
"""
from .commands import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_NOT_CONVERGED, EXIT_OK, main

__all__ = ["main", "EXIT_OK", "EXIT_NOT_CONVERGED", "EXIT_BAD_INPUT", "EXIT_INTERRUPTED"]
