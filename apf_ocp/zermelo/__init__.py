"""Zermelo's minimum-time map: the time-to-go field T(x, y) [s] of a boat through a current to
the goal. The HJB solver on a grid (``hjb.py``), the grid's box and cell size (``grid.py``), and
the field (``field.py``: :func:`time_to_go`, :func:`cached_time_to_go`, :class:`TimeToGo`, a
smooth interpolant cached in memory and on disk) that the time-to-go potential, the hybrid's
terminal and the OCP's seed read.

(Not named ``time_to_go``: ``apf_ocp.time_to_go`` is the function; ``from apf_ocp.time_to_go
import TimeToGo`` still reads ``field.py``, the old module.)

Imports the foundation and ``world`` (it reads a scenario's parts by duck typing, never the
``scenario`` package).
"""
from .field import TimeToGo, cached_time_to_go, time_to_go

__all__ = ["TimeToGo", "cached_time_to_go", "time_to_go"]
