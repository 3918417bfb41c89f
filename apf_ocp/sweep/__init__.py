"""Studies at scale: parameter sweeps and Monte Carlo runs on Dask, resumable, with
statistics and plots (docs/sweeps.md).

Imports ``api``, ``scenario``, ``sim`` (Results) and the foundation.
"""
from .engine import EXECUTORS, run_sweep
from .report import clopper_pearson, sweep_report
from .store import read_records
from .study import Study, load_study

__all__ = ["EXECUTORS", "Study", "clopper_pearson", "load_study", "read_records", "run_sweep", "sweep_report"]
