"""``apf-ocp reproduce``: the studies' data rendered as ``report.md`` with figures, beside
the thesis's tables; its formatting (numbers, tables, note templates).

Imports ``studies``, ``figures``, ``sim`` (Results) and the foundation.
"""
from .report import reproduce

__all__ = ["reproduce"]
