"""The time-to-go field: the HJB (eikonal) solver on a grid, its grid settings, and
:func:`time_to_go` / :func:`cached_time_to_go` (the field as a smooth attractive potential,
cached in memory and on disk).

Layer 2: imports the foundation and ``world`` (it reads a scenario's parts, never the
``scenario`` package).
"""
from .field import TimeToGo, cached_time_to_go, time_to_go

__all__ = ["TimeToGo", "cached_time_to_go", "time_to_go"]
