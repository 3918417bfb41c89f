"""The ``apf-ocp`` command: the parser and its commands (``commands.py``), ``solve`` and
``plot`` (``solve.py``), and the helpers they share (``support.py``: output paths checked
before any work, the log, progress).

Layer 12, the top: it may import every other component.
"""
from .commands import main

__all__ = ["main"]
